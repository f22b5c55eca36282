// The image-based visual hull's depth (Matusik et al. 2000): the float32 twin of
// station/subject/hull/depth.py, whose docstring defines the terms and the method. Each
// work-item takes a tile of 4 × (LANES / 4) virtual pixels in vector lanes (PoCL vectorises
// one-pixel work-items badly, DESIGN.md; a square tile's rays take more alike numbers of steps
// than a row's, 8% faster) and steps them together until each has met the hull or left the
// part of its ray that can hold it.
//
// Build options: VIEWS (the rig's cameras), LANES (8 or 16), ROW (floats per output row, a
// multiple of 4; the output has a multiple of LANES / 4 rows), NEAR_M (metres), PROBE (where a
// ray is tested past a step's end, as a fraction of its depth: off the pixel boundary it
// stopped at by far more than float32's rounding of the projection).
// geometry: C (3), Rᵀ K⁻¹ (9, row-major), the box's low and high corners (3 + 3), then per view
// a_k (3) and H_k (9, row-major): the ray's point at z-depth t projects to a_k + t · H_k (x, y, 1).
// windows: per view the silhouette's bounding box x0, x1, y0, y1 (pixels, inclusive), the row
// length of its distance field and the field's start in `fields` less y0 · row + x0, so that
// pixel (x, y) of view k is fields[base + y · row + x]. A field holds bytes: each pixel's
// chessboard distance (whole pixels) to the nearest silhouette pixel, 0 on the silhouette; the
// buffer has 3 bytes more, for the 4-byte reads of the hardware gather.

// vf, vi, CONVERT_VI, CONVERT_VF, VSTORE, VLOAD: LANES-wide vectors (lanes.cl, prepended).

#define GEOMETRY 18
#define VIEW_FLOATS 12
#define VIEW_INTS 6
// A boundary crossed this fraction of the depth before t is the one the ray is on (rounding);
// a solution further back is on the projection's other branch: the image never reaches it.
#define BEHIND 1e-4f

// The direction H_k (px, py, 1) of the ray's image in view k (a = the view's 12 floats):
// recomputed where it is needed rather than kept per view, which would hold 3 · VIEWS vectors.
inline void view_line(__constant const float *a, vf px, vf py, vf *bx, vf *by, vf *bz)
{
    *bx = a[3] * px + (a[4] * py + a[5]);
    *by = a[6] * px + (a[7] * py + a[8]);
    *bz = a[9] * px + (a[10] * py + a[11]);
}

// Keep the t where alpha + t · beta >= 0.
inline void clip(vf alpha, vf beta, vf *near, vf *far)
{
    const vf root = -alpha / beta;
    *near = select(*near, fmax(*near, root), beta > 0.0f);
    *far = select(*far, fmin(*far, root), beta < 0.0f);
    *far = select(*far, (vf)(-INFINITY), (beta == 0.0f) & (alpha < 0.0f));
}

// The t at which the ray's image, in the pixel centred at `pixel` on one axis and moving along
// it as sign(speed), leaves it: the root of a_e + t b_e = edge · (a_z + t b_z); +∞ if never.
inline vf crossing(vf t, vf pixel, vf speed, float a_e, vf b_e, float a_z, vf b_z)
{
    const vf edge = pixel + copysign((vf)(0.5f), speed);
    const vf at = (edge * a_z - a_e) / (b_e - edge * b_z);
    return select((vf)(INFINITY), at, (speed != 0.0f) & (at > t * (1.0f - BEHIND)));
}

// The distance field's bytes at `index`: one AVX-512 gather of 4-byte words where the target
// has it (the kernel takes 40% less time than with a loop of byte loads), else the loop.
inline vf field_at(__global const uchar *fields, vi index)
{
#if defined(__AVX512F__) && LANES == 16
    const vi words = __builtin_ia32_gathersiv16si((vi)(0), (const __private void *)(size_t)fields, index,
                                                  (ushort)0xffff, 1);
    return CONVERT_VF(words & 0xff);
#else
    int at[LANES];
    VSTORE(index, 0, at);
    float distance[LANES];
    for (int l = 0; l < LANES; ++l)
        distance[l] = (float)fields[at[l]];
    return VLOAD(0, distance);
#endif
}

__kernel void hull_depth(__constant const float *geometry, __constant const int *windows,
                         __global const uchar *fields, const int width, const int height,
                         __global float *depth)
{
    const int x0 = get_global_id(0) * 4, y0 = get_global_id(1) * (LANES / 4);
    if (x0 >= width || y0 >= height)
        return;
    float columns[LANES], rows[LANES];
    for (int l = 0; l < LANES; ++l) {
        columns[l] = (float)(x0 + l % 4);
        rows[l] = (float)(y0 + l / 4);
    }
    const vf px = VLOAD(0, columns);
    const vf py = VLOAD(0, rows);

    // The ray's part in the box (a slab test), then, per view, in front of it by NEAR_M and
    // projecting into the silhouette's bounding box: each bound is linear in t there.
    vf near = (vf)(NEAR_M), far = (vf)(INFINITY);
#pragma unroll
    for (int e = 0; e < 3; ++e) {
        const vf d = geometry[3 + 3 * e] * px + (geometry[4 + 3 * e] * py + geometry[5 + 3 * e]);
        const vf inv = 1.0f / d;
        const vf t_low = (geometry[12 + e] - geometry[e]) * inv;
        const vf t_high = (geometry[15 + e] - geometry[e]) * inv;
        near = fmax(near, fmin(t_low, t_high));
        far = fmin(far, fmax(t_low, t_high));
    }
    far = select(far, (vf)(-INFINITY), (px >= (float)width) | (py >= (float)height));
    if (!any(near <= far)) {
        for (int r = 0; r < LANES / 4; ++r)
            vstore4((float4)(NAN), 0, depth + (y0 + r) * ROW + x0);
        return;
    }
#pragma unroll
    for (int k = 0; k < VIEWS; ++k) {
        __constant const float *a = geometry + GEOMETRY + k * VIEW_FLOATS;
        __constant const int *w = windows + k * VIEW_INTS;
        vf bx, by, bz;
        view_line(a, px, py, &bx, &by, &bz);
        const float x_low = (float)w[0] - 0.5f, x_high = (float)w[1] + 0.5f;
        const float y_low = (float)w[2] - 0.5f, y_high = (float)w[3] + 0.5f;
        clip((vf)(a[2] - NEAR_M), bz, &near, &far);
        clip((vf)(a[0] - x_low * a[2]), bx - x_low * bz, &near, &far);
        clip((vf)(x_high * a[2] - a[0]), x_high * bz - bx, &near, &far);
        clip((vf)(a[1] - y_low * a[2]), by - y_low * bz, &near, &far);
        clip((vf)(y_high * a[2] - a[1]), y_high * bz - by, &near, &far);
    }

    // Each step tests the point just past t; a lane inside every view's cone has met the hull
    // at t. Otherwise no entry comes before the latest, over the views where it is outside, of
    // the t at which that view could first see it inside: where its image leaves its pixel
    // (a field distance D of 1), or has moved D − 1 pixels (chessboard), for D >= 2.
    vi going = near <= far;
    vi inside = (vi)(0);
    vf t = near;
    while (any(going)) {
        const vf probe = t * (1.0f + PROBE);
        vf ahead = probe;
        vi in = going;
#pragma unroll
        for (int k = 0; k < VIEWS; ++k) {
            __constant const float *a = geometry + GEOMETRY + k * VIEW_FLOATS;
            __constant const int *w = windows + k * VIEW_INTS;
            vf bx, by, bz;
            view_line(a, px, py, &bx, &by, &bz);
            const vf z = a[2] + probe * bz;
            const vf r = 1.0f / z;
            const vf i = clamp(floor((a[0] + probe * bx) * r + 0.5f), (float)w[0], (float)w[1]);
            const vf j = clamp(floor((a[1] + probe * by) * r + 0.5f), (float)w[2], (float)w[3]);
            const vi index =
                select((vi)(w[5] + w[2] * w[4] + w[0]), CONVERT_VI(j) * w[4] + CONVERT_VI(i) + w[5], going);
            const vf d = field_at(fields, index);
            const vi out = going & (d > 0.0f);
            in &= ~out;
            const vf sx = a[2] * bx - bz * a[0], sy = a[2] * by - bz * a[1];  // du/dt · z²
            // Both bounds, for all lanes: a branch on any() here made the kernel 50% slower.
            const vf leave = fmin(crossing(t, i, sx, a[0], bx, a[2], bz), crossing(t, j, sy, a[1], by, a[2], bz));
            // The image moves Δt · max(|sx|, |sy|) / (z · (z + Δt · b_z)) pixels (chessboard).
            const vf s = d - 1.0f;
            const vf den = fmax(fabs(sx), fabs(sy)) - s * z * bz;
            const vf moved = select((vf)(INFINITY), probe + s * z * z / den, den > 0.0f);
            ahead = select(ahead, fmax(ahead, select(leave, moved, d >= 2.0f)), out);
        }
        inside |= in;
        going &= ~in;
        t = select(t, ahead, going);
        going &= t <= far;
    }
    float out[LANES];
    VSTORE(select((vf)(NAN), t, inside), 0, out);
    for (int r = 0; r < LANES / 4; ++r)
        vstore4(vload4(r, out), 0, depth + (y0 + r) * ROW + x0);
}
