// Peak single-precision FMA throughput: four independent float8 chains per work-item.
// Used to rank CPU platforms (PoCL builds differ by ~8x on the same CPU).
__kernel void fma_probe(__global float *out, const float a, const float b, const int iterations)
{
    const float g = (float)get_global_id(0);
    float8 x0 = (float8)(g), x1 = x0 + 1.0f, x2 = x0 + 2.0f, x3 = x0 + 3.0f;
    for (int i = 0; i < iterations; ++i) {
        x0 = fma(x0, a, b);
        x1 = fma(x1, a, b);
        x2 = fma(x2, a, b);
        x3 = fma(x3, a, b);
    }
    const float8 s = x0 + x1 + x2 + x3;
    out[get_global_id(0)] = s.s0 + s.s1 + s.s2 + s.s3 + s.s4 + s.s5 + s.s6 + s.s7;
}
