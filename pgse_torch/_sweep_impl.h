/* The native LBP sweep's implementation (see _sweep.c), included by _sweep.c (generic x86-64 /
 * any CPU) and _sweep_avx2.c (the same code compiled for AVX2, chosen at run time where the CPU
 * has it). Each includer defines SWEEP_ENTRY and GATHER_ENTRY (the exported names), and PGSE_AVX2
 * where it compiles for AVX2, after including <math.h>, <pthread.h>, <sched.h>, <stdint.h>,
 * <stdlib.h> and <string.h>. The two builds compute the same float32 operations in
 * the same order, without contraction, so they give the same bits. */

#define NEG (-1e30f)

/* A spinning barrier whose party count is set after the threads are started (a thread that
 * could not be created is then simply not waited for). A sender's work is 30 us to 1 ms, so a
 * sleeping barrier (futex wake-up) would cost as much as the work; waiters spin, then yield. */
typedef struct {
    int parties, waiting;
    unsigned generation;
} barrier_t;

static void barrier_wait(barrier_t *b) {
    unsigned gen = __atomic_load_n(&b->generation, __ATOMIC_ACQUIRE);
    if (__atomic_add_fetch(&b->waiting, 1, __ATOMIC_ACQ_REL) == __atomic_load_n(&b->parties, __ATOMIC_ACQUIRE)) {
        __atomic_store_n(&b->waiting, 0, __ATOMIC_RELAXED);
        __atomic_add_fetch(&b->generation, 1, __ATOMIC_RELEASE);
        return;
    }
    for (long spins = 0; __atomic_load_n(&b->generation, __ATOMIC_ACQUIRE) == gen; spins++) {
        if (spins < 20000) {
#if defined(__x86_64__) || defined(__i386__)
            __builtin_ia32_pause();
#endif
        } else {
            sched_yield();
        }
    }
}

typedef struct {
    float *messages, *beliefs;
    const float *a, *b, *dist, *blocks, *tblocks;
    const int64_t *offsets; /* compact blocks: offsets[b * P + pair] into blocks / tblocks */
    const int64_t *domains;
    int64_t nx;
    const uint8_t *mask;
    /* per (active mesh, marker), from the mask: its valid states xs (n of them) and the range
     * [y0, y1) that holds them; work on the other states is skipped (see pgse_sequential_sweep) */
    const int64_t *xs, *nxs, *y0, *y1;
    const struct prune *prune; /* round 1's state groups and bounds, or NULL */
    float keep, take;
    int damped;
    const int64_t *act;
    int64_t A, K, L;
    float *row_res;
    int64_t r0, r1;
    int nthreads, index;
    barrier_t *barrier;
} job_t;


/* One max-plus term, in the eager kernel's operation order: ((d * a) + b) * d + cavity. */
static inline float pair_term(float d, float ak, float bk, float cx) {
    float t = d * ak;
    t = t + bk;
    t = t * d;
    return t + cx;
}

/* out[y] = max over the sender's valid states x (xs[0..n)) of ((a D[x, y]) + b) D[x, y] + cav[x],
 * for y in [y0, y1); NEG elsewhere. Skipping the sender's invalid states changes no bit: their
 * cavity is NEG (a masked state's unary is NEG and its incoming messages 0), so they never win a
 * max while one valid state exists; the receiver's states outside [y0, y1) are invalid and are
 * overwritten with NEG by the caller in any case. */
static void max_plus(const float *cav, float ak, float bk, const float *dist, int64_t L, const int64_t *xs,
                            int64_t n, int64_t y0, int64_t y1, float *out) {
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t i = 0; i < n; i++) {
        const int64_t x = xs[i];
        const float cx = cav[x];
        const float *dr = dist + x * L;
        for (int64_t y = y0; y < y1; y++) {
            const float t = pair_term(dr[y], ak, bk, cx);
            out[y] = t > out[y] ? t : out[y];
        }
    }
}

/* Round 1 with every state valid: the plain loop nest. */
static void max_plus_full(const float *cav, float ak, float bk, const float *dist, int64_t L, float *out) {
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t x = 0; x < L; x++) {
        const float cx = cav[x];
        const float *dr = dist + x * L;
        for (int64_t y = 0; y < L; y++) {
            const float t = pair_term(dr[y], ak, bk, cx);
            out[y] = t > out[y] ? t : out[y];
        }
    }
}

static void max_plus_gather(const float *cav, float ak, float bk, const float *dist, int64_t nx,
                                   const int64_t *rows, const int64_t *cols, int64_t L, const int64_t *xs, int64_t n,
                                   int64_t y0, int64_t y1, float *out) {
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t i = 0; i < n; i++) {
        const int64_t x = xs[i];
        const float cx = cav[x];
        const float *dr = dist + rows[x] * nx;
        for (int64_t y = y0; y < y1; y++) {
            const float t = pair_term(dr[cols[y]], ak, bk, cx);
            out[y] = t > out[y] ? t : out[y];
        }
    }
}

/* The same on a compact block (rows: the sender's valid states in order, ``m`` columns: the
 * receiver's valid states ys in order): outc[j] for the j-th valid receiver state, then
 * scattered into out (NEG elsewhere). Same values, same order of the max as max_plus. */
static void max_plus_compact(const float *cav, float ak, float bk, const float *blk, const int64_t *xs, int64_t n,
                                    const int64_t *ys, int64_t m, int64_t L, float *outc, float *out) {
    for (int64_t y = 0; y < m; y++) outc[y] = NEG;
    for (int64_t i = 0; i < n; i++) {
        const float cx = cav[xs[i]];
        const float *dr = blk + i * m;
        for (int64_t y = 0; y < m; y++) {
            const float t = pair_term(dr[y], ak, bk, cx);
            outc[y] = t > outc[y] ? t : outc[y];
        }
    }
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t y = 0; y < m; y++) out[ys[y]] = outc[y];
}

/* Exact pruning of round 1's max-plus (state groups and distance bounds, built once per sweep
 * call from the shared L x L distances).
 *
 * The states are split into G = 8 groups of nearby states (farthest-point centres on the
 * distances, each state to its nearest centre) and renumbered group by group (perm). For a
 * receiver group g and a sender state x, every distance D[x, y], y in g, lies in [lo, hi] (the
 * group's nearest and farthest from x), so the term (a D + b) D + cav[x] is at most cav[x] plus
 * the quadratic's maximum on [lo, hi] (at its vertex -b / (2a), clamped: the CRF's a is
 * negative). The sender state with the largest bound gives every y in g a lower bound LB on the
 * message's value there; a state whose bound stays under LB - margin can win no max in g and is
 * skipped. The margin (1e-5 of the magnitudes involved, far above the float32 rounding of four
 * operations) keeps the skipped terms strictly under the max, so the message is bit-identical.
 * The bounds of one sender state on the 8 groups are one vector (GCC vector extensions). */
#define PRUNE_G 8
typedef float v8f __attribute__((vector_size(32)));
typedef int32_t v8i __attribute__((vector_size(32)));

static inline v8f vsel(v8i m, v8f a, v8f b) { return (v8f)((m & (v8i)a) | (~m & (v8i)b)); } /* m ? a : b */
static inline v8f vsplat(float x) { return (v8f){x, x, x, x, x, x, x, x}; }
/* the sign bits of the 8 lanes (a comparison's result) as a mask, lane g in bit g */
#ifdef PGSE_AVX2
static inline unsigned movemask8(v8i m) { return (unsigned)__builtin_ia32_movmskps256((v8f)m); }
#else
static inline unsigned movemask8(v8i m) {
    unsigned bits = 0;
    for (int g = 0; g < 8; g++) bits |= ((unsigned)m[g] >> 31) << g;
    return bits;
}
#endif

struct prune {
    int64_t *perm;   /* (L) original state of renumbered state i */
    int64_t start[PRUNE_G + 1]; /* first renumbered state of each group */
    float *dp;       /* (L, L) dp[i * L + j] = dist[perm[i] * L + perm[j]] */
    v8f *lo, *hi;    /* (L) over the groups: min / max of dp[i * L + j] over j in the group */
    double dmax;     /* the largest distance */
};

static void prune_free(struct prune *p) {
    if (!p) return;
    free(p->perm); free(p->dp); free(p->lo); free(p->hi);
    free(p);
}

/* Groups and bounds for the L x L distances (L >= PRUNE_G); NULL if memory is short (the sweep
 * then runs the plain loops). */
static struct prune *prune_build(const float *dist, int64_t L) {
    const int64_t G = PRUNE_G;
    struct prune *p = (struct prune *)calloc(1, sizeof(struct prune));
    int64_t *centre = (int64_t *)malloc((size_t)G * sizeof(int64_t));
    int64_t *group = (int64_t *)malloc((size_t)L * sizeof(int64_t));
    float *dmin = (float *)malloc((size_t)L * sizeof(float));
    if (p) {
        p->perm = (int64_t *)malloc((size_t)L * sizeof(int64_t));
        p->dp = (float *)malloc((size_t)L * (size_t)L * sizeof(float));
        p->lo = (v8f *)aligned_alloc(32, (size_t)L * sizeof(v8f));
        p->hi = (v8f *)aligned_alloc(32, (size_t)L * sizeof(v8f));
    }
    if (!p || !centre || !group || !dmin || !p->perm || !p->dp || !p->lo || !p->hi) {
        prune_free(p); free(centre); free(group); free(dmin);
        return NULL;
    }
    centre[0] = 0;
    for (int64_t y = 0; y < L; y++) dmin[y] = dist[y];
    for (int64_t c = 1; c < G; c++) {
        int64_t far = 0;
        for (int64_t y = 1; y < L; y++)
            if (dmin[y] > dmin[far]) far = y;
        centre[c] = far;
        for (int64_t y = 0; y < L; y++)
            if (dist[far * L + y] < dmin[y]) dmin[y] = dist[far * L + y];
    }
    for (int64_t y = 0; y < L; y++) {
        int64_t best = 0;
        for (int64_t c = 1; c < G; c++)
            if (dist[centre[c] * L + y] < dist[centre[best] * L + y]) best = c;
        group[y] = best;
    }
    int64_t n = 0;
    for (int64_t g = 0; g < G; g++) {
        p->start[g] = n;
        for (int64_t y = 0; y < L; y++)
            if (group[y] == g) p->perm[n++] = y;
    }
    p->start[G] = L;
    p->dmax = 0.0;
    for (int64_t i = 0; i < L; i++)
        for (int64_t j = 0; j < L; j++) {
            const float d = dist[p->perm[i] * L + p->perm[j]];
            p->dp[i * L + j] = d;
            if (d > p->dmax) p->dmax = d;
        }
    for (int64_t i = 0; i < L; i++)
        for (int64_t g = 0; g < G; g++) {
            float mn = INFINITY, mx = -INFINITY; /* an empty group (repeated distances): never read */
            for (int64_t j = p->start[g]; j < p->start[g + 1]; j++) {
                const float d = p->dp[i * L + j];
                if (d < mn) mn = d;
                if (d > mx) mx = d;
            }
            p->lo[i][g] = mn;
            p->hi[i][g] = mx;
        }
    free(centre); free(group); free(dmin);
    return p;
}

/* max_plus / max_plus_full with exact pruning (see struct prune) for a concave pair term
 * (a < 0): out[y] for every y (the caller reads the receiver's valid range only). ``valid``: the
 * sender's valid states (NULL: all). Work buffers cp, op (L floats) and ub (L vectors). Returns
 * 0, or -1 (nothing written: the caller runs the plain loops) for a >= 0 or no valid state. */
static int max_plus_pruned(const struct prune *p, const float *cav, const uint8_t *valid, float ak, float bk,
                                  int64_t L, float *out, float *cp, float *op, v8f *ub) {
    if (!(ak < 0.0f)) return -1;
    int any = 0;
    if (valid) {
        for (int64_t i = 0; i < L; i++) {
            const int64_t x = p->perm[i];
            const int ok = valid[x] != 0;
            cp[i] = ok ? cav[x] : -INFINITY;
            any |= ok;
        }
        if (!any) return -1;
    } else {
        for (int64_t i = 0; i < L; i++) cp[i] = cav[p->perm[i]];
    }
    /* the largest magnitude of a valid cavity (invalid ones are -inf) */
    v8f m8 = vsplat(0.0f);
    const v8f ninf = vsplat(-INFINITY), zero = vsplat(0.0f);
    int64_t i = 0;
    for (; i + 8 <= L; i += 8) {
        v8f c;
        __builtin_memcpy(&c, cp + i, sizeof c);
        const v8f ac = vsel(c < zero, -c, c);
        const v8f keep = vsel(c > ninf, ac, zero);
        m8 = vsel(keep > m8, keep, m8);
    }
    float mag = 0.0f;
    for (int g = 0; g < 8; g++) mag = m8[g] > mag ? m8[g] : mag;
    for (; i < L; i++) {
        const float c = cp[i];
        if (!(c > -INFINITY)) continue;
        const float ac = c < 0 ? -c : c;
        mag = ac > mag ? ac : mag;
    }
    const double dm = p->dmax;
    const float margin = (float)(1e-5 * ((double)mag + fabs((double)ak) * dm * dm + fabs((double)bk) * dm) + 1e-30);
    const v8f top = vsplat(-bk / (2.0f * ak)), av = vsplat(ak), bv = vsplat(bk);
    /* each state's bounds on the 8 groups; the best state per group (4 interleaved chains) */
    v8f best[4] = {ninf, ninf, ninf, ninf};
    v8i seed[4] = {{0}, {0}, {0}, {0}};
    v8i iv = {0, 0, 0, 0, 0, 0, 0, 0};
    const v8i one = {1, 1, 1, 1, 1, 1, 1, 1};
    for (i = 0; i < L; i++) {
        v8f d = vsel(top < p->lo[i], p->lo[i], top);
        d = vsel(d > p->hi[i], p->hi[i], d);
        const v8f v = (av * d + bv) * d + vsplat(cp[i]);
        ub[i] = v;
        const int c = (int)(i & 3);
        const v8i better = v > best[c];
        best[c] = vsel(better, v, best[c]);
        seed[c] = (better & iv) | (~better & seed[c]);
        iv += one;
    }
    for (int c = 1; c < 4; c++) {
        const v8i better = best[c] > best[0];
        best[0] = vsel(better, best[c], best[0]);
        seed[0] = (better & seed[c]) | (~better & seed[0]);
    }
    v8f thr;
    for (int64_t g = 0; g < PRUNE_G; g++) { /* the best state's terms: the lower bound of group g */
        const int64_t j0 = p->start[g], j1 = p->start[g + 1];
        const float cs = cp[seed[0][g]];
        const float *dr = p->dp + seed[0][g] * L;
        float lb = INFINITY;
        for (int64_t j = j0; j < j1; j++) {
            const float t = pair_term(dr[j], ak, bk, cs);
            op[j] = t;
            lb = t < lb ? t : lb;
        }
        thr[g] = lb - margin;
    }
    for (i = 0; i < L; i++) { /* the groups that state i can reach */
        const v8i ge = ub[i] >= thr;
        unsigned bits = movemask8(ge);
        while (bits) {
            const int g = __builtin_ctz(bits);
            bits &= bits - 1;
            if (i == seed[0][g]) continue;
            const float cx = cp[i];
            const float *di = p->dp + i * L;
            for (int64_t j = p->start[g]; j < p->start[g + 1]; j++) {
                const float t = pair_term(di[j], ak, bk, cx);
                op[j] = t > op[j] ? t : op[j];
            }
        }
    }
    for (int64_t j = 0; j < L; j++) out[p->perm[j]] = op[j];
    return 0;
}

/* The damped update of the message to receiver state y with its new normalised value v, and of
 * the receiver's belief there; returns the size of the change. */
static inline float update_state(const job_t *j, float *msg, float *bel, int64_t y, float v) {
    const float old = msg[y];
    const float upd = j->damped ? (j->keep * old) + (j->take * v) : v;
    const float delta = upd - old;
    msg[y] = upd;
    bel[y] = bel[y] + delta;
    return delta < 0 ? -delta : delta;
}

/* Round 1 with few valid states on both sides (the mode images' guided masks: ~10 of 150): the
 * message on the receiver's valid states ys only, from the sender's valid states xs only, and its
 * update there. The same values in the same order as the plain path: for each valid y, the max
 * over x in increasing order; the normalising max over the valid y in increasing order (the
 * plain path's invalid states are NEG and never win it); and the update of the valid y only (an
 * invalid state's message is 0 and stays 0, its belief unchanged, its change 0), so the same bits. */
static void row_on_lists(const float *cav, float ak, float bk, const float *dist, int64_t L, const int64_t *xs,
                         int64_t n, const int64_t *ys, int64_t m, float *outc, float *msg, float *bel, const job_t *j,
                         float *worst) {
    for (int64_t jy = 0; jy < m; jy++) {
        const int64_t y = ys[jy];
        float best = NEG;
        for (int64_t i = 0; i < n; i++) {
            const int64_t x = xs[i];
            const float t = pair_term(dist[x * L + y], ak, bk, cav[x]);
            best = t > best ? t : best;
        }
        outc[jy] = best;
    }
    float top = outc[0];
    for (int64_t jy = 1; jy < m; jy++)
        if (outc[jy] > top) top = outc[jy];
    float w = *worst;
    for (int64_t jy = 0; jy < m; jy++) {
        const float ad = update_state(j, msg, bel, ys[jy], outc[jy] - top);
        if (ad > w) w = ad;
    }
    *worst = w;
}

static void rows_of_sender(job_t *j, int64_t k, float *cav, float *out, float *outc, float *cp, float *op, v8f *ub) {
    const int64_t K = j->K, L = j->L;
    for (int64_t r = j->r0; r < j->r1; r++) {
        const int64_t jj = r / K, l = r % K;
        if (l == k) continue; /* no self-message: its update is exactly zero */
        const int64_t bi = j->act[jj];
        const float *bel_k = j->beliefs + (bi * K + k) * L;
        const float *msg_lk = j->messages + ((bi * K + l) * K + k) * L;
        const float ak = j->a[(bi * K + k) * K + l], bk = j->b[(bi * K + k) * K + l];
        const int64_t *xs = NULL;
        int64_t n = L, y0 = 0, y1 = L;
        if (j->xs) {
            xs = j->xs + (jj * K + k) * L; n = j->nxs[jj * K + k];
            y0 = j->y0[jj * K + l]; y1 = j->y1[jj * K + l];
            for (int64_t i = 0; i < n; i++) cav[xs[i]] = bel_k[xs[i]] - msg_lk[xs[i]]; /* only valid x are read */
        } else {
            for (int64_t x = 0; x < L; x++) cav[x] = bel_k[x] - msg_lk[x];
        }
        if (xs && j->mask && !j->domains && !j->blocks) {
            /* round 1, masked: few valid states on both sides (and both real lists, not the
             * every-state stand-in of a marker without a valid state) take the lists' path */
            const int64_t *ys = j->xs + (jj * K + l) * L, m = j->nxs[jj * K + l];
            const uint8_t *vk = j->mask + (bi * K + k) * L, *vl = j->mask + (bi * K + l) * L;
            if (n * m * 8 <= L * L && vk[xs[0]] && vl[ys[0]]) {
                row_on_lists(cav, ak, bk, j->dist, L, xs, n, ys, m, outc, j->messages + ((bi * K + k) * K + l) * L,
                             j->beliefs + (bi * K + l) * L, j, &j->row_res[r]);
                continue;
            }
        }
        if (j->prune && max_plus_pruned(j->prune, cav, j->mask ? j->mask + (bi * K + k) * L : NULL, ak, bk, L, out,
                                        cp, op, ub) == 0)
            ; /* round 1, pruned */
        else if (!xs) /* round 1, every state valid */
            max_plus_full(cav, ak, bk, j->dist, L, out);
        else if (j->blocks) {
            /* compact blocks, each unordered pair once (k < l: rows k's valid states, columns
             * l's) in blocks and its transpose in tblocks: the sender's rows either way */
            const int64_t lo = k < l ? k : l, hi = k < l ? l : k;
            const int64_t off = j->offsets[bi * (K * (K - 1) / 2) + lo * K - lo * (lo + 1) / 2 + (hi - lo - 1)];
            max_plus_compact(cav, ak, bk, (k < l ? j->blocks : j->tblocks) + off, xs, n, j->xs + (jj * K + l) * L,
                             j->nxs[jj * K + l], L, outc, out);
        } else if (j->domains)
            max_plus_gather(cav, ak, bk, j->dist, j->nx, j->domains + (bi * K + k) * L, j->domains + (bi * K + l) * L, L,
                            xs, n, y0, y1, out);
        else
            max_plus(cav, ak, bk, j->dist, L, xs, n, y0, y1, out);
        /* the receiver's states outside [y0, y1) are invalid: their message is 0 and stays 0
         * (an invalid state's new message is 0, damped or not), so they are not touched */
        const uint8_t *valid = j->mask ? j->mask + (bi * K + l) * L : NULL;
        if (valid)
            for (int64_t y = y0; y < y1; y++)
                if (!valid[y]) out[y] = NEG;
        float m = out[y0];
        for (int64_t y = y0 + 1; y < y1; y++)
            if (out[y] > m) m = out[y];
        float *msg = j->messages + ((bi * K + k) * K + l) * L;
        float *bel = j->beliefs + (bi * K + l) * L;
        float worst = j->row_res[r];
        for (int64_t y = y0; y < y1; y++) {
            const float ad = update_state(j, msg, bel, y, valid && !valid[y] ? 0.0f : out[y] - m);
            if (ad > worst) worst = ad;
        }
        j->row_res[r] = worst;
    }
}

static void *run_job(void *arg) {
    job_t *j = (job_t *)arg;
    barrier_wait(j->barrier); /* start gate: the thread count is known after it */
    const int64_t rows = j->A * j->K;
    const int parties = __atomic_load_n(&j->barrier->parties, __ATOMIC_ACQUIRE);
    j->r0 = rows * j->index / parties;
    j->r1 = rows * (j->index + 1) / parties;
    const int64_t L = j->L;
    float *buf = (float *)malloc(5 * (size_t)L * sizeof(float));
    v8f *ub = (v8f *)aligned_alloc(32, (size_t)L * sizeof(v8f));
    for (int64_t k = 0; k < j->K; k++) {
        if (buf && ub) rows_of_sender(j, k, buf, buf + L, buf + 2 * L, buf + 3 * L, buf + 4 * L, ub);
        barrier_wait(j->barrier);
    }
    free(buf); free(ub);
    return NULL;
}

/* Returns 0 on success, -1 if memory or threads could not be had (nothing changed then
 * only if it failed before the first sender; the caller falls back and reports it). */
int SWEEP_ENTRY(float *messages, float *beliefs, const float *a, const float *b, const float *dist,
                          const float *blocks, const float *tblocks, const int64_t *offsets, const int64_t *domains, int64_t nx, const uint8_t *mask, double damping, const int64_t *act,
                          int64_t A, int64_t K, int64_t L, float *res, int nthreads) {
    const int64_t rows = A * K;
    float *row_res = (float *)calloc((size_t)rows, sizeof(float));
    /* the valid-state lists, wherever something is masked or read through domains / blocks */
    const int lists = mask || domains;
    int64_t *xs = lists ? (int64_t *)malloc((size_t)rows * (size_t)L * sizeof(int64_t)) : NULL;
    int64_t *ranges = lists ? (int64_t *)malloc(3 * (size_t)rows * sizeof(int64_t)) : NULL;
    if (!row_res || (lists && (!xs || !ranges))) {
        free(row_res); free(xs); free(ranges);
        return -1;
    }
    int64_t *nxs = ranges, *y0 = lists ? ranges + rows : NULL, *y1 = lists ? ranges + 2 * rows : NULL;
    for (int64_t jj = 0; lists && jj < A; jj++)
        for (int64_t k = 0; k < K; k++) {
            const int64_t r = jj * K + k;
            const uint8_t *valid = mask ? mask + (act[jj] * K + k) * L : NULL;
            int64_t n = 0, lo = L, hi = 0;
            for (int64_t x = 0; x < L; x++)
                if (!valid || valid[x]) {
                    xs[r * L + n++] = x;
                    if (x < lo) lo = x;
                    hi = x + 1;
                }
            if (n == 0) { /* no valid state (never made by the matcher): every state, as before */
                for (int64_t x = 0; x < L; x++) xs[r * L + x] = x;
                n = L; lo = 0; hi = L;
            }
            nxs[r] = n; y0[r] = lo; y1[r] = hi;
        }
    /* round 1 (one shared distance matrix) prunes; small problems are not worth the bounds */
    struct prune *prune = (!domains && !blocks && L >= 3 * PRUNE_G) ? prune_build(dist, L) : NULL;
    if (nthreads < 1) nthreads = 1;
    if (nthreads > rows) nthreads = (int)rows;
    job_t *jobs = (job_t *)calloc((size_t)nthreads, sizeof(job_t));
    pthread_t *threads = (pthread_t *)calloc((size_t)nthreads, sizeof(pthread_t));
    if (!jobs || !threads) {
        free(row_res); free(xs); free(ranges); free(jobs); free(threads); prune_free(prune);
        return -1;
    }
    barrier_t barrier;
    barrier.parties = 1 << 30; /* nobody passes the start gate before the count is set */
    barrier.waiting = 0;
    barrier.generation = 0;
    for (int t = 0; t < nthreads; t++) {
        job_t *j = &jobs[t];
        j->messages = messages; j->beliefs = beliefs; j->a = a; j->b = b; j->dist = dist; j->blocks = blocks; j->tblocks = tblocks; j->offsets = offsets;
        j->domains = domains; j->nx = nx; j->mask = mask; j->prune = prune;
        j->xs = xs; j->nxs = nxs; j->y0 = y0; j->y1 = y1;
        j->keep = (float)damping; j->take = (float)(1.0 - damping); j->damped = damping > 0;
        j->act = act; j->A = A; j->K = K; j->L = L; j->row_res = row_res;
        j->index = t; j->barrier = &barrier;
    }
    int started = 1;
    for (int t = 1; t < nthreads; t++) {
        if (pthread_create(&threads[t], NULL, run_job, &jobs[t]) != 0) break;
        started++;
    }
    __atomic_store_n(&barrier.parties, started, __ATOMIC_RELEASE);
    run_job(&jobs[0]);
    for (int t = 1; t < started; t++) pthread_join(threads[t], NULL);
    for (int64_t jj = 0; jj < A; jj++) {
        float m = 0.0f;
        for (int64_t l = 0; l < K; l++)
            if (row_res[jj * K + l] > m) m = row_res[jj * K + l];
        res[jj] = m;
    }
    free(row_res); free(xs); free(ranges); free(jobs); free(threads); prune_free(prune);
    return 0;
}

/* Round 2's compact distance blocks, each unordered marker pair once: for k < l (pairs in
 * row-major order of the upper triangle), at offsets[b * P + pair] (P = K (K - 1) / 2), the
 * n_k x n_l matrix out[i, j] = dist[domains[b, k, xs_k[i]], domains[b, l, xs_l[j]]] over the
 * valid states xs (mask NULL: all) in order, and in tout at the same offset its transpose. */
int GATHER_ENTRY(const float *dist, int64_t nx, const int64_t *domains, const uint8_t *mask, int64_t B, int64_t K,
                       int64_t L, const int64_t *offsets, float *out, float *tout) {
    int64_t *rows = (int64_t *)malloc((size_t)K * (size_t)L * sizeof(int64_t));
    int64_t *cnt = (int64_t *)malloc((size_t)K * sizeof(int64_t));
    if (!rows || !cnt) { free(rows); free(cnt); return -1; }
    const int64_t P = K * (K - 1) / 2;
    for (int64_t b = 0; b < B; b++) {
        for (int64_t k = 0; k < K; k++) { /* each marker's valid states' model vertices */
            int64_t n = 0;
            for (int64_t x = 0; x < L; x++)
                if (!mask || mask[(b * K + k) * L + x]) rows[k * L + n++] = domains[(b * K + k) * L + x];
            if (n == 0) /* no valid state: every state, as the sweep does */
                for (; n < L; n++) rows[k * L + n] = domains[(b * K + k) * L + n];
            cnt[k] = n;
        }
        int64_t p = 0;
        for (int64_t k = 0; k < K; k++)
            for (int64_t l = k + 1; l < K; l++, p++) {
                float *o = out + offsets[b * P + p], *t = tout + offsets[b * P + p];
                const int64_t nk = cnt[k], nl = cnt[l];
                for (int64_t x = 0; x < nk; x++) {
                    const float *dr = dist + rows[k * L + x] * nx;
                    for (int64_t y = 0; y < nl; y++) o[x * nl + y] = dr[rows[l * L + y]];
                }
                for (int64_t x = 0; x < nk; x++)
                    for (int64_t y = 0; y < nl; y++) t[y * nk + x] = o[x * nl + y];
            }
    }
    free(rows); free(cnt);
    return 0;
}

