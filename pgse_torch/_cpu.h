/* Whether this CPU has AVX2 (the native code's AVX2 builds are chosen at run time by it). */
#ifndef PGSE_CPU_H
#define PGSE_CPU_H
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
#define PGSE_X86 1
static int pgse_cpu_has_avx2(void) {
    static int has = -1;
    if (has < 0) {
        __builtin_cpu_init();
        has = __builtin_cpu_supports("avx2") ? 1 : 0;
    }
    return has;
}
#else
static int pgse_cpu_has_avx2(void) { return 0; }
#endif
#endif
