// HDR merge by lookup tables: one work-item per pixel, its three channels together.
//
// For frame f, code z and channel c the host has tabulated, interleaved as
//   table[((f * NCODES + z) * 3 + c) * 5 + {0, 1, 2, 3, 4}] = { w · L, w, w² · σ², L, σ² }
// (w = the weight of that code at that exposure, 0 where censored; σ² the variance of L, 0
// where w is), so the merged radiance is Σ w·L / Σ w and its variance Σ w²σ² / (Σ w)². The
// sums run twice: over every frame, and over the frames where all three channels carry
// weight; the joint sums are used when every channel has some, so a pixel's channels come
// from the same frames. A channel with no weight in any frame gets a flag: 1 = saturated in
// every frame (the lower bound from the shortest), 2 = dark in every frame (the longest
// frame's own L, at most the upper bound); its variance is the bound squared. Per frame the
// host gives bounds[f][4][3]: the saturated lower bound, the dark upper bound, and the
// variances of the last and first usable codes (station.hdr.merge.frame_bounds).
//
// With DEGHOST=1 the frames that disagree with the reference frame are left out per pixel
// (the rule is station.hdr.deghost's docstring): rank[f] is frame f's place in the reference
// order (0: the reference, the newest; then by distance in time), k2 = k² and rho2 = ρ². The
// shortest and longest kept frames give the bounds. Flag value 4 (bit 2) marks a pixel where some
// usable frame was left out. That pass reads w, L and σ² of every frame first and forms w·L
// and w²σ² from them (as the host tabulates them, to float32 rounding), so the deghosting
// kernel gathers 3 table entries per frame and channel, as the plain one does.
//
// FRAMES, NCODES, CODE_T, SATURATION_CODE and DEGHOST are build options, so the loops unroll
// and the tables' strides are constants. The float64 twin is station.hdr.merge.merge_reference.

#ifndef DEGHOST
#define DEGHOST 0
#endif

#define ENTRY(f, z, c) ((((f) * NCODES + (int)(z)) * 3 + (c)) * 5)

__kernel void merge(__global const CODE_T *codes,   // [FRAMES][pixels * 3]
                    __global const float *table,    // [FRAMES][NCODES][3][5]
                    __global const float *bounds,   // [FRAMES][4][3]
                    __global const int *rank,       // [FRAMES]: 0 for the reference frame, then by time
                    const int reference,            // the frame of rank 0
                    const float k2,
                    const float rho2,
                    __global float *radiance,       // [pixels * 3]
                    __global float *variance,
                    __global uchar *flags,
                    const int pixels)
{
    const int p = get_global_id(0);
    if (p >= pixels)
        return;
    const int count = pixels * 3;
    int shortest = 0, longest = FRAMES - 1;
    uchar ghosted = 0;
    // Each frame's table entries (by code) and weights; with DEGHOST its estimates and variances.
    int z[FRAMES][3], at[FRAMES][3];
    float w[FRAMES][3];
    int usable[FRAMES];
#if DEGHOST
    float l[FRAMES][3], e[FRAMES][3];
#endif
#pragma unroll
    for (int f = 0; f < FRAMES; ++f) {
        for (int c = 0; c < 3; ++c) {
            z[f][c] = (int)codes[f * count + p * 3 + c];
            const int k = ENTRY(f, z[f][c], c);
            at[f][c] = k;
            w[f][c] = table[k + 1];
#if DEGHOST
            l[f][c] = table[k + 3];
            e[f][c] = table[k + 4];
#endif
        }
        usable[f] = w[f][0] > 0.0f && w[f][1] > 0.0f && w[f][2] > 0.0f;
    }
#if DEGHOST
    // The reference frame's censored channels, then the reference estimate (lq, vq): the
    // usable frame of lowest rank that does not contradict them.
    const int r = reference;
    __global const float *rb = bounds + r * 12;
    int censored[3] = {0, 0, 0};
#pragma unroll
    for (int f = 0; f < FRAMES; ++f) {
        if (f == r) {
            for (int c = 0; c < 3; ++c)
                censored[c] = w[f][c] > 0.0f ? 0 : z[f][c] >= SATURATION_CODE ? 1 : l[f][c] <= rb[3 + c] ? 2 : 0;
        }
    }
    // Per channel, the bound that applies (0 where none does) and k² times its share of the
    // tolerance, k²(σ_B² + ρ²B²), read once.
    const int some_saturated = censored[0] == 1 || censored[1] == 1 || censored[2] == 1;
    const int some_dark = censored[0] == 2 || censored[1] == 2 || censored[2] == 2;
    const int informative = (some_saturated || some_dark) && !(some_saturated && some_dark);
    float bound[3] = {0.0f, 0.0f, 0.0f}, spare[3] = {0.0f, 0.0f, 0.0f};
    if (informative) {
        for (int c = 0; c < 3; ++c) {
            const int high = censored[c] == 1;
            bound[c] = high ? rb[c] : rb[3 + c];
            spare[c] = k2 * ((high ? rb[6 + c] : rb[9 + c]) + rho2 * bound[c] * bound[c]);
        }
    }
    // (one channel saturated and another dark is a defect, not an exposure: it says nothing)
    int clash[FRAMES];
    float lq[3] = {0.0f, 0.0f, 0.0f}, vq[3] = {0.0f, 0.0f, 0.0f};
    int best = FRAMES, any = 0;
#pragma unroll
    for (int f = 0; f < FRAMES; ++f) {
        // Beyond a censored bound by more than k combined σ: below the saturated lower bound,
        // or above the dark upper bound.
        int beyond = 0;
        if (informative) {
            for (int c = 0; c < 3; ++c) {
                const float gap = censored[c] == 1 ? bound[c] - l[f][c] : l[f][c] - bound[c];
                beyond |= (censored[c] != 0) & (gap > 0.0f) & (gap * gap > k2 * e[f][c] + spare[c]);
            }
        }
        clash[f] = beyond;
        any |= usable[f];
        const int rf = rank[f];
        if (usable[f] && !clash[f] && rf < best) {
            best = rf;
            for (int c = 0; c < 3; ++c) {
                lq[c] = l[f][c];
                vq[c] = e[f][c];
            }
        }
    }
    const int found = best < FRAMES;
    const int alone = any && !found;  // every usable frame contradicts r: r alone is kept
    if (alone) {
        shortest = r;
        longest = r;
    }
#endif
    float num[3] = {0.0f, 0.0f, 0.0f}, den[3] = {0.0f, 0.0f, 0.0f}, spr[3] = {0.0f, 0.0f, 0.0f};
    float jnum[3] = {0.0f, 0.0f, 0.0f}, jden[3] = {0.0f, 0.0f, 0.0f}, jspr[3] = {0.0f, 0.0f, 0.0f};
#pragma unroll
    for (int f = 0; f < FRAMES; ++f) {
        float kept = 1.0f;
#if DEGHOST
        if (found) {
            int agrees = !clash[f];
            for (int c = 0; c < 3; ++c) {
                const float d = l[f][c] - lq[c];
                agrees &= d * d <= k2 * (e[f][c] + vq[c] + rho2 * lq[c] * lq[c]);
            }
            kept = (!usable[f] || agrees) ? 1.0f : 0.0f;
        } else if (alone) {
            kept = f == r ? 1.0f : 0.0f;
        }
        ghosted |= usable[f] && kept == 0.0f;
#endif
        const float joint = usable[f] ? kept : 0.0f;
        for (int c = 0; c < 3; ++c) {
#if DEGHOST
            const float v = w[f][c] * l[f][c], s = w[f][c] * w[f][c] * e[f][c];  // as tabulated
#else
            const float v = table[at[f][c]], s = table[at[f][c] + 2];
#endif
            num[c] += kept * v;
            den[c] += kept * w[f][c];
            spr[c] += kept * s;
            jnum[c] += joint * v;
            jden[c] += joint * w[f][c];
            jspr[c] += joint * s;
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
            flags[i] = ghosted ? 4 : 0;
        } else {
            const int saturated = (int)codes[shortest * count + i] >= SATURATION_CODE;
            const float bound = saturated ? bounds[shortest * 12 + c] : bounds[longest * 12 + 3 + c];
            const int k = ENTRY(longest, codes[longest * count + i], c);
            radiance[i] = saturated ? bound : fmin(table[k + 3], bound);
            variance[i] = bound * bound;
            flags[i] = (saturated ? 1 : 2) | (ghosted ? 4 : 0);
        }
    }
}
