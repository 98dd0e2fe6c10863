/* Two inner loops of the quadric simplification (simplify.py), native and bit-identical.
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
 * The module itself is empty; the functions are called through ctypes (simplify.py falls back to
 * numpy where the extension was not built).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>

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

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_simplify_native",
                                    "native loops of the quadric simplification (called through ctypes)", -1, NULL};

PyMODINIT_FUNC PyInit__simplify_native(void) { return PyModule_Create(&module); }
