// Relighting by the paper's eq. 4 over the subject's pixels, LANES (16) per work-item in
// float vectors (structure of arrays), the float32 twin of station.subject.phong.phong.
//
// The host hands over only the pixels with a normal, compacted and padded to a multiple of
// LANES: per pixel the unit normal n, the unit view vector v (towards the subject camera;
// only with VIEW and a specular term) and the albedo (only with TEXTURE), each component a
// plane of COUNT floats (COUNT is an argument, so the program does not change with the
// subject's size). Lights come rotated into the
// subject camera's frame, their powers already divided by the attenuation constant k; the
// material's k_d and k_s are the build constants KD and KS.
//
//   radiance = albedo · (ambient + diffuse term + specular term)
//
// Build options leave out what the scene does not use:
//   DIFFUSE  0 none, 1 point lights, 2 SH9 (coefficients already × k_d / k, probe frame),
//            3 the irradiance map along n (IRR_H rows, probe frame; × KD / k as IRRADIANCE_SCALE)
//   SPECULAR 0 none, 1 point lights (R·V)^n, 2 the prefiltered map along v reflected about n
//   EXPONENT the Phong n as an integer (square and multiply), or -1 for a general powr
//   TEXTURE  0 to leave out the albedo (white)
//   VIEW     1 per-pixel v, 0 one v along the optical axis (an orthographic camera, for a
//            subject small against its distance: one plane pair less to pack and read)

// Multiply-adds are written a * b + c and contracted under -cl-mad-enable: the fma() builtin
// is a library call on pip's PoCL 3.0 (a sixth of the speed) and crashes its compiler at
// float16.

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
typedef CAT(float, LANES) vecf;  // LANES pixels per work-item (a build option: 8 or 16)
#define VLOAD CAT(vload, LANES)
#define VSTORE CAT(vstore, LANES)

#if SPECULAR == 1 && EXPONENT >= 0
inline vecf lobe_power(vecf x)
{
    // x^EXPONENT by square and multiply; the compiler unrolls it for the constant exponent.
    vecf result = (vecf)(1.0f), base = x;
    for (int e = EXPONENT; e > 0; e >>= 1) {
        if (e & 1)
            result *= base;
        base *= base;
    }
    return result;
}
#elif SPECULAR == 1
inline vecf lobe_power(vecf x) { return select((vecf)(0.0f), powr(x, (vecf)(SHININESS)), isgreater(x, (vecf)(0.0f))); }
#endif

#if SPECULAR == 2 || DIFFUSE == 3
// atan2 for all lanes by a polynomial (max error 1.7e-6 rad, a ten-thousandth of a 1°
// texel): the library's scalar atan2 and asin made the lookup cost more than the lights.
inline vecf atan2_v(vecf y, vecf x)
{
    const vecf ax = fabs(x), ay = fabs(y);
    const vecf a = fmin(ax, ay) / fmax(fmax(ax, ay), 1e-30f);
    const vecf s = a * a;
    vecf r = a * (0.99997726f + s * (-0.33262347f + s * (0.19354346f + s * (-0.11643287f + s * (0.05265332f - s * 0.01172120f)))));
    r = select(r, 1.57079633f - r, isgreater(ay, ax));
    r = select(r, 3.14159265f - r, isless(x, (vecf)(0.0f)));
    return select(r, -r, isless(y, (vecf)(0.0f)));
}

// Texel coordinates and bilinear lookup of a lat-long map (rows of 2·rows texels, RGB; rows
// a build constant at every call) along unit directions, in the convention of
// station/core/envmap.py (sample_latlong).
inline void sample_map(__global const float *map, const int rows, vecf dx, vecf dy, vecf dz, vecf *r, vecf *g,
                       vecf *b)
{
    const float pi = 3.14159265358979f;
    const int width = 2 * rows;
    const vecf cy = clamp(dy, -1.0f, 1.0f);
    const vecf phi = atan2_v(dx, -dz);
    const vecf theta = atan2_v(cy, sqrt(fmax(1.0f - cy * cy, 0.0f)));
    const vecf x = (phi / (2.0f * pi) + 0.5f) * width - 0.5f;
    const vecf y = clamp((0.5f - theta / pi) * rows - 0.5f, 0.0f, rows - 1.0f);
    const vecf x0 = floor(x), y0 = clamp(floor(y), 0.0f, rows - 2.0f);
    const vecf fx = x - x0, fy = y - y0;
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
                      __global const float *pixels,  // planes: nx ny nz [vx vy vz] [r g b], COUNT each
                      __global const float *lights,  // per light: x y z, power rgb / k
                      const int light_count,
                      __global const float *extra,   // ambient rgb; SH9 (9 × 3); rotation (3 × 3)
                      __global const float *map,     // the prefiltered specular map (SPECULAR 2)
                      __global const float *irr,     // the irradiance map (DIFFUSE 3)
                      __global float *out)           // planes r g b, COUNT each
{
    const int o = get_global_id(0) * LANES;
    if (o >= COUNT)
        return;
    const vecf nx = VLOAD(0, pixels + o), ny = VLOAD(0, pixels + COUNT + o), nz = VLOAD(0, pixels + 2 * COUNT + o);
    vecf r = (vecf)(extra[0]), g = (vecf)(extra[1]), b = (vecf)(extra[2]);
#if SPECULAR != 0
#if VIEW
    const vecf vx = VLOAD(0, pixels + 3 * COUNT + o), vy = VLOAD(0, pixels + 4 * COUNT + o),
               vz = VLOAD(0, pixels + 5 * COUNT + o);
#else
    const vecf vx = (vecf)(0.0f), vy = (vecf)(0.0f), vz = (vecf)(1.0f);  // back along the optical axis (−z)
#endif
    const vecf nv = nx * vx + ny * vy + nz * vz;
    const vecf rvx = 2.0f * nv * nx - vx, rvy = 2.0f * nv * ny - vy, rvz = 2.0f * nv * nz - vz;
#endif

#if DIFFUSE == 1 || SPECULAR == 1
    // Lights are summed in blocks of BLOCK, and the blocks' sums then added: float32 over the
    // 100k texels of an all-pixel reference stays within 1e-4 of float64 (one running sum
    // was 2.3e-4 off).
    for (int first = 0; first < light_count; first += BLOCK) {
    const int last = min(first + BLOCK, light_count);
    vecf br = (vecf)(0.0f), bg = (vecf)(0.0f), bb = (vecf)(0.0f);
    for (int l = first; l < last; ++l) {
        __global const float *light = lights + 6 * l;
        const vecf nl = nx * light[0] + ny * light[1] + nz * light[2];
#if DIFFUSE == 1
        vecf t = fmax(nl, 0.0f) * KD;
#else
        vecf t = (vecf)(0.0f);
#endif
#if SPECULAR == 1
        // R·V = L·R_v with R_v the view vector reflected about the normal (once per pixel);
        // no lobe behind the surface.
        const vecf rv = rvx * light[0] + rvy * light[1] + rvz * light[2];
        t += select((vecf)(0.0f), lobe_power(fmax(rv, 0.0f)), isgreater(nl, (vecf)(0.0f))) * KS;
#endif
        br += t * (vecf)(light[3]);
        bg += t * (vecf)(light[4]);
        bb += t * (vecf)(light[5]);
    }
    r += br;
    g += bg;
    b += bb;
    }
#endif

#if DIFFUSE >= 2 || SPECULAR == 2
    __global const float *rot = extra + 3 + 27;  // rotation, row-major: subject = rot · probe
#endif
#if DIFFUSE == 2
    {
        // Normals into the probe's frame (n_probe = rotᵀ n), then the nine basis functions.
        const vecf x = rot[0] * nx + rot[3] * ny + rot[6] * nz;
        const vecf y = rot[1] * nx + rot[4] * ny + rot[7] * nz;
        const vecf z = rot[2] * nx + rot[5] * ny + rot[8] * nz;
        const float c0 = 0.28209479177f, c1 = 0.48860251190f, c2 = 1.09254843059f, c3 = 0.31539156525f,
                    c4 = 0.54627421529f;
        const vecf basis[9] = {(vecf)(c0), c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z,
                             c3 * (3.0f * z * z - 1.0f), c2 * x * z, c4 * (x * x - y * y)};
        __global const float *sh = extra + 3;  // already × the cosine lobe's factors × k_d / k
        for (int i = 0; i < 9; ++i) {
            r += basis[i] * (vecf)(sh[3 * i]);
            g += basis[i] * (vecf)(sh[3 * i + 1]);
            b += basis[i] * (vecf)(sh[3 * i + 2]);
        }
    }
#endif
#if DIFFUSE == 3
    {
        vecf er, eg, eb;  // E(n) with n in the probe's frame (n_probe = rotᵀ n)
        sample_map(irr, IRR_H, rot[0] * nx + rot[3] * ny + rot[6] * nz, rot[1] * nx + rot[4] * ny + rot[7] * nz,
                   rot[2] * nx + rot[5] * ny + rot[8] * nz, &er, &eg, &eb);
        r += er * (vecf)(IRRADIANCE_SCALE);
        g += eg * (vecf)(IRRADIANCE_SCALE);
        b += eb * (vecf)(IRRADIANCE_SCALE);
    }
#endif
#if SPECULAR == 2
    {
        vecf sr, sg, sb;
        sample_map(map, MAP_H, rot[0] * rvx + rot[3] * rvy + rot[6] * rvz, rot[1] * rvx + rot[4] * rvy + rot[7] * rvz,
                   rot[2] * rvx + rot[5] * rvy + rot[8] * rvz, &sr, &sg, &sb);
        // The map holds (n + 1)/2π · the lobe integral; SPECULAR_SCALE = k_s · 2π/(n + 1) / k.
        r += sr * (vecf)(SPECULAR_SCALE);
        g += sg * (vecf)(SPECULAR_SCALE);
        b += sb * (vecf)(SPECULAR_SCALE);
    }
#endif

#if TEXTURE
    __global const float *albedo = pixels + (SPECULAR != 0 && VIEW ? 6 : 3) * COUNT + o;
    r *= VLOAD(0, albedo);
    g *= VLOAD(0, albedo + COUNT);
    b *= VLOAD(0, albedo + 2 * COUNT);
#endif
    VSTORE(r, 0, out + o);
    VSTORE(g, 0, out + COUNT + o);
    VSTORE(b, 0, out + 2 * COUNT + o);
}
