// HDR merge by lookup tables: one work-item per pixel, its three channels together.
//
// For frame f, code z and channel c the host has tabulated, interleaved as
//   table[((f * NCODES + z) * 3 + c) * 4 + {0, 1, 2, 3}] = { w · L, w, w² · variance, L }
// (w = the weight of that code at that exposure, 0 where censored), so the merged radiance
// is Σ w·L / Σ w and its variance Σ w²σ² / (Σ w)². The sums run twice: over every frame,
// and over the frames where all three channels carry weight; the joint sums are used when
// every channel has some, so a pixel's channels come from the same frames. A channel with no
// weight in any frame gets a flag: 1 = saturated in every frame (the lower bound from the
// shortest), 2 = dark in every frame (the longest frame's own L, at most the upper bound);
// its variance is the bound squared. FRAMES,
// NCODES, CODE_T and SATURATION_CODE are build options, so the loops unroll and the tables'
// strides are constants. The float64 twin is station.hdr.merge.merge_reference.

__kernel void merge(__global const CODE_T *codes,   // [FRAMES][pixels * 3]
                    __global const float *table,    // [FRAMES][NCODES][3][4]
                    __global const float *bounds,   // [6]: saturated bound rgb, dark bound rgb
                    __global float *radiance,       // [pixels * 3]
                    __global float *variance,
                    __global uchar *flags,
                    const int pixels)
{
    const int p = get_global_id(0);
    if (p >= pixels)
        return;
    const int count = pixels * 3;
    float num[3] = {0.0f, 0.0f, 0.0f}, den[3] = {0.0f, 0.0f, 0.0f}, spr[3] = {0.0f, 0.0f, 0.0f};
    float jnum[3] = {0.0f, 0.0f, 0.0f}, jden[3] = {0.0f, 0.0f, 0.0f}, jspr[3] = {0.0f, 0.0f, 0.0f};
#pragma unroll
    for (int f = 0; f < FRAMES; ++f) {
        float v[3], w[3], s[3];
        for (int c = 0; c < 3; ++c) {
            const int k = ((f * NCODES + (int)codes[f * count + p * 3 + c]) * 3 + c) * 4;
            v[c] = table[k];
            w[c] = table[k + 1];
            s[c] = table[k + 2];
            num[c] += v[c];
            den[c] += w[c];
            spr[c] += s[c];
        }
        const float joint = (w[0] > 0.0f && w[1] > 0.0f && w[2] > 0.0f) ? 1.0f : 0.0f;
        for (int c = 0; c < 3; ++c) {
            jnum[c] += joint * v[c];
            jden[c] += joint * w[c];
            jspr[c] += joint * s[c];
        }
    }
    const int together = jden[0] > 0.0f && jden[1] > 0.0f && jden[2] > 0.0f;
    for (int c = 0; c < 3; ++c) {
        const int i = p * 3 + c;
        const float n = together ? jnum[c] : num[c];
        const float d = together ? jden[c] : den[c];
        const float sp = together ? jspr[c] : spr[c];
        if (d > 0.0f) {
            radiance[i] = n / d;
            variance[i] = sp / (d * d);
            flags[i] = 0;
        } else {
            const int saturated = (int)codes[i] >= SATURATION_CODE;
            const float bound = saturated ? bounds[c] : bounds[3 + c];
            const int longest = (((FRAMES - 1) * NCODES + (int)codes[(FRAMES - 1) * count + i]) * 3 + c) * 4;
            radiance[i] = saturated ? bound : fmin(table[longest + 3], bound);
            variance[i] = bound * bound;
            flags[i] = saturated ? 1 : 2;
        }
    }
}
