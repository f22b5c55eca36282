// HDR merge by lookup tables: one work-item per pixel channel.
//
// For frame f and code z of channel c, the host has tabulated
//   value[f][z][c]  = w · radiance estimate        (w = weight of that code at that exposure)
//   weight[f][z][c] = w
//   spread[f][z][c] = w² · variance of the estimate
// so the merged radiance is Σ value / Σ weight and its variance Σ spread / (Σ weight)².
// A channel with no weight in any frame gets a bound and a flag: 1 = saturated in every
// frame (lower bound from the shortest), 2 = dark in every frame (upper bound from the longest).

__kernel void merge(__global const CODE_T *codes,      // [frames][count]
                    __global const float *value,       // [frames][codes][3]
                    __global const float *weight,
                    __global const float *spread,
                    __global const int *saturation_code, // [3]: codes at or above are saturated
                    __global const float *bounds,        // [6]: saturated bound rgb, dark bound rgb
                    __global float *radiance,            // [count]
                    __global float *variance,
                    __global uchar *flags,
                    const int count, const int frames, const int ncodes)
{
    const int i = get_global_id(0);
    if (i >= count)
        return;
    const int c = i % 3;
    float num = 0.0f, den = 0.0f, spr = 0.0f;
    for (int f = 0; f < frames; ++f) {
        const int k = (f * ncodes + (int)codes[f * count + i]) * 3 + c;
        num += value[k];
        den += weight[k];
        spr += spread[k];
    }
    if (den > 0.0f) {
        radiance[i] = num / den;
        variance[i] = spr / (den * den);
        flags[i] = 0;
    } else {
        const int saturated = (int)codes[i] >= saturation_code[c];
        const float bound = saturated ? bounds[c] : bounds[3 + c];
        radiance[i] = bound;
        variance[i] = bound * bound;
        flags[i] = saturated ? 1 : 2;
    }
}
