/* The native LBP sweep (_sweep_impl.h) compiled for AVX2; _sweep.c calls it where the CPU has
 * AVX2. Same operations, same order, no contraction: the same bits as the generic build. */
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#pragma GCC target("avx2")
#define PGSE_AVX2 1
#define SWEEP_ENTRY pgse_sequential_sweep_avx2
#define GATHER_ENTRY pgse_gather_blocks_avx2
#include "_sweep_impl.h"
#endif
