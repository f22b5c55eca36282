// The visual hull's texture with z-buffer visibility, the float32 twin of the numpy stage of
// station/subject/hull/texture.py, whose docstring defines the terms and the method. The host
// compacts the virtual pixels with depth; each work-item takes LANES of them in vector lanes
// (PoCL vectorises one-pixel work-items badly, DESIGN.md) and gathers what lies elsewhere (the
// depth's neighbours, silhouette bytes, z-buffer cells, colours) lane by lane.
//
//   splat    each point's z in every view whose image it lies in, as the minimum over its
//            z-buffer cell (atomic_min on the bits of a positive float, which order as the
//            floats do);
//   erode    each cell's 3 × 3 minimum (the numpy stage's cv2.erode, its border ignored), so
//            that no cell is left empty between splats;
//   texture  each point's normal from the depth's 4-neighbour stencil, then per view the
//            back-face test, the projection, the bilinear footprint on the silhouette, the
//            eroded z-buffer with its slope-scaled allowance and the angle penalty; then the
//            Unstructured Lumigraph's k-nearest weights (or, where no view sees the point, the
//            nearest view in angle among those whose image it lies in, counted in `unseen`)
//            and the weighted bilinear samples of the views' colours.
//
// Geometry (the host's TextureKernel packs it, per rig), relative to the virtual centre C so
// that float32 keeps millimetres: g[0..8] the matrix M (row-major) with X − C = z · M (column,
// row, 1) for the virtual pixel (column, row) at z-depth z; then per view k at g + 9 + 16 k:
// H_k = K_k R_k M (9, row-major) and a_k = K_k (R_k C + t_k) (3), so that the point's
// homogeneous image is z · H_k (column, row, 1) + a_k (a virtual camera at camera k gives its
// pixels exactly), C_k − C (3), and the z-buffer's allowance per metre of depth and unit of
// slope (1): the slope's reach in pixels over the shorter focal length in pixels. Per view ints at
// s + 6 k: width, height, the offset of its silhouette in `masks` (bytes, 0 or 1, row-major),
// the offset of its z-buffer, and the z-buffer's pitch (its columns rounded up to LANES) and rows.
//
// Build options: VIEWS (at most MAX_VIEWS), BLEND (views blended), LANES (8 or 16), WIDTH and
// HEIGHT (virtual), CELL (z-buffer cell px), NEAR_M, FOOTPRINT, OFFSET_M (surface offset),
// MAX_SLOPE, MIN_PENALTY, NORMAL_EDGE.

// vf, vi, CONVERT_VI, CONVERT_VF, VSTORE, VLOAD: LANES-wide vectors (lanes.cl, prepended).

#define MAX_VIEWS 16
#define GEOMETRY_VIEW 16
#define SIZES_VIEW 6

// The floats at `index` of `base`, every lane's index valid: one AVX-512 gather where the target
// has it (as hull.cl does), else a loop of loads.
inline vf gather_float(__global const float *base, const vi index)
{
#if defined(__AVX512F__) && LANES == 16
    return __builtin_ia32_gathersiv16sf((vf)(0.0f), (const __private void *)(size_t)base, index, (ushort)0xffff, 4);
#else
    int at[LANES];
    float value[LANES];
    VSTORE(index, 0, at);
    for (int l = 0; l < LANES; ++l)
        value[l] = base[at[l]];
    return VLOAD(0, value);
#endif
}

// The two bytes at each byte offset `index` of `base` (little-endian, the first in the low
// byte), every lane's index valid and the buffer 3 bytes longer for the gather's 4-byte words.
inline vi gather_pair(__global const uchar *base, const vi index)
{
#if defined(__AVX512F__) && LANES == 16
    return __builtin_ia32_gathersiv16si((vi)(0), (const __private void *)(size_t)base, index, (ushort)0xffff, 1) & 0xffff;
#else
    int at[LANES], value[LANES];
    VSTORE(index, 0, at);
    for (int l = 0; l < LANES; ++l)
        value[l] = base[at[l]] | base[at[l] + 1] << 8;
    return VLOAD(0, value);
#endif
}

// The lanes' pixels, their depth, column and row.
inline void load_points(__global const int *pixels, __global const float *depth, const int first, vi *pixel, vf *z,
                        vf *column, vf *row)
{
    *pixel = VLOAD(0, pixels + first);
    *z = gather_float(depth, *pixel);
    *column = CONVERT_VF(*pixel % WIDTH);
    *row = CONVERT_VF(*pixel / WIDTH);
}

// X − C, one vector per axis.
inline void offset_of(__constant const float *g, const vf column, const vf row, const vf z, vf *x, vf *y, vf *w)
{
    *x = z * (g[0] * column + (g[1] * row + g[2]));
    *y = z * (g[3] * column + (g[4] * row + g[5]));
    *w = z * (g[6] * column + (g[7] * row + g[8]));
}

// The homogeneous image z · H_k (column, row, 1) + a_k in view k (its geometry at v).
inline void homogeneous(__constant const float *v, const vf column, const vf row, const vf z, vf *hx, vf *hy,
                        vf *hz)
{
    *hx = z * (v[0] * column + (v[1] * row + v[2])) + v[9];
    *hy = z * (v[3] * column + (v[4] * row + v[5])) + v[10];
    *hz = z * (v[6] * column + (v[7] * row + v[8])) + v[11];
}

__kernel void splat(__global const int *pixels, __global const float *depth, __constant const float *g,
                    __constant const int *s, __global int *zbuffer)
{
    const int first = get_global_id(0) * LANES;
    vi pixel;
    vf z, column, row;
    load_points(pixels, depth, first, &pixel, &z, &column, &row);
#pragma unroll
    for (int k = 0; k < VIEWS; ++k) {
        __constant const float *v = g + 9 + GEOMETRY_VIEW * k;
        __constant const int *size = s + SIZES_VIEW * k;
        vf hx, hy, hz;
        homogeneous(v, column, row, z, &hx, &hy, &hz);
        const vf c = floor(hx / hz + 0.5f), r = floor(hy / hz + 0.5f);
        const vi in_image = (hz >= NEAR_M) & (c >= 0.0f) & (r >= 0.0f) & (c < (float)size[0]) & (r < (float)size[1]);
        int cell[LANES], bits[LANES], in[LANES];
        VSTORE(size[3] + (CONVERT_VI(r) / CELL) * size[4] + CONVERT_VI(c) / CELL, 0, cell);
        VSTORE(CAT(as_int, LANES)(hz), 0, bits);
        VSTORE(in_image, 0, in);
        for (int l = 0; l < LANES; ++l)
            if (in[l] && bits[l] < zbuffer[cell[l]])
                atomic_min(zbuffer + cell[l], bits[l]);
    }
}

__kernel void erode(__constant const int *s, __global const int *zbuffer, __global float *front)
{
    // LANES cells of a row per work-item: the columns' minimum over the three rows, then over
    // each lane's neighbours (the rows' pitch is a multiple of LANES, its padding empty).
    const int across = get_global_id(0) * LANES, down = get_global_id(1);
    __constant const int *size = s + SIZES_VIEW * get_global_id(2);
    const int pitch = size[4], rows = size[5];
    if (across >= pitch || down >= rows)
        return;
    __global const int *up = zbuffer + size[3] + max(down - 1, 0) * pitch;
    __global const int *middle = zbuffer + size[3] + down * pitch;
    __global const int *low = zbuffer + size[3] + min(down + 1, rows - 1) * pitch;
    float line[LANES + 2];
    VSTORE(fmin(fmin(CAT(as_float, LANES)(VLOAD(0, up + across)), CAT(as_float, LANES)(VLOAD(0, middle + across))),
                CAT(as_float, LANES)(VLOAD(0, low + across))),
           0, line + 1);
    line[0] = across > 0 ? fmin(fmin(as_float(up[across - 1]), as_float(middle[across - 1])), as_float(low[across - 1]))
                         : INFINITY;
    const int right = across + LANES;
    line[LANES + 1] =
        right < pitch ? fmin(fmin(as_float(up[right]), as_float(middle[right])), as_float(low[right])) : INFINITY;
    VSTORE(fmin(VLOAD(0, line + 1), fmin(VLOAD(0, line), VLOAD(0, line + 2))), 0, front + size[3] + down * pitch + across);
}

// The neighbour's point (X − C) along one stencil direction where it lies on the same surface
// (its depth within NORMAL_EDGE of z), else the lane's own point.
inline void neighbour(__global const float *depth, __constant const float *g, const vi pixel, const vf column,
                      const vf row, const vf z, const int step_column, const int step_row, const vf x, const vf y,
                      const vf w, vf *nx, vf *ny, vf *nw)
{
    const vf c = column + (float)step_column, r = row + (float)step_row;
    const vi within = (c >= 0.0f) & (c < (float)WIDTH) & (r >= 0.0f) & (r < (float)HEIGHT);
    const vf near_z = select((vf)(NAN), gather_float(depth, select(pixel, pixel + (step_row * WIDTH + step_column), within)), within);
    const vi same = fabs(near_z - z) <= NORMAL_EDGE * z;  // NaN (none) is false
    vf ox, oy, ow;
    offset_of(g, c, r, near_z, &ox, &oy, &ow);
    *nx = select(x, ox, same);
    *ny = select(y, oy, same);
    *nw = select(w, ow, same);
}

// The angle atan2(across, along) for across >= 0, by a polynomial (max error 1.7e-6 rad): the
// library's atan2 on vectors is slow on PoCL.
inline vf angle_of(const vf across, const vf along)
{
    const vf ax = fabs(along);
    const vf a = fmin(ax, across) / fmax(fmax(ax, across), 1e-30f);
    const vf s = a * a;
    vf r = a * (0.99997726f + s * (-0.33262347f + s * (0.19354346f + s * (-0.11643287f + s * (0.05265332f - s * 0.01172120f)))));
    r = select(r, 1.57079633f - r, across > ax);
    return select(r, 3.14159265f - r, along < 0.0f);
}

// Whether every silhouette pixel that each lane's bilinear sample at (x, y) weighs by more
// than FOOTPRINT is on the silhouette (one column or two, one row or two), for the lanes in
// `look`; false elsewhere.
inline vi on_silhouette(__global const uchar *mask, __constant const int *size, const vf x, const vf y, vi look)
{
    const int width = size[0], height = size[1];
    const vf c = floor(x + FOOTPRINT), r = floor(y + FOOTPRINT);
    const vi wide = floor(x + (1.0f - FOOTPRINT)) > c, tall = floor(y + (1.0f - FOOTPRINT)) > r;
    look &= (c >= 0.0f) & (r >= 0.0f) & ~(wide & (c + 1.0f >= (float)width)) & ~(tall & (r + 1.0f >= (float)height));
    const vi at = select((vi)(size[2]), size[2] + CONVERT_VI(r) * width + CONVERT_VI(c), look);
    const vi top = gather_pair(mask, at), bottom = gather_pair(mask, select(at, at + width, look & tall));
    const vi full = select((vi)(0x0001), (vi)(0x0101), wide);  // the bytes the sample weighs in a row
    return look & ((top & full) == full) & (~tall | ((bottom & full) == full));
}

// Each lane's bilinear sample of a view's colours (H, W, 3) at (x, y), its edges replicated,
// for the lanes in `take`; 0 elsewhere.
inline void sample(__global const float *colours, __constant const int *size, const vf x, const vf y, const vi take,
                   vf *red, vf *green, vf *blue)
{
    const int width = size[0], height = size[1];
    const vf x0 = floor(x), y0 = floor(y);
    const vf fx = x - x0, fy = y - y0;
    const vi c0 = clamp(CONVERT_VI(x0), 0, width - 1), c1 = clamp(CONVERT_VI(x0) + 1, 0, width - 1);
    const vi r0 = clamp(CONVERT_VI(y0), 0, height - 1) * width, r1 = clamp(CONVERT_VI(y0) + 1, 0, height - 1) * width;
    const vi a00 = 3 * select((vi)(0), r0 + c0, take), a01 = 3 * select((vi)(0), r0 + c1, take);
    const vi a10 = 3 * select((vi)(0), r1 + c0, take), a11 = 3 * select((vi)(0), r1 + c1, take);
    vf channel[3];
    for (int e = 0; e < 3; ++e) {
        const vf top = mix(gather_float(colours + e, a00), gather_float(colours + e, a01), fx);
        const vf bottom = mix(gather_float(colours + e, a10), gather_float(colours + e, a11), fx);
        channel[e] = select((vf)(0.0f), mix(top, bottom, fy), take);
    }
    *red = channel[0];
    *green = channel[1];
    *blue = channel[2];
}

#define COLOURS_ARG(k) __global const float *colours##k
__kernel void texture(const int count, __global const int *pixels, __global const float *depth,
                      __constant const float *g, __constant const int *s, __global const uchar *masks,
                      __global const float *front, __global float *out, __global int *unseen, COLOURS_ARG(0),
                      COLOURS_ARG(1), COLOURS_ARG(2), COLOURS_ARG(3), COLOURS_ARG(4), COLOURS_ARG(5),
                      COLOURS_ARG(6), COLOURS_ARG(7), COLOURS_ARG(8), COLOURS_ARG(9), COLOURS_ARG(10),
                      COLOURS_ARG(11), COLOURS_ARG(12), COLOURS_ARG(13), COLOURS_ARG(14),
                      COLOURS_ARG(15))
{
    // `out` takes the colours as three planes (red, green, blue) of the padded point count.
    // OpenCL has no array of buffers: each view's colours (H, W, 3) are their own argument (the
    // host's own arrays, not copied), MAX_VIEWS of them.
    __global const float *colours[MAX_VIEWS] = {colours0,  colours1,  colours2,  colours3, colours4,  colours5,
                                                colours6,  colours7,  colours8,  colours9, colours10, colours11,
                                                colours12, colours13, colours14, colours15};
    const int first = get_global_id(0) * LANES;
    vi pixel;
    vf z, column, row;
    load_points(pixels, depth, first, &pixel, &z, &column, &row);
    vf qx, qy, qw;
    offset_of(g, column, row, z, &qx, &qy, &qw);

    // The normal, from the 4-neighbour stencil, turned towards the virtual camera.
    vf ex, ey, ew, wx, wy, ww, sx, sy, sw, nx, ny, nw;
    neighbour(depth, g, pixel, column, row, z, 1, 0, qx, qy, qw, &ex, &ey, &ew);
    neighbour(depth, g, pixel, column, row, z, -1, 0, qx, qy, qw, &wx, &wy, &ww);
    neighbour(depth, g, pixel, column, row, z, 0, 1, qx, qy, qw, &sx, &sy, &sw);
    neighbour(depth, g, pixel, column, row, z, 0, -1, qx, qy, qw, &nx, &ny, &nw);
    const vf ax = ex - wx, ay = ey - wy, aw = ew - ww;  // across the row
    const vf dx = sx - nx, dy = sy - ny, dw = sw - nw;  // down the column
    vf mx = dy * aw - dw * ay, my = dw * ax - dx * aw, mw = dx * ay - dy * ax;
    const vf flip = select((vf)(1.0f), (vf)(-1.0f), mx * qx + my * qy + mw * qw > 0.0f);
    mx *= flip;
    my *= flip;
    mw *= flip;
    const vf normal_sq = mx * mx + my * my + mw * mw;

    vf seen_penalty[VIEWS], xs[VIEWS], ys[VIEWS];
    vf nearest[BLEND + 1];
    for (int j = 0; j <= BLEND; ++j)
        nearest[j] = (vf)(INFINITY);
    vf fallback_penalty = (vf)(INFINITY);
    vi fallback = (vi)(-1);
#pragma unroll
    for (int k = 0; k < VIEWS; ++k) {
        __constant const float *v = g + 9 + GEOMETRY_VIEW * k;
        __constant const int *size = s + SIZES_VIEW * k;
        vf hx, hy, hz;
        homogeneous(v, column, row, z, &hx, &hy, &hz);
        const vf x = hx / hz, y = hy / hz;
        xs[k] = x;
        ys[k] = y;
        const vf c = floor(x + 0.5f), r = floor(y + 0.5f);
        const vi in_image = (hz >= NEAR_M) & (c >= 0.0f) & (r >= 0.0f) & (c < (float)size[0]) & (r < (float)size[1]);
        const vf tx = v[12] - qx, ty = v[13] - qy, tw = v[14] - qw;  // C_k − X
        const vf towards = mx * tx + my * ty + mw * tw;
        const vf cx = qy * tw - qw * ty, cy = qw * tx - qx * tw, cw = qx * ty - qy * tx;
        const vf penalty = angle_of(sqrt(cx * cx + cy * cy + cw * cw), -(qx * tx + qy * ty + qw * tw));
        const vi nearer = in_image & (penalty < fallback_penalty);
        fallback_penalty = select(fallback_penalty, penalty, nearer);
        fallback = select(fallback, (vi)(k), nearer);

        vi seen = in_image & (towards >= 0.0f);
        if (any(seen))
            seen &= on_silhouette(masks, size, x, y, seen);
        if (any(seen)) {
            // tan of the angle between the normal and the ray to the camera, |n × t| / (n · t)
            const vf across_sq = fmax(normal_sq * (tx * tx + ty * ty + tw * tw) - towards * towards, 0.0f);
            const vf slope = select((vf)(MAX_SLOPE), fmin(sqrt(across_sq) / towards, MAX_SLOPE), towards > 0.0f);
            const vi cell = select((vi)(size[3]), size[3] + (CONVERT_VI(r) / CELL) * size[4] + CONVERT_VI(c) / CELL, seen);
            seen &= hz <= gather_float(front, cell) + (OFFSET_M + v[15] * hz * slope);
        }
        vf p = select((vf)(INFINITY), penalty, seen);
        seen_penalty[k] = p;
        for (int j = 0; j <= BLEND; ++j) {  // insert into the sorted nearest
            const vf kept = nearest[j];
            nearest[j] = fmin(kept, p);
            p = fmax(kept, p);
        }
    }

    // The weights: the nearest BLEND views that see the point, else the fallback alone.
    const vf next = fmin(nearest[BLEND], M_PI_F);
    const vi alone = isinf(nearest[0]);
    vf raw[VIEWS];
    vf total = (vf)(0.0f);
#pragma unroll
    for (int k = 0; k < VIEWS; ++k) {
        const vf p = seen_penalty[k];
        raw[k] = select((vf)(0.0f), (1.0f - p / next) / fmax(p, MIN_PENALTY), p < next);
        total += raw[k];
    }
    vf red = (vf)(0.0f), green = (vf)(0.0f), blue = (vf)(0.0f);
#pragma unroll
    for (int k = 0; k < VIEWS; ++k) {
        const vf weight = select(select((vf)(0.0f), raw[k] / total, total > 0.0f), (vf)(1.0f), alone & (fallback == k));
        const vi take = weight > 0.0f;
        if (!any(take))
            continue;
        vf r, gr, b;
        sample(colours[k], s + SIZES_VIEW * k, xs[k], ys[k], take, &r, &gr, &b);
        red += weight * r;
        green += weight * gr;
        blue += weight * b;
    }
    const int padded = get_global_size(0) * LANES;
    VSTORE(red, 0, out + first);
    VSTORE(green, 0, out + padded + first);
    VSTORE(blue, 0, out + 2 * padded + first);
    int lanes_alone[LANES];
    VSTORE(alone, 0, lanes_alone);
    int none = 0;
    for (int l = 0; l < LANES; ++l)
        none += lanes_alone[l] && first + l < count;
    if (none)
        atomic_add(unseen, none);
}
