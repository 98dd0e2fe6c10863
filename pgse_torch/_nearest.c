/* Nearest neighbours from squared distances, with torch.cdist's bits (pgse_torch/nearest.py).
 *
 * torch.cdist (the matrix-product path) computes a row of squared distances d, then
 * sqrt(clamp_min(d, 0)); ZoomOut takes the argmin (the first minimum) of each group of columns.
 * Here the argmin is found without the square roots and without a second pass over memory:
 * with c = max(d, 0) and m the smallest c of the group, sqrt is monotone, so the smallest root is
 * sqrt(m), and the first column whose root equals it is the first with c <= hi, hi the largest
 * float whose root is sqrt(m) (m or a float or two above it). The same index as torch's argmin of
 * the roots, bit for bit; a NaN in the group gives the first NaN's index, as torch's argmin does.
 *
 * Built for any CPU and, where the compiler can, for AVX2 (chosen at run time); both give the
 * same indices (min and max are exact).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#include "_cpu.h"

static PyModuleDef nearest_module = {PyModuleDef_HEAD_INIT, "_nearest_native", NULL, -1, NULL};
PyMODINIT_FUNC PyInit__nearest_native(void) { return PyModule_Create(&nearest_module); }

/* the largest float whose square root is sqrtf(m) (m >= 0, finite) */
static float root_ceiling(float m) {
    if (!isfinite(m)) return m;
    float s = sqrtf(m), h = m;
    for (;;) {
        float next = nextafterf(h, INFINITY);
        if (!(sqrtf(next) == s)) return h;
        h = next;
    }
}

/* the answer for one group, given its smallest clamped value m and whether it holds a NaN */
static int64_t first_at_most(const float *d, int64_t n, float m, int has_nan, float *value) {
    if (has_nan) {
        for (int64_t j = 0; j < n; j++)
            if (isnan(d[j])) {
                *value = d[j];
                return j;
            }
    }
    float hi = root_ceiling(m);
    for (int64_t j = 0; j < n; j++) {
        float c = d[j] < 0.0f ? 0.0f : d[j];
        if (c <= hi) {
            *value = m;
            return j;
        }
    }
    *value = m;
    return 0; /* not reached: m is one of the values */
}

static void group_generic(const float *d, int64_t n, int64_t *index, float *value) {
    float m = INFINITY;
    int has_nan = 0;
    for (int64_t j = 0; j < n; j++) {
        float x = d[j];
        has_nan |= isnan(x);
        float c = x < 0.0f ? 0.0f : x;
        m = c < m ? c : m;
    }
    *index = first_at_most(d, n, m, has_nan, value);
}

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#include <immintrin.h>
__attribute__((target("avx2"))) static void group_avx2(const float *d, int64_t n, int64_t *index, float *value) {
    __m256 zero = _mm256_setzero_ps(), m8 = _mm256_set1_ps(INFINITY), nan8 = _mm256_setzero_ps();
    int64_t j = 0;
    for (; j + 8 <= n; j += 8) {
        __m256 x = _mm256_loadu_ps(d + j);
        nan8 = _mm256_or_ps(nan8, _mm256_cmp_ps(x, x, _CMP_UNORD_Q));
        m8 = _mm256_min_ps(m8, _mm256_max_ps(x, zero)); /* a NaN lane gives 0 here; it is caught by nan8 */
    }
    float lanes[8];
    _mm256_storeu_ps(lanes, m8);
    float m = INFINITY;
    for (int t = 0; t < 8; t++) m = lanes[t] < m ? lanes[t] : m;
    int has_nan = _mm256_movemask_ps(nan8) != 0;
    for (; j < n; j++) {
        float x = d[j];
        has_nan |= isnan(x);
        float c = x < 0.0f ? 0.0f : x;
        m = c < m ? c : m;
    }
    *index = first_at_most(d, n, m, has_nan, value);
}
#else
#define group_avx2 group_generic
#endif

/* d: (rows, groups * width) squared distances, row-major. index: (rows, groups) the first
 * argmin of sqrt(max(d, 0)) in each group; value: (rows, groups) that group's smallest max(d, 0)
 * (its square root is the smallest distance). use: -1 the CPU's best build, 0 generic, 1 AVX2.
 * Returns the build used (0 / 1). */
int pgse_nearest_groups(const float *d, int64_t rows, int64_t groups, int64_t width, int64_t *index, float *value,
                        int use) {
    int avx2 = use < 0 ? pgse_cpu_has_avx2() : (use && pgse_cpu_has_avx2());
    for (int64_t r = 0; r < rows; r++)
        for (int64_t g = 0; g < groups; g++) {
            const float *seg = d + (r * groups + g) * width;
            if (avx2)
                group_avx2(seg, width, index + r * groups + g, value + r * groups + g);
            else
                group_generic(seg, width, index + r * groups + g, value + r * groups + g);
        }
    return avx2;
}
