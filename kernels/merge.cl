// HDR merge by lookup tables: one work-item per pixel, its three channels together.
//
// For frame f, code z and channel c the host has tabulated, interleaved as
//   table[((f * NCODES + z) * 3 + c) * 3 + {0, 1, 2}] = { w · estimate, w, w² · variance }
// (w = the weight of that code at that exposure), so the merged radiance is Σ w·L / Σ w and
// its variance Σ w²σ² / (Σ w)². A channel with no weight in any frame gets a bound and a
// flag: 1 = saturated in every frame (lower bound from the shortest), 2 = dark in every
// frame (upper bound from the longest). FRAMES, NCODES, CODE_T and SATURATION_CODE are
// build options, so the loops unroll and the tables' strides are constants.

__kernel void merge(__global const CODE_T *codes,   // [FRAMES][pixels * 3]
                    __global const float *table,    // [FRAMES][NCODES][3][3]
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
    for (int c = 0; c < 3; ++c) {
        const int i = p * 3 + c;
        float num = 0.0f, den = 0.0f, spr = 0.0f;
#pragma unroll
        for (int f = 0; f < FRAMES; ++f) {
            const int k = ((f * NCODES + (int)codes[f * count + i]) * 3 + c) * 3;
            num += table[k];
            den += table[k + 1];
            spr += table[k + 2];
        }
        if (den > 0.0f) {
            radiance[i] = num / den;
            variance[i] = spr / (den * den);
            flags[i] = 0;
        } else {
            const int saturated = (int)codes[i] >= SATURATION_CODE;
            const float bound = saturated ? bounds[c] : bounds[3 + c];
            radiance[i] = bound;
            variance[i] = bound * bound;
            flags[i] = saturated ? 1 : 2;
        }
    }
}
