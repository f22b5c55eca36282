// Relighting by the paper's eq. 4 over the subject's pixels, LANES (8) per work-item in
// float vectors (structure of arrays), the float32 twin of station.stages.relight.phong.
//
// The host hands over only the pixels with a normal, compacted and padded to a multiple of
// LANES: per pixel the unit normal n, the unit view vector v (towards the subject camera)
// and the albedo, each component a plane of COUNT floats (COUNT is an argument, so the
// program does not change with the subject's size). Lights come rotated into the
// subject camera's frame, their powers already divided by the attenuation constant k and
// scaled by k_d (diffuse[]) and k_s (specular[]).
//
//   radiance = albedo · (ambient + diffuse term + specular term)
//
// Build options leave out what the scene does not use:
//   DIFFUSE  0 none, 1 point lights, 2 SH9 (coefficients already × k_d / k, probe frame)
//   SPECULAR 0 none, 1 point lights (R·V)^n, 2 the prefiltered map along v reflected about n
//   EXPONENT the Phong n as an integer (square and multiply), or -1 for a general powr
//   TEXTURE  0 to leave out the albedo (white)

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
typedef CAT(float, LANES) v8;  // LANES (8 or 16, a build option) pixels per work-item
#define VLOAD CAT(vload, LANES)
#define VSTORE CAT(vstore, LANES)

#if SPECULAR == 1 && EXPONENT >= 0
inline v8 lobe_power(v8 x)
{
    // x^EXPONENT by square and multiply; the compiler unrolls it for the constant exponent.
    v8 result = (v8)(1.0f), base = x;
    for (int e = EXPONENT; e > 0; e >>= 1) {
        if (e & 1)
            result *= base;
        base *= base;
    }
    return result;
}
#elif SPECULAR == 1
inline v8 lobe_power(v8 x) { return select((v8)(0.0f), powr(x, (v8)(SHININESS)), isgreater(x, (v8)(0.0f))); }
#endif

#if SPECULAR == 2
// atan2 for all lanes by a polynomial (max error 1.7e-6 rad, a ten-thousandth of a 1°
// texel): the library's scalar atan2 and asin made the lookup cost more than the lights.
inline v8 atan2_v(v8 y, v8 x)
{
    const v8 ax = fabs(x), ay = fabs(y);
    const v8 a = fmin(ax, ay) / fmax(fmax(ax, ay), 1e-30f);
    const v8 s = a * a;
    v8 r = a * (0.99997726f + s * (-0.33262347f + s * (0.19354346f + s * (-0.11643287f + s * (0.05265332f - s * 0.01172120f)))));
    r = select(r, 1.57079633f - r, isgreater(ay, ax));
    r = select(r, 3.14159265f - r, isless(x, (v8)(0.0f)));
    return select(r, -r, isless(y, (v8)(0.0f)));
}

// Texel coordinates and bilinear lookup of a lat-long map (MAP_H rows of 2·MAP_H texels,
// RGB) along unit directions, in the convention of station/envmap.py (sample_latlong).
inline void sample_map(__global const float *map, v8 dx, v8 dy, v8 dz, v8 *r, v8 *g, v8 *b)
{
    const float pi = 3.14159265358979f;
    const int width = 2 * MAP_H;
    const v8 cy = clamp(dy, -1.0f, 1.0f);
    const v8 phi = atan2_v(dx, -dz);
    const v8 theta = atan2_v(cy, sqrt(fmax(1.0f - cy * cy, 0.0f)));
    const v8 x = (phi / (2.0f * pi) + 0.5f) * width - 0.5f;
    const v8 y = clamp((0.5f - theta / pi) * MAP_H - 0.5f, 0.0f, MAP_H - 1.0f);
    const v8 x0 = floor(x), y0 = clamp(floor(y), 0.0f, MAP_H - 2.0f);
    const v8 fx = x - x0, fy = y - y0;
    float lx[LANES], ly[LANES], lfx[LANES], lfy[LANES], sr[LANES], sg[LANES], sb[LANES];
    VSTORE(x0, 0, lx);
    VSTORE(y0, 0, ly);
    VSTORE(fx, 0, lfx);
    VSTORE(fy, 0, lfy);
    for (int i = 0; i < LANES; ++i) {
        int xi0 = ((int)lx[i]) % width;
        xi0 = xi0 < 0 ? xi0 + width : xi0;
        const int xi1 = (xi0 + 1) % width;
        const int yi0 = (int)ly[i], yi1 = yi0 + 1;
        const float3 a = vload3(yi0 * width + xi0, map), c = vload3(yi0 * width + xi1, map);
        const float3 d = vload3(yi1 * width + xi0, map), e = vload3(yi1 * width + xi1, map);
        const float3 s = mix(mix(a, c, lfx[i]), mix(d, e, lfx[i]), lfy[i]);
        sr[i] = s.x;
        sg[i] = s.y;
        sb[i] = s.z;
    }
    *r = VLOAD(0, sr);
    *g = VLOAD(0, sg);
    *b = VLOAD(0, sb);
}
#endif

__kernel void relight(const int COUNT,                // pixels, a multiple of LANES
                      __global const float *pixels,  // planes: nx ny nz vx vy vz r g b, COUNT each
                      __global const float *lights,  // per light: x y z, diffuse rgb, specular rgb
                      const int light_count,
                      __global const float *extra,   // ambient rgb; SH9 (9 × 3); rotation (3 × 3)
                      __global const float *map,     // the prefiltered specular map (SPECULAR 2)
                      __global float *out)           // planes r g b, COUNT each
{
    const int o = get_global_id(0) * LANES;
    if (o >= COUNT)
        return;
    const v8 nx = VLOAD(0, pixels + o), ny = VLOAD(0, pixels + COUNT + o), nz = VLOAD(0, pixels + 2 * COUNT + o);
    v8 r = (v8)(extra[0]), g = (v8)(extra[1]), b = (v8)(extra[2]);
#if SPECULAR != 0
    const v8 vx = VLOAD(0, pixels + 3 * COUNT + o), vy = VLOAD(0, pixels + 4 * COUNT + o),
             vz = VLOAD(0, pixels + 5 * COUNT + o);
    const v8 nv = nx * vx + ny * vy + nz * vz;
#endif

#if DIFFUSE == 1 || SPECULAR == 1
    // Lights are summed in blocks of BLOCK, and the blocks' sums then added: float32 over the
    // 100k texels of an all-pixel reference stays within 1e-4 of float64 (one running sum
    // was 2.3e-4 off).
    for (int first = 0; first < light_count; first += BLOCK) {
    const int last = min(first + BLOCK, light_count);
    v8 br = (v8)(0.0f), bg = (v8)(0.0f), bb = (v8)(0.0f);
    for (int l = first; l < last; ++l) {
        __global const float *light = lights + 9 * l;
        const v8 nl = nx * light[0] + ny * light[1] + nz * light[2];
#if DIFFUSE == 1
        const v8 d = fmax(nl, 0.0f);
        br = fma(d, (v8)(light[3]), br);
        bg = fma(d, (v8)(light[4]), bg);
        bb = fma(d, (v8)(light[5]), bb);
#endif
#if SPECULAR == 1
        // R·V = 2 (N·L)(N·V) − L·V, without forming R; no lobe behind the surface. Where
        // (R·V)^n < 1e-7 in all lanes (R·V under LOBE_CUTOFF) the lobe is skipped.
        const v8 rv = 2.0f * nl * nv - (vx * light[0] + vy * light[1] + vz * light[2]);
        if (any(isgreater(rv, (v8)(LOBE_CUTOFF)) & isgreater(nl, (v8)(0.0f)))) {
            const v8 s = select((v8)(0.0f), lobe_power(fmax(rv, 0.0f)), isgreater(nl, (v8)(0.0f)));
            br = fma(s, (v8)(light[6]), br);
            bg = fma(s, (v8)(light[7]), bg);
            bb = fma(s, (v8)(light[8]), bb);
        }
#endif
    }
    r += br;
    g += bg;
    b += bb;
    }
#endif

#if DIFFUSE == 2 || SPECULAR == 2
    __global const float *rot = extra + 3 + 27;  // rotation, row-major: subject = rot · probe
#endif
#if DIFFUSE == 2
    {
        // Normals into the probe's frame (n_probe = rotᵀ n), then the nine basis functions.
        const v8 x = rot[0] * nx + rot[3] * ny + rot[6] * nz;
        const v8 y = rot[1] * nx + rot[4] * ny + rot[7] * nz;
        const v8 z = rot[2] * nx + rot[5] * ny + rot[8] * nz;
        const float c0 = 0.28209479177f, c1 = 0.48860251190f, c2 = 1.09254843059f, c3 = 0.31539156525f,
                    c4 = 0.54627421529f;
        const v8 basis[9] = {(v8)(c0), c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z,
                             c3 * (3.0f * z * z - 1.0f), c2 * x * z, c4 * (x * x - y * y)};
        __global const float *sh = extra + 3;  // already × the cosine lobe's factors × k_d / k
        for (int i = 0; i < 9; ++i) {
            r = fma(basis[i], (v8)(sh[3 * i]), r);
            g = fma(basis[i], (v8)(sh[3 * i + 1]), g);
            b = fma(basis[i], (v8)(sh[3 * i + 2]), b);
        }
    }
#endif
#if SPECULAR == 2
    {
        const v8 rx = 2.0f * nv * nx - vx, ry = 2.0f * nv * ny - vy, rz = 2.0f * nv * nz - vz;
        v8 sr, sg, sb;
        sample_map(map, rot[0] * rx + rot[3] * ry + rot[6] * rz, rot[1] * rx + rot[4] * ry + rot[7] * rz,
                   rot[2] * rx + rot[5] * ry + rot[8] * rz, &sr, &sg, &sb);
        // The map holds (n + 1)/2π · the lobe integral; SPECULAR_SCALE = k_s · 2π/(n + 1) / k.
        r = fma(sr, (v8)(SPECULAR_SCALE), r);
        g = fma(sg, (v8)(SPECULAR_SCALE), g);
        b = fma(sb, (v8)(SPECULAR_SCALE), b);
    }
#endif

#if TEXTURE
    r *= VLOAD(0, pixels + 6 * COUNT + o);
    g *= VLOAD(0, pixels + 7 * COUNT + o);
    b *= VLOAD(0, pixels + 8 * COUNT + o);
#endif
    VSTORE(r, 0, out + o);
    VSTORE(g, 0, out + COUNT + o);
    VSTORE(b, 0, out + 2 * COUNT + o);
}
