/* Inner loops of the mesh code (simplify.py, topology.py), native and bit-identical to the numpy
 * code they replace (tests/test_mesh.py compares each).
 *
 * pgse_collapse_costs: the cost of each half-edge collapse u -> w, the quadric error of w's
 * position under q[u] + q[w] plus a tiny edge-length term. numpy computes it as
 * einsum("ij,ijk,ik->i", ph, q[u] + q[w], ph) + 1e-12 * sum((v[u] - v[w])**2, 1) with
 * ph = (v[w], 1): every term ((ph_j * qs_jk) * ph_k) added in turn to a sum that starts at 0,
 * j outer, k inner, then the squares summed left to right. This loop does the same operations in
 * the same order, in double, compiled without contraction (-ffp-contract=off), so the costs are
 * the same bits (tests/test_prepare.py compares the two), without the (C, 4, 4) temporaries.
 *
 * pgse_pick_collapses: the greedy pick of _independent_collapses (cheapest first, no two
 * collapses within one ring of each other), and pgse_edge_links: the vertex adjacency and the
 * link condition's common-neighbour counts of _collapse_directions: integer work only.
 *
 * pgse_unique_edges: topology.unique_edges (np.unique of the sides' keys lo * n + hi) by buckets
 * of the smaller end, each sorted by the larger: the same sorted edges, inverse and counts.
 * pgse_stable_buckets: a stable argsort of small non-negative integers (a counting sort), with
 * each value's first position: the same order as np.argsort(kind="stable").
 *
 * pgse_face_geometry and pgse_collapse_ok: simplify._geometry (each triangle's normal times twice
 * its area, twice its area and its quality) and simplify._collapse_ok (no face around u flips,
 * degenerates or becomes a sliver when u moves to w), the same operations in the same order as
 * numpy's (np.cross's products and differences, einsum's dot of 3 in its order, NaN
 * through np.maximum / np.minimum as numpy propagates it), without the per-corner temporaries.
 * pgse_quadrics: simplify._quadrics' sums, each term added in np.add.at's order.
 *
 * The module itself is empty; the functions are called through ctypes (_native.py; the numpy code
 * runs where the extension was not built).
 */
#define _GNU_SOURCE /* qsort_r */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* np.maximum / np.minimum: a NaN on either side gives NaN */
static double np_max(double a, double b) { return (isnan(a) || isnan(b)) ? (isnan(a) ? a : b) : (a > b ? a : b); }
static double np_min(double a, double b) { return (isnan(a) || isnan(b)) ? (isnan(a) ? a : b) : (a < b ? a : b); }

/* einsum("ij,ij->i") of one row of three, as numpy 2's einsum adds it (its vectorized inner loop
 * pairs the first and third products, then adds the second: checked bit for bit by the tests) */
static double dot3(const double *a, const double *b) {
    double acc = a[0] * b[0] + a[2] * b[2];
    return acc + a[1] * b[1];
}

static void tri_geometry(const double *v, int64_t ia, int64_t ib, int64_t ic, double *nrm, double *area2,
                         double *quality) {
    const double *p0 = v + 3 * ia, *p1 = v + 3 * ib, *p2 = v + 3 * ic;
    double e0[3], e1[3], e2[3], m[3];
    for (int k = 0; k < 3; k++) {
        e0[k] = p1[k] - p0[k];
        e1[k] = p2[k] - p1[k];
        e2[k] = p0[k] - p2[k];
        m[k] = -e2[k];
    }
    nrm[0] = e0[1] * m[2] - e0[2] * m[1];
    nrm[1] = e0[2] * m[0] - e0[0] * m[2];
    nrm[2] = e0[0] * m[1] - e0[1] * m[0];
    double a = sqrt(dot3(nrm, nrm));
    double perim2 = dot3(e0, e0) + dot3(e1, e1);
    perim2 = perim2 + dot3(e2, e2);
    *area2 = a;
    *quality = (1.7320508075688772 * a) / np_max(perim2, 1e-300);
}

void pgse_face_geometry(const double *v, const int64_t *f, int64_t F, double *nrm, double *area2, double *quality) {
    for (int64_t t = 0; t < F; t++)
        tri_geometry(v, f[3 * t], f[3 * t + 1], f[3 * t + 2], nrm + 3 * t, area2 + t, quality + t);
}

/* ok[c] = 1 where collapse u[c] -> w[c] is allowed: every face around u (corners order[ptr[u]:
 * ptr[u + 1]], face = corner / 3) that does not hold w keeps its normal within min_cos of the old
 * one, a positive area and a quality of at least min(min_quality, its old quality). */
void pgse_collapse_ok(const double *v, const int64_t *f, const int64_t *order, const int64_t *ptr, const double *nrm,
                      const double *area2, const double *quality, const int64_t *u, const int64_t *w, int64_t n,
                      double min_cos, double min_quality, uint8_t *ok) {
    for (int64_t c = 0; c < n; c++) {
        int64_t uu = u[c], ww = w[c];
        int good = 1;
        for (int64_t k = ptr[uu]; k < ptr[uu + 1] && good; k++) {
            int64_t face = order[k] / 3;
            const int64_t *fo = f + 3 * face;
            if (fo[0] == ww || fo[1] == ww || fo[2] == ww) continue; /* it disappears */
            int64_t a = fo[0] == uu ? ww : fo[0], b = fo[1] == uu ? ww : fo[1], d = fo[2] == uu ? ww : fo[2];
            double n_new[3], a_new, q_new;
            tri_geometry(v, a, b, d, n_new, &a_new, &q_new);
            double a_old = area2[face], q_old = quality[face];
            double cosang = dot3(nrm + 3 * face, n_new) / np_max(a_old * a_new, 1e-300);
            if (cosang < min_cos || a_new <= 1e-12 * np_max(a_old, 1e-300) || q_new < np_min(min_quality, q_old))
                good = 0;
        }
        ok[c] = (uint8_t)good;
    }
}

/* The quadrics q (n, 4, 4), zeroed here: each face t's term ((0.5 * area2[t]) * p[t, a]) * p[t, b]
 * added at its corners 0, 1, 2 (all faces for corner 0, then corner 1, then 2), then each boundary
 * side's ((weight[s]) * bp[s, a]) * bp[s, b] at its two ends: the additions np.add.at makes, in its
 * order (face planes p (F, 4), boundary planes bp (B, 4), weight = boundary_weight * length^2). */
void pgse_quadrics(const int64_t *faces, const double *area2, const double *p, int64_t F, const int64_t *sides,
                   const double *weight, const double *bp, int64_t B, int64_t n, double *q) {
    memset(q, 0, (size_t)n * 16 * sizeof(double));
    for (int j = 0; j < 3; j++)
        for (int64_t t = 0; t < F; t++) {
            double *qv = q + 16 * faces[3 * t + j];
            const double *pt = p + 4 * t;
            const double h = 0.5 * area2[t];
            for (int a = 0; a < 4; a++)
                for (int b = 0; b < 4; b++) qv[4 * a + b] += (h * pt[a]) * pt[b];
        }
    for (int j = 0; j < 2; j++)
        for (int64_t t = 0; t < B; t++) {
            double *qv = q + 16 * sides[2 * t + j];
            const double *pt = bp + 4 * t;
            for (int a = 0; a < 4; a++)
                for (int b = 0; b < 4; b++) qv[4 * a + b] += (weight[t] * pt[a]) * pt[b];
        }
}

void pgse_collapse_costs(const double *v, const double *q, const int64_t *u, const int64_t *w, int64_t n,
                         double *out) {
    for (int64_t c = 0; c < n; c++) {
        const double *pu = v + 3 * u[c], *pw = v + 3 * w[c];
        const double *qu = q + 16 * u[c], *qw = q + 16 * w[c];
        const double ph[4] = {pw[0], pw[1], pw[2], 1.0};
        double acc = 0.0;
        for (int j = 0; j < 4; j++)
            for (int k = 0; k < 4; k++) {
                double t = (ph[j] * (qu[4 * j + k] + qw[4 * j + k])) * ph[k];
                acc = t + acc;
            }
        double dx = pu[0] - pw[0], dy = pu[1] - pw[1], dz = pu[2] - pw[2];
        double s = dx * dx + dy * dy;
        s = s + dz * dz;
        out[c] = acc + 1e-12 * s;
    }
}

/* For each candidate i of part (in order) whose ends u[i], w[i] are both unmarked: select it,
 * mark both ends and their neighbours (CSR indptr/indices), until `need` are selected in all
 * (`have` already). Writes the selected ends to sel_u/sel_w from index `have`; returns the new
 * count. */
int64_t pgse_pick_collapses(const int64_t *part, int64_t n, const int64_t *u, const int64_t *w, const int64_t *indptr,
                            const int64_t *indices, uint8_t *marked, int64_t need, int64_t have, int64_t *sel_u,
                            int64_t *sel_w) {
    for (int64_t t = 0; t < n && have < need; t++) {
        int64_t i = part[t], a = u[i], b = w[i];
        if (marked[a] || marked[b]) continue;
        sel_u[have] = a;
        sel_w[have] = b;
        have++;
        for (int64_t e = indptr[a]; e < indptr[a + 1]; e++) marked[indices[e]] = 1;
        for (int64_t e = indptr[b]; e < indptr[b + 1]; e++) marked[indices[e]] = 1;
        marked[a] = marked[b] = 1;
    }
    return have;
}

/* The vertex adjacency of the undirected edges (E, 2) of an n-vertex mesh as CSR (indptr (n + 1),
 * indices (2 E); each row's neighbours in edge order) and, per edge, how many neighbours its two
 * ends share (the link condition's count). Integer work only. Returns 0, or -1 if out of memory. */
int pgse_edge_links(const int64_t *edges, int64_t E, int64_t n, int64_t *indptr, int64_t *indices, int64_t *common) {
    int64_t *fill = calloc((size_t)n + 1, sizeof(int64_t));
    uint8_t *mark = calloc((size_t)n + 1, 1);
    if (!fill || !mark) { free(fill); free(mark); return -1; }
    for (int64_t i = 0; i <= n; i++) indptr[i] = 0;
    for (int64_t e = 0; e < E; e++) { indptr[edges[2 * e] + 1]++; indptr[edges[2 * e + 1] + 1]++; }
    for (int64_t i = 0; i < n; i++) indptr[i + 1] += indptr[i];
    for (int64_t e = 0; e < E; e++) {
        int64_t a = edges[2 * e], b = edges[2 * e + 1];
        indices[indptr[a] + fill[a]++] = b;
        indices[indptr[b] + fill[b]++] = a;
    }
    for (int64_t e = 0; e < E; e++) {
        int64_t a = edges[2 * e], b = edges[2 * e + 1], c = 0;
        for (int64_t t = indptr[a]; t < indptr[a + 1]; t++) mark[indices[t]] = 1;
        for (int64_t t = indptr[b]; t < indptr[b + 1]; t++) c += mark[indices[t]];
        for (int64_t t = indptr[a]; t < indptr[a + 1]; t++) mark[indices[t]] = 0;
        common[e] = c;
    }
    free(fill);
    free(mark);
    return 0;
}

/* The order that sorts values (n of them, each in [0, m)) stably, and ptr (m + 1): value v's
 * positions are order[ptr[v]:ptr[v + 1]]. Returns 0, or -1 for a value outside [0, m). */
int pgse_stable_buckets(const int64_t *values, int64_t n, int64_t m, int64_t *order, int64_t *ptr) {
    for (int64_t v = 0; v <= m; v++) ptr[v] = 0;
    for (int64_t i = 0; i < n; i++) {
        if (values[i] < 0 || values[i] >= m) return -1;
        ptr[values[i] + 1]++;
    }
    for (int64_t v = 0; v < m; v++) ptr[v + 1] += ptr[v];
    int64_t *fill = malloc((size_t)(m + 1) * sizeof(int64_t));
    if (!fill) return -2;
    memcpy(fill, ptr, (size_t)(m + 1) * sizeof(int64_t));
    for (int64_t i = 0; i < n; i++) order[fill[values[i]]++] = i;
    free(fill);
    return 0;
}

static int cmp_side(const void *x, const void *y, void *ctx) {
    const int64_t *hi = ctx, a = hi[*(const int64_t *)x], b = hi[*(const int64_t *)y];
    return (a > b) - (a < b);
}

/* The unique undirected edges of faces (F, 3) on n vertices: side s = 3 f + j joins corners j and
 * j + 1 of face f. Writes edges (E, 2) in increasing order of lo * n + hi (lo < hi... or lo = hi
 * for a degenerate side), face_edge (3 F) the edge of each side, counts (E) the sides of each edge;
 * returns E, -1 for a vertex id outside [0, n), -2 if out of memory. */
int64_t pgse_unique_edges(const int64_t *faces, int64_t F, int64_t n, int64_t *edges, int64_t *face_edge,
                          int64_t *counts) {
    const int64_t S = 3 * F;
    int64_t *lo = malloc((size_t)(S + 1) * sizeof(int64_t)), *hi = malloc((size_t)(S + 1) * sizeof(int64_t));
    int64_t *order = malloc((size_t)(S + 1) * sizeof(int64_t)), *ptr = malloc((size_t)(n + 1) * sizeof(int64_t));
    int64_t E = -2;
    if (!lo || !hi || !order || !ptr) goto done;
    for (int64_t s = 0; s < S; s++) {
        const int64_t f = s / 3, j = s % 3, a = faces[3 * f + j], b = faces[3 * f + (j + 1) % 3];
        if (a < 0 || a >= n || b < 0 || b >= n) { E = -1; goto done; }
        lo[s] = a < b ? a : b;
        hi[s] = a < b ? b : a;
    }
    E = pgse_stable_buckets(lo, S, n, order, ptr);
    if (E != 0) goto done;
    for (int64_t v = 0; v < n; v++) { /* each bucket (same lo) by hi: insertion sort, qsort if long */
        int64_t *o = order + ptr[v];
        const int64_t d = ptr[v + 1] - ptr[v];
        if (d > 32) {
            qsort_r(o, (size_t)d, sizeof(int64_t), cmp_side, hi);
            continue;
        }
        for (int64_t i = 1; i < d; i++) {
            const int64_t t = o[i], h = hi[t];
            int64_t k = i - 1;
            while (k >= 0 && hi[o[k]] > h) { o[k + 1] = o[k]; k--; }
            o[k + 1] = t;
        }
    }
    for (int64_t t = 0; t < S; t++) {
        const int64_t s = order[t];
        if (E == 0 || edges[2 * (E - 1)] != lo[s] || edges[2 * (E - 1) + 1] != hi[s]) {
            edges[2 * E] = lo[s];
            edges[2 * E + 1] = hi[s];
            counts[E++] = 0;
        }
        face_edge[s] = E - 1;
        counts[E - 1]++;
    }
done:
    free(lo); free(hi); free(order); free(ptr);
    return E;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_mesh_native",
                                    "native loops of the mesh code (called through ctypes)", -1, NULL};

PyMODINIT_FUNC PyInit__mesh_native(void) { return PyModule_Create(&module); }
