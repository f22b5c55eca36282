// Single-precision multiply-add throughput: eight independent chains of LANES-wide vectors
// per work-item, enough to cover the latency of both FMA pipes on this CPU.
//
// BUILTIN 0 writes x * a + b for the compiler to contract (with -cl-mad-enable): the
// device's peak, which the benchmarks report fractions of. BUILTIN 1 calls fma(), which some
// PoCL builds leave as a library call: the gap between platforms that ranking them needs
// (pip's PoCL 3.0 is ~6× slower there, and in the real kernels, than Debian's 3.1).

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
typedef CAT(float, LANES) vecf;
#if BUILTIN
#define STEP(x) x = fma(x, a, b)
#else
#define STEP(x) x = x * a + b
#endif

__kernel void fma_probe(__global float *out, const float a, const float b, const int iterations)
{
    const float g = (float)get_global_id(0);
    vecf x0 = (vecf)(g), x1 = x0 + 1.0f, x2 = x0 + 2.0f, x3 = x0 + 3.0f, x4 = x0 + 4.0f, x5 = x0 + 5.0f,
         x6 = x0 + 6.0f, x7 = x0 + 7.0f;
    for (int i = 0; i < iterations; ++i) {
        STEP(x0);
        STEP(x1);
        STEP(x2);
        STEP(x3);
        STEP(x4);
        STEP(x5);
        STEP(x6);
        STEP(x7);
    }
    const vecf s = x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7;
    float lanes[LANES], sum = 0.0f;  // every lane is used, so none of the work is dead
    CAT(vstore, LANES)(s, 0, lanes);
    for (int i = 0; i < LANES; ++i)
        sum += lanes[i];
    out[get_global_id(0)] = sum;
}
