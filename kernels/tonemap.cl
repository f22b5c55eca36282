// The wall's 8-bit frame from the compacted relit pixels, on the device (LANES pixels per
// work-item; vf and vi from the lanes.cl prelude): the float32 twin of
// station.subject.tonemap (scale by the exposure, clip at white, the sRGB curve; NaN black).
//
// linear holds relight.cl's output planes r g b (stride floats each) for the first
// counters[0] pixels, whose image index (y * width + x) is index; only those pixels are
// written, the background being black already (normals_compact). A pixel with a value that is
// not finite is counted in counters[1], so the host can refuse the frame before a wall sees it.

inline vi srgb8(const vf linear)
{
    const vf x = fmin(fmax(linear, 0.0f), 1.0f);  // fmax(NaN, 0) is 0; +inf clips to white
    const vf s = select(1.055f * native_exp2(native_log2(x) * (1.0f / 2.4f)) - 0.055f, 12.92f * x, islessequal(x, 0.0031308f));
    return CONVERT_VI(rint(s * 255.0f));
}

__kernel void tonemap(__global int *counters, const int stride, __global const float *linear,
                      __global const int *index, const float exposure, __global uchar *srgb)
{
    // LANES pixels per work-item: the curve in vectors, then each pixel's three bytes.
    const int o = get_global_id(0) * LANES, count = counters[0];
    if (o >= count)
        return;
    const vf r = VLOAD(0, linear + o), g = VLOAD(0, linear + stride + o), b = VLOAD(0, linear + 2 * stride + o);
    int codes[3][LANES];
    VSTORE(srgb8(r * exposure), 0, codes[0]);
    VSTORE(srgb8(g * exposure), 0, codes[1]);
    VSTORE(srgb8(b * exposure), 0, codes[2]);
    const vi finite = isfinite(r) & isfinite(g) & isfinite(b);
    int bad = 0;
    const int lanes = min(LANES, count - o);
    int ok[LANES];
    VSTORE(finite, 0, ok);
    for (int i = 0; i < lanes; ++i) {
        __global uchar *out = srgb + 3 * index[o + i];
        out[0] = codes[0][i];
        out[1] = codes[1][i];
        out[2] = codes[2][i];
        bad += ok[i] == 0;
    }
    if (bad)
        atomic_add(counters + 1, bad);
}

// The linear frame (width × height × 3, black background) for a wall that asks for it.
__kernel void scatter_linear(__global const int *count, const int stride, __global const float *linear,
                             __global const int *index, __global float *frame)
{
    const int i = get_global_id(0);
    if (i >= *count)
        return;
    __global float *out = frame + 3 * index[i];
    out[0] = linear[i];
    out[1] = linear[stride + i];
    out[2] = linear[2 * stride + i];
}
