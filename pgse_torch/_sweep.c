/* One sequential max-product LBP sweep as a single native call (see pgse_torch/_sweep.py).
 *
 * The same arithmetic as the eager torch schedule in pgse_torch/lbp.py, operation for
 * operation, in float32: out[y] = max_x ((a * D[x, y]) + b) * D[x, y] + cav[x], then the
 * message is normalised to a maximum of 0 and damped. Compiled without floating-point
 * contraction (no fused multiply-add) so results are bit-identical to torch.
 *
 * Round 1 (all markers share one L x L distance matrix) prunes exactly: a sender state x whose
 * term cannot reach the message's value at any receiver state of a group is skipped for that
 * group (see max_plus_pruned). The max is exact and order-free, so the message is the same to
 * the bit.
 *
 * The implementation is _sweep_impl.h, compiled twice: here for any CPU, and in _sweep_avx2.c for
 * AVX2 (the whole loop nest in 256-bit vectors, and the pruning's state scan by movemask), chosen
 * at run time by the CPU. Both builds run the same float32 operations in the same order without
 * contraction, so they give the same bits (tests/test_lbp.py compares them).
 *
 * It is built as a Python extension module only so that setuptools compiles it; the
 * module is empty and the function is called through ctypes (which releases the GIL).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define SWEEP_ENTRY sweep_generic
#define GATHER_ENTRY gather_generic
#include "_sweep_impl.h"
#include "_cpu.h"
#define use_avx2 pgse_cpu_has_avx2

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
int pgse_sequential_sweep_avx2(float *, float *, const float *, const float *, const float *, const float *,
                               const float *, const int64_t *, const int64_t *, int64_t, const uint8_t *, double,
                               const int64_t *, int64_t, int64_t, int64_t, float *, int);
int pgse_gather_blocks_avx2(const float *, int64_t, const int64_t *, const uint8_t *, int64_t, int64_t, int64_t,
                            const int64_t *, float *, float *);
#else
#define pgse_sequential_sweep_avx2 sweep_generic
#define pgse_gather_blocks_avx2 gather_generic
#endif

/* 1: the AVX2 build runs (the CPU has AVX2), 0: the generic one. force: -1 asks, 0 / 1 sets it
 * (tests compare the two builds). */
static int avx2_mode = -1;
int pgse_sweep_avx2(int force) {
    if (force >= 0) avx2_mode = force ? use_avx2() : 0;
    if (avx2_mode < 0) avx2_mode = use_avx2();
    return avx2_mode;
}

int pgse_sequential_sweep(float *messages, float *beliefs, const float *a, const float *b, const float *dist,
                          const float *blocks, const float *tblocks, const int64_t *offsets, const int64_t *domains,
                          int64_t nx, const uint8_t *mask, double damping, const int64_t *act, int64_t A, int64_t K,
                          int64_t L, float *res, int nthreads) {
    return (pgse_sweep_avx2(-1) ? pgse_sequential_sweep_avx2 : sweep_generic)(
        messages, beliefs, a, b, dist, blocks, tblocks, offsets, domains, nx, mask, damping, act, A, K, L, res, nthreads);
}

int pgse_gather_blocks(const float *dist, int64_t nx, const int64_t *domains, const uint8_t *mask, int64_t B, int64_t K,
                       int64_t L, const int64_t *offsets, float *out, float *tout) {
    return (pgse_sweep_avx2(-1) ? pgse_gather_blocks_avx2 : gather_generic)(dist, nx, domains, mask, B, K, L, offsets,
                                                                          out, tout);
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_sweep_native", "native LBP sweep (called through ctypes)", -1, NULL};

PyMODINIT_FUNC PyInit__sweep_native(void) { return PyModule_Create(&module); }
