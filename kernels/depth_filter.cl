// Depth as the normals kernel reads it, made on the device from the subject's raw frame: the
// float32 twin of station.subject.normals.bilateral_depth (SMOOTH 1) or of its plain masking
// (SMOOTH 0).
//
// depth is the raw frame (metres, width × height), mask 1 where the source saw the subject.
// A pixel has depth where the mask is set and the depth is finite and positive. The output is
// the normals kernel's padded layout (normals.cl): row y starts at (y + 1) * PITCH + 1, and the
// border and row tails, NaN, are written once by the host and never touched here.
//
// SMOOTH 1: OpenCV's bilateral filter on log depth as the reference has it, over the round
// window of RADIUS (offsets with dx² + dy² <= RADIUS²), spatial σ SPACE pixels, range σ RANGE
// in log depth, the border reflected as OpenCV's BORDER_REFLECT_101. A neighbour without
// depth has no weight (the reference gives it a log depth 30 away: a weight of exactly 0).
// log_depth first writes log z into a buffer padded by RADIUS on every side (LOG_PITCH floats
// a row), so the filter's eight lanes load their neighbours as one vector.

#define MISSING (-1.0e4f)  // a log depth no neighbour's weight survives: exp(-1e8 / 2σ²) is 0

inline int reflect101(int i, const int n)
{
    i = i < 0 ? -i : i;
    i = i >= n ? 2 * n - 2 - i : i;
    return clamp(i, 0, n - 1);  // an image narrower than the radius: the edge pixel
}

inline float8 exp2_weight(const float8 x)
{
    // 2^x for x <= 0 as 2^i · 2^f, f in [-1/2, 1/2], with a degree-5 polynomial for 2^f
    // (relative error under 3e-6): the library's exp was half the filter's time.
    const float8 t = fmax(x, -126.0f);
    const float8 i = rint(t), f = t - i;
    const float8 p = 1.0f + f * (0.693147182f + f * (0.240226507f + f * (0.0555041087f + f * (0.00961812911f + f * 0.00133335581f))));
    return p * as_float8((convert_int8(i) + 127) << 23);
}

inline bool has_depth(const float z, const uchar m) { return m != 0 && isfinite(z) && z > 0.0f; }

#if SMOOTH
__kernel void log_depth(__global const float *depth, __global const uchar *mask, const int width,
                        const int height, __global float *logz)
{
    const int px = get_global_id(0), py = get_global_id(1);
    if (px >= width + 2 * RADIUS || py >= height + 2 * RADIUS)
        return;
    const int i = reflect101(py - RADIUS, height) * width + reflect101(px - RADIUS, width);
    const float z = depth[i];
    logz[py * LOG_PITCH + px] = has_depth(z, mask[i]) ? log(z) : MISSING;
}

__kernel void smooth_depth(__global const float *logz, const int width, const int height, __global float *out)
{
    const int x0 = get_global_id(0) * 8, y = get_global_id(1);
    if (x0 >= width || y >= height)
        return;
    __global const float *centre = logz + (y + RADIUS) * LOG_PITCH + RADIUS + x0;
    const float8 lanes = (float8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f) + (float)x0;
    const float8 c = vload8(0, centre);
    const int8 has = isgreater(c, (float8)(MISSING * 0.5f)) & isless(lanes, (float8)((float)width));
    __global float *o = out + (y + 1) * PITCH + 1 + x0;
    if (!any(has)) {
        vstore8((float8)(NAN), 0, o);
        return;
    }
    // The weight exp(-d²/2σr² - r²/2σs²) as 2^(d² · to_range + r² · to_space).
    const float to_range = -0.5f / (RANGE * RANGE) * 1.44269504f, to_space = -0.5f / (SPACE * SPACE) * 1.44269504f;
    float8 total = (float8)(0.0f), weight = (float8)(0.0f);
#pragma unroll
    for (int dy = -RADIUS; dy <= RADIUS; ++dy) {
#pragma unroll
        for (int dx = -RADIUS; dx <= RADIUS; ++dx) {
            if (dx * dx + dy * dy > RADIUS * RADIUS)  // constant bounds: unrolled, the corners dropped
                continue;
            const float8 near = vload8(0, centre + dy * LOG_PITCH + dx);
            const float8 d = near - c;
            const float8 w = exp2_weight(d * d * to_range + (float)(dx * dx + dy * dy) * to_space);
            total += w * near;
            weight += w;
        }
    }
    vstore8(select((float8)(NAN), exp(total / weight), has), 0, o);
}
#else
__kernel void mask_depth(__global const float *depth, __global const uchar *mask, const int width,
                         const int height, __global float *out)
{
    // Eight pixels of a row per work-item (a pixel each was 0.34 ms at 640×480, this 0.05).
    const int x0 = get_global_id(0) * 8, y = get_global_id(1);
    if (x0 >= width || y >= height)
        return;
    __global float *o = out + (y + 1) * PITCH + 1 + x0;
    if (x0 + 8 <= width) {
        const float8 z = vload8(0, depth + y * width + x0);
        const int8 m = convert_int8(vload8(0, mask + y * width + x0)) != 0;
        vstore8(select((float8)(NAN), z, m & isfinite(z) & isgreater(z, (float8)(0.0f))), 0, o);
        return;
    }
    for (int x = x0; x < width; ++x) {  // the row's last, partial group
        const float z = depth[y * width + x];
        o[x - x0] = has_depth(z, mask[y * width + x]) ? z : NAN;
    }
}
#endif
