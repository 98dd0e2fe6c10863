/* One sequential max-product LBP sweep as a single native call (see pgse_torch/_sweep.py).
 *
 * The same arithmetic as the eager torch schedule in pgse_torch/lbp.py, operation for
 * operation, in float32: out[y] = max_x ((a * D[x, y]) + b) * D[x, y] + cav[x], then the
 * message is normalised to a maximum of 0 and damped. Compiled without floating-point
 * contraction (no fused multiply-add) so results are bit-identical to torch.
 *
 * It is built as a Python extension module only so that setuptools compiles it; the
 * module is empty and the function is called through ctypes (which releases the GIL).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <pthread.h>
#include <sched.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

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
    const float *a, *b, *dist, *blocks;
    const int64_t *domains;
    int64_t nx;
    const uint8_t *mask;
    float keep, take;
    int damped;
    const int64_t *act;
    int64_t A, K, L;
    float *row_res;
    int64_t r0, r1;
    int nthreads, index;
    barrier_t *barrier;
} job_t;

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define CLONES __attribute__((target_clones("avx2", "default")))
#else
#define CLONES
#endif

CLONES static void max_plus(const float *cav, float ak, float bk, const float *dist, int64_t L, float *out) {
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t x = 0; x < L; x++) {
        const float cx = cav[x];
        const float *dr = dist + x * L;
        for (int64_t y = 0; y < L; y++) {
            float d = dr[y];
            float t = d * ak;
            t = t + bk;
            t = t * d;
            t = t + cx;
            out[y] = t > out[y] ? t : out[y];
        }
    }
}

CLONES static void max_plus_gather(const float *cav, float ak, float bk, const float *dist, int64_t nx,
                                   const int64_t *rows, const int64_t *cols, int64_t L, float *out) {
    for (int64_t y = 0; y < L; y++) out[y] = NEG;
    for (int64_t x = 0; x < L; x++) {
        const float cx = cav[x];
        const float *dr = dist + rows[x] * nx;
        for (int64_t y = 0; y < L; y++) {
            float d = dr[cols[y]];
            float t = d * ak;
            t = t + bk;
            t = t * d;
            t = t + cx;
            out[y] = t > out[y] ? t : out[y];
        }
    }
}

static void rows_of_sender(job_t *j, int64_t k, float *cav, float *out, float *tbuf) {
    const int64_t K = j->K, L = j->L;
    for (int64_t r = j->r0; r < j->r1; r++) {
        const int64_t jj = r / K, l = r % K;
        if (l == k) continue; /* no self-message: its update is exactly zero */
        const int64_t bi = j->act[jj];
        const float *bel_k = j->beliefs + (bi * K + k) * L;
        const float *msg_lk = j->messages + ((bi * K + l) * K + k) * L;
        for (int64_t x = 0; x < L; x++) cav[x] = bel_k[x] - msg_lk[x];
        const float ak = j->a[(bi * K + k) * K + l], bk = j->b[(bi * K + k) * K + l];
        if (j->blocks) {
            /* blocks hold each unordered pair once (k < l, rows: k's states); the other
             * direction reads the transpose, made here in a buffer that stays in cache */
            const int64_t lo = k < l ? k : l, hi = k < l ? l : k;
            const float *blk = j->blocks + (bi * (K * (K - 1) / 2) + lo * K - lo * (lo + 1) / 2 + (hi - lo - 1)) * L * L;
            if (k < l) {
                max_plus(cav, ak, bk, blk, L, out);
            } else {
                for (int64_t x = 0; x < L; x++)
                    for (int64_t y = 0; y < L; y++) tbuf[x * L + y] = blk[y * L + x];
                max_plus(cav, ak, bk, tbuf, L, out);
            }
        } else if (j->domains)
            max_plus_gather(cav, ak, bk, j->dist, j->nx, j->domains + (bi * K + k) * L, j->domains + (bi * K + l) * L, L, out);
        else
            max_plus(cav, ak, bk, j->dist, L, out);
        const uint8_t *valid = j->mask ? j->mask + (bi * K + l) * L : NULL;
        if (valid)
            for (int64_t y = 0; y < L; y++)
                if (!valid[y]) out[y] = NEG;
        float m = out[0];
        for (int64_t y = 1; y < L; y++)
            if (out[y] > m) m = out[y];
        float *msg = j->messages + ((bi * K + k) * K + l) * L;
        float *bel = j->beliefs + (bi * K + l) * L;
        float worst = j->row_res[r];
        for (int64_t y = 0; y < L; y++) {
            float v = out[y] - m;
            if (valid && !valid[y]) v = 0.0f;
            const float old = msg[y];
            const float upd = j->damped ? (j->keep * old) + (j->take * v) : v;
            const float delta = upd - old;
            msg[y] = upd;
            bel[y] = bel[y] + delta;
            const float ad = delta < 0 ? -delta : delta;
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
    const size_t tl = j->blocks ? (size_t)j->L * (size_t)j->L : 0;
    float *buf = (float *)malloc((2 * (size_t)j->L + tl) * sizeof(float));
    for (int64_t k = 0; k < j->K; k++) {
        if (buf) rows_of_sender(j, k, buf, buf + j->L, buf + 2 * j->L);
        barrier_wait(j->barrier);
    }
    free(buf);
    return NULL;
}

/* Returns 0 on success, -1 if memory or threads could not be had (nothing changed then
 * only if it failed before the first sender; the caller falls back and reports it). */
int pgse_sequential_sweep(float *messages, float *beliefs, const float *a, const float *b, const float *dist,
                          const float *blocks, const int64_t *domains, int64_t nx, const uint8_t *mask, double damping, const int64_t *act,
                          int64_t A, int64_t K, int64_t L, float *res, int nthreads) {
    const int64_t rows = A * K;
    float *row_res = (float *)calloc((size_t)rows, sizeof(float));
    if (!row_res) return -1;
    if (nthreads < 1) nthreads = 1;
    if (nthreads > rows) nthreads = (int)rows;
    job_t *jobs = (job_t *)calloc((size_t)nthreads, sizeof(job_t));
    pthread_t *threads = (pthread_t *)calloc((size_t)nthreads, sizeof(pthread_t));
    if (!jobs || !threads) {
        free(row_res); free(jobs); free(threads);
        return -1;
    }
    barrier_t barrier;
    barrier.parties = 1 << 30; /* nobody passes the start gate before the count is set */
    barrier.waiting = 0;
    barrier.generation = 0;
    for (int t = 0; t < nthreads; t++) {
        job_t *j = &jobs[t];
        j->messages = messages; j->beliefs = beliefs; j->a = a; j->b = b; j->dist = dist; j->blocks = blocks;
        j->domains = domains; j->nx = nx; j->mask = mask;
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
    free(row_res); free(jobs); free(threads);
    return 0;
}

/* Round 2's distance blocks, each unordered marker pair once: for k < l (pairs in row-major
 * order of the upper triangle) out[b, pair, x, y] = dist[domains[b, k, x], domains[b, l, y]]. */
void pgse_gather_blocks(const float *dist, int64_t nx, const int64_t *domains, int64_t B, int64_t K, int64_t L, float *out) {
    float *o = out;
    for (int64_t b = 0; b < B; b++)
        for (int64_t k = 0; k < K; k++) {
            const int64_t *rows = domains + (b * K + k) * L;
            for (int64_t l = k + 1; l < K; l++) {
                const int64_t *cols = domains + (b * K + l) * L;
                for (int64_t x = 0; x < L; x++) {
                    const float *dr = dist + rows[x] * nx;
                    for (int64_t y = 0; y < L; y++) o[x * L + y] = dr[cols[y]];
                }
                o += L * L;
            }
        }
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sweep_native", "native LBP sweep (called through ctypes)", -1, NULL};

PyMODINIT_FUNC PyInit__sweep_native(void) { return PyModule_Create(&module); }
