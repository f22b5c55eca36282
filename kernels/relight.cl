// Relighting by the paper's eq. 4 over the subject's pixels, LANES (16) per work-item in
// float vectors (structure of arrays), the float32 twin of station.subject.phong.phong.
//
// The host hands over only the pixels with a normal, compacted and padded to a multiple of
// LANES: per pixel the unit normal n, the unit view vector v (towards the subject camera;
// only with VIEW and a specular term) and the albedo (only with TEXTURE), each component a
// plane of STRIDE floats (an argument, so the program does not change with the subject's
// size), of which the first count (a buffer, so the live loop's compaction on the device
// can set it) are shaded. Lights come rotated into the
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

// vf, VLOAD and VSTORE (LANES pixels per work-item, a build option: 8 or 16) come from the
// lanes.cl prelude.

#if SPECULAR == 1 && EXPONENT >= 0
// lobe_power(x) = x^EXPONENT, generated per exponent by kernels/relight.py (power_chain) as
// straight-line squarings and multiplies between the prelude and this file: a loop over the
// exponent's bits, even with a constant bound, was left rolled by PoCL's compiler (1.5×
// slower at n = 20).
#elif SPECULAR == 1
inline vf lobe_power(vf x) { return select((vf)(0.0f), powr(x, (vf)(SHININESS)), isgreater(x, (vf)(0.0f))); }
#endif

#if SPECULAR == 2 || DIFFUSE == 3
// atan2 for all lanes by a polynomial (max error 1.7e-6 rad, a ten-thousandth of a 1°
// texel): the library's scalar atan2 and asin made the lookup cost more than the lights.
inline vf atan2_v(vf y, vf x)
{
    const vf ax = fabs(x), ay = fabs(y);
    const vf a = fmin(ax, ay) / fmax(fmax(ax, ay), 1e-30f);
    const vf s = a * a;
    vf r = a * (0.99997726f + s * (-0.33262347f + s * (0.19354346f + s * (-0.11643287f + s * (0.05265332f - s * 0.01172120f)))));
    r = select(r, 1.57079633f - r, isgreater(ay, ax));
    r = select(r, 3.14159265f - r, isless(x, (vf)(0.0f)));
    return select(r, -r, isless(y, (vf)(0.0f)));
}

// Texel coordinates and bilinear lookup of a lat-long map (rows of 2·rows texels, RGB; rows
// a build constant at every call) along unit directions, in the convention of
// station/core/envmap.py (sample_latlong).
inline void sample_map(__global const float *map, const int rows, vf dx, vf dy, vf dz, vf *r, vf *g,
                       vf *b)
{
    const float pi = 3.14159265358979f;
    const int width = 2 * rows;
    const vf cy = clamp(dy, -1.0f, 1.0f);
    const vf phi = atan2_v(dx, -dz);
    const vf theta = atan2_v(cy, sqrt(fmax(1.0f - cy * cy, 0.0f)));
    const vf x = (phi / (2.0f * pi) + 0.5f) * width - 0.5f;
    const vf y = clamp((0.5f - theta / pi) * rows - 0.5f, 0.0f, rows - 1.0f);
    const vf x0 = floor(x), y0 = clamp(floor(y), 0.0f, rows - 2.0f);
    const vf fx = x - x0, fy = y - y0;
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

__kernel void relight(const int STRIDE,               // floats per plane, a multiple of LANES
                      __global const int *count,     // pixels to shade (the rest of a plane is not read)
                      __global const float *pixels,  // planes: nx ny nz [vx vy vz] [r g b], STRIDE each
                      __global const float *lights,  // per light: x y z, power rgb / k
                      const int light_count,
                      __global const float *extra,   // ambient rgb; SH9 (9 × 3); rotation (3 × 3)
                      __global const float *map,     // the prefiltered specular map (SPECULAR 2)
                      __global const float *irr,     // the irradiance map (DIFFUSE 3)
                      __global float *out)           // planes r g b, STRIDE each
{
    const int o = get_global_id(0) * LANES;
    if (o >= *count)
        return;
    const vf nx = VLOAD(0, pixels + o), ny = VLOAD(0, pixels + STRIDE + o), nz = VLOAD(0, pixels + 2 * STRIDE + o);
    vf r = (vf)(extra[0]), g = (vf)(extra[1]), b = (vf)(extra[2]);
#if SPECULAR != 0
#if VIEW
    const vf vx = VLOAD(0, pixels + 3 * STRIDE + o), vy = VLOAD(0, pixels + 4 * STRIDE + o),
               vz = VLOAD(0, pixels + 5 * STRIDE + o);
#else
    const vf vx = (vf)(0.0f), vy = (vf)(0.0f), vz = (vf)(1.0f);  // back along the optical axis (−z)
#endif
    const vf nv = nx * vx + ny * vy + nz * vz;
    const vf rvx = 2.0f * nv * nx - vx, rvy = 2.0f * nv * ny - vy, rvz = 2.0f * nv * nz - vz;
#endif

#if DIFFUSE == 1 || SPECULAR == 1
    // Lights are summed in blocks of BLOCK, and the blocks' sums then added: float32 over the
    // 100k texels of an all-pixel reference stays within 1e-4 of float64 (one running sum
    // was 2.3e-4 off).
    for (int first = 0; first < light_count; first += BLOCK) {
    const int last = min(first + BLOCK, light_count);
    vf br = (vf)(0.0f), bg = (vf)(0.0f), bb = (vf)(0.0f);
    for (int l = first; l < last; ++l) {
        __global const float *light = lights + 6 * l;
        const vf nl = nx * light[0] + ny * light[1] + nz * light[2];
#if DIFFUSE == 1
        vf t = fmax(nl, 0.0f) * KD;
#else
        vf t = (vf)(0.0f);
#endif
#if SPECULAR == 1
        // R·V = L·R_v with R_v the view vector reflected about the normal (once per pixel);
        // no lobe behind the surface.
        const vf rv = rvx * light[0] + rvy * light[1] + rvz * light[2];
        t += select((vf)(0.0f), lobe_power(fmax(rv, 0.0f)), isgreater(nl, (vf)(0.0f))) * KS;
#endif
        br += t * (vf)(light[3]);
        bg += t * (vf)(light[4]);
        bb += t * (vf)(light[5]);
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
        const vf x = rot[0] * nx + rot[3] * ny + rot[6] * nz;
        const vf y = rot[1] * nx + rot[4] * ny + rot[7] * nz;
        const vf z = rot[2] * nx + rot[5] * ny + rot[8] * nz;
        const float c0 = 0.28209479177f, c1 = 0.48860251190f, c2 = 1.09254843059f, c3 = 0.31539156525f,
                    c4 = 0.54627421529f;
        const vf basis[9] = {(vf)(c0), c1 * y, c1 * z, c1 * x, c2 * x * y, c2 * y * z,
                             c3 * (3.0f * z * z - 1.0f), c2 * x * z, c4 * (x * x - y * y)};
        __global const float *sh = extra + 3;  // already × the cosine lobe's factors × k_d / k
        for (int i = 0; i < 9; ++i) {
            r += basis[i] * (vf)(sh[3 * i]);
            g += basis[i] * (vf)(sh[3 * i + 1]);
            b += basis[i] * (vf)(sh[3 * i + 2]);
        }
    }
#endif
#if DIFFUSE == 3
    {
        vf er, eg, eb;  // E(n) with n in the probe's frame (n_probe = rotᵀ n)
        sample_map(irr, IRR_H, rot[0] * nx + rot[3] * ny + rot[6] * nz, rot[1] * nx + rot[4] * ny + rot[7] * nz,
                   rot[2] * nx + rot[5] * ny + rot[8] * nz, &er, &eg, &eb);
        r += er * (vf)(IRRADIANCE_SCALE);
        g += eg * (vf)(IRRADIANCE_SCALE);
        b += eb * (vf)(IRRADIANCE_SCALE);
    }
#endif
#if SPECULAR == 2
    {
        vf sr, sg, sb;
        sample_map(map, MAP_H, rot[0] * rvx + rot[3] * rvy + rot[6] * rvz, rot[1] * rvx + rot[4] * rvy + rot[7] * rvz,
                   rot[2] * rvx + rot[5] * rvy + rot[8] * rvz, &sr, &sg, &sb);
        // The map holds (n + 1)/2π · the lobe integral; SPECULAR_SCALE = k_s · 2π/(n + 1) / k.
        r += sr * (vf)(SPECULAR_SCALE);
        g += sg * (vf)(SPECULAR_SCALE);
        b += sb * (vf)(SPECULAR_SCALE);
    }
#endif

#if TEXTURE
    __global const float *albedo = pixels + (SPECULAR != 0 && VIEW ? 6 : 3) * STRIDE + o;
    r *= VLOAD(0, albedo);
    g *= VLOAD(0, albedo + STRIDE);
    b *= VLOAD(0, albedo + 2 * STRIDE);
#endif
    VSTORE(r, 0, out + o);
    VSTORE(g, 0, out + STRIDE + o);
    VSTORE(b, 0, out + 2 * STRIDE + o);
}
