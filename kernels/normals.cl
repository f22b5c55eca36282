// Normals from depth, eight pixels of a row per work-item in float8 lanes (PoCL vectorises
// one-pixel work-items badly; DESIGN.md). The float32 twin of station/subject/normals.py.
//
// depth is metres, NaN where there is none, in a buffer padded by the host: row y of the
// image starts at (y + 1) * PITCH + 1, and the border and the tail of each row are NaN, so
// every neighbour load is in bounds and off-image neighbours are simply missing.
// A pixel back-projects to P = ((x - cx) / fx · z, -(y - cy) / fy · z, -z): OpenCV's convention,
// pixel (x, y)'s centre at (x, y) (the subject camera looks down -Z, +Y up). A neighbour is usable when it has depth and
// |z_n - z| <= EDGE · z. METHOD (a build option) is 0 = four, 1 = eight, 2 = adaptive:
// four  - cross product of the central differences, one-sided where a side is missing;
// eight - the sum of the 8 triangles' normals over consecutive usable neighbours;
// adaptive - four where both axes' second differences are under CURVATURE · z, else eight.
// Normals are turned towards the camera and written as three planes (x, y, z) of ROW
// floats per image row, NaN where there is none, with valid = 1 or 0. Groups of eight
// pixels without depth only write NaN: only pixels with depth are computed.
//
// normals_compact is the live loop's form (kernels/subject_chain.py): it writes no planes of
// the whole image, only the pixels with a normal, compacted row by row (an atomic
// counter hands each row its slots) as the planes relight.cl reads, STRIDE floats each:
// n, then v = -P/|P| (VIEW_PLANES), then the texture's albedo (ALBEDO_PLANES), with each
// slot's pixel index (y * width + x) beside. valid (width per row) is rewritten, and where a
// pixel had a normal in the previous frame and has none now its 8-bit output is set to black,
// so the background is filled once, not per frame.

typedef float8 v8;
typedef int8 m8;

typedef struct { v8 x, y, z; } p8;

inline p8 offset_to(v8 ax, float ay, v8 z, v8 zn, float dx, float dy, float fx, float fy)
{
    // P(x + dx, y + dy) - P(x, y) with P's rays ax (per lane) and ay (per row).
    p8 d;
    d.x = (ax + dx / fx) * zn - ax * z;
    d.y = (ay - dy / fy) * zn - ay * z;
    d.z = z - zn;
    return d;
}

inline p8 cross8(p8 a, p8 b)
{
    p8 c;
    c.x = a.y * b.z - a.z * b.y;
    c.y = a.z * b.x - a.x * b.z;
    c.z = a.x * b.y - a.y * b.x;
    return c;
}

inline p8 pick(m8 keep, p8 a)
{
    p8 out;
    out.x = select((v8)(0.0f), a.x, keep);
    out.y = select((v8)(0.0f), a.y, keep);
    out.z = select((v8)(0.0f), a.z, keep);
    return out;
}

inline p8 sub8(p8 a, p8 b)
{
    p8 c;
    c.x = a.x - b.x;
    c.y = a.y - b.y;
    c.z = a.z - b.z;
    return c;
}

inline p8 add8(p8 a, p8 b)
{
    p8 c;
    c.x = a.x + b.x;
    c.y = a.y + b.y;
    c.z = a.z + b.z;
    return c;
}

typedef struct { p8 n; p8 p; m8 found; } stencil8;

inline stencil8 stencil_at(__global const float *depth, const int c, const v8 z, const int x0, const int y,
                           const float fx, const float fy, const float cx, const float cy)
{
    // The unit normal turned towards the camera of the eight pixels at depth + c, and which have one.
    const m8 has = isgreater(z, (v8)(0.0f));
    const v8 ax = ((v8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f) + (float)x0 - cx) / fx;
    const float ay = -((float)y - cy) / fy;
    const v8 limit = EDGE * z;
    stencil8 s;
    s.p.x = ax * z;
    s.p.y = ay * z;
    s.p.z = -z;

    // Ring of neighbours E, NE, N, NW, W, SW, S, SE as (dx, dy) image steps.
    const int dxs[8] = {1, 1, 0, -1, -1, -1, 0, 1};
    const int dys[8] = {0, -1, -1, -1, 0, 1, 1, 1};
    p8 off[8];
    m8 ok[8];
    for (int i = 0; i < 8; ++i) {
        const v8 zn = vload8(0, depth + c + dys[i] * PITCH + dxs[i]);
        ok[i] = islessequal(fabs(zn - z), limit);
        off[i] = offset_to(ax, ay, z, zn, (float)dxs[i], (float)dys[i], fx, fy);
    }

    // Four: du = (E or P) - (W or P), dv = (S or P) - (N or P); offsets are from P.
    const p8 du = sub8(pick(ok[0], off[0]), pick(ok[4], off[4]));
    const p8 dv = sub8(pick(ok[6], off[6]), pick(ok[2], off[2]));
    const p8 n4 = cross8(dv, du);
    const m8 found4 = (ok[0] | ok[4]) & (ok[6] | ok[2]);

#if METHOD != 0
    p8 n8 = {(v8)(0.0f), (v8)(0.0f), (v8)(0.0f)};
    m8 found8 = (m8)(0);
    for (int i = 0; i < 8; ++i) {
        const int j = (i + 1) & 7;
        const m8 both = ok[i] & ok[j];
        n8 = add8(n8, pick(both, cross8(off[j], off[i])));
        found8 |= both;
    }
#endif

#if METHOD == 0
    p8 n = n4;
    m8 found = found4;
#elif METHOD == 1
    p8 n = n8;
    m8 found = found8;
#else
    // Second differences of depth along both axes; a missing neighbour (NaN) is not smooth.
    const v8 zx = vload8(0, depth + c + 1) + vload8(0, depth + c - 1) - 2.0f * z;
    const v8 zy = vload8(0, depth + c + PITCH) + vload8(0, depth + c - PITCH) - 2.0f * z;
    const v8 bound = CURVATURE * z;
    const m8 smooth = islessequal(fabs(zx), bound) & islessequal(fabs(zy), bound);
    p8 n;
    n.x = select(n8.x, n4.x, smooth);
    n.y = select(n8.y, n4.y, smooth);
    n.z = select(n8.z, n4.z, smooth);
    m8 found = select(found8, found4, smooth);
#endif

    const v8 length = sqrt(n.x * n.x + n.y * n.y + n.z * n.z);
    s.found = found & has & isgreater(length, (v8)(0.0f));
    const v8 towards = select((v8)(-1.0f), (v8)(1.0f), isless(n.x * s.p.x + n.y * s.p.y + n.z * s.p.z, (v8)(0.0f)));
    const v8 scale = select((v8)(NAN), towards / length, s.found);
    s.n.x = n.x * scale;
    s.n.y = n.y * scale;
    s.n.z = n.z * scale;
    return s;
}

__kernel void normals(__global const float *depth, const float fx, const float fy, const float cx,
                      const float cy, const int width, const int height, __global float *out,
                      __global uchar *valid)
{
    const int group = get_global_id(0), y = get_global_id(1);
    const int x0 = group * 8;
    if (x0 >= width || y >= height)
        return;
    const int c = (y + 1) * PITCH + 1 + x0;
    const int o = y * ROW + x0;
    const v8 z = vload8(0, depth + c);
    if (!any(isgreater(z, (v8)(0.0f)))) {
        vstore8((v8)(NAN), 0, out + o);
        vstore8((v8)(NAN), 0, out + ROW * height + o);
        vstore8((v8)(NAN), 0, out + 2 * ROW * height + o);
        vstore8((uchar8)(0), 0, valid + o);
        return;
    }
    const stencil8 s = stencil_at(depth, c, z, x0, y, fx, fy, cx, cy);
    vstore8(s.n.x, 0, out + o);
    vstore8(s.n.y, 0, out + ROW * height + o);
    vstore8(s.n.z, 0, out + 2 * ROW * height + o);
    vstore8(convert_uchar8(s.found & 1), 0, valid + o);
}

#ifdef STRIDE
// One lane's slot: its normal, view and albedo planes and its pixel index; or, without a
// normal now but with one last frame, its 8-bit output back to black. Lane i by constant
// index, so nothing goes through private arrays.
#if VIEW_PLANES
#define VIEW_LANE(i)                                                      \
    pixels[(3 + 0) * STRIDE + slot] = view.x.s##i;                       \
    pixels[(3 + 1) * STRIDE + slot] = view.y.s##i;                       \
    pixels[(3 + 2) * STRIDE + slot] = view.z.s##i;
#else
#define VIEW_LANE(i)
#endif
#if ALBEDO_PLANES
#define ALBEDO_LANE(i)                                                                  \
    pixels[(3 + 3 * VIEW_PLANES + 0) * STRIDE + slot] = texture[3 * (first + i)];     \
    pixels[(3 + 3 * VIEW_PLANES + 1) * STRIDE + slot] = texture[3 * (first + i) + 1]; \
    pixels[(3 + 3 * VIEW_PLANES + 2) * STRIDE + slot] = texture[3 * (first + i) + 2];
#else
#define ALBEDO_LANE(i)
#endif
#define LANE(i)                                                                      \
    if (i < lanes) {                                                                 \
        if (s.found.s##i) {                                                          \
            valid[first + i] = 1;                                                    \
            index[slot] = first + i;                                                 \
            pixels[slot] = s.n.x.s##i;                                               \
            pixels[STRIDE + slot] = s.n.y.s##i;                                      \
            pixels[2 * STRIDE + slot] = s.n.z.s##i;                                  \
            VIEW_LANE(i)                                                             \
            ALBEDO_LANE(i)                                                           \
            ++slot;                                                                  \
        } else if (valid[first + i]) {                                               \
            srgb[3 * (first + i)] = srgb[3 * (first + i) + 1] = srgb[3 * (first + i) + 2] = 0; \
            valid[first + i] = 0;                                                    \
        }                                                                            \
    }

// One work-group per image row (ROW / 8 work-items): the row's pixels with a normal take
// consecutive slots, handed out by one atomic per row. An atomic per work-item cost 4.5 ms a
// 512² frame on PoCL, ten times the stencil.
__kernel void normals_compact(__global const float *depth, const float fx, const float fy, const float cx,
                              const float cy, const int width, const int height,
                              __global const float *texture,  // linear RGB, interleaved, width per row
                              __global int *count, __global float *pixels, __global int *index,
                              __global uchar *valid, __global uchar *srgb)
{
    __local int starts[ROW / 8 + 1];
    const int item = get_local_id(0), x0 = item * 8, y = get_global_id(1);
    const int c = (y + 1) * PITCH + 1 + x0;
    const int lanes = clamp(width - x0, 0, 8), first = y * width + x0;
    const v8 z = vload8(0, depth + c);
    stencil8 s;
    s.found = (m8)(0);
    if (lanes > 0 && any(isgreater(z, (v8)(0.0f))))
        s = stencil_at(depth, c, z, x0, y, fx, fy, cx, cy);
    const int k = -(s.found.s0 + s.found.s1 + s.found.s2 + s.found.s3 + s.found.s4 + s.found.s5 + s.found.s6 + s.found.s7);
    starts[item + 1] = k;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (item == 0) {  // the row's running sum, and its place among the rows
        int total = 0;
        for (int i = 1; i <= ROW / 8; ++i) {
            const int here = starts[i];
            starts[i] = total;
            total += here;
        }
        starts[0] = total > 0 ? atomic_add(count, total) : 0;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (k == 0 && as_ulong(vload8(0, valid + first)) == 0)  // nothing here now or last frame (8 bytes of tail)
        return;
    int slot = starts[0] + starts[item + 1];
#if VIEW_PLANES
    p8 view;
    const v8 away = -rsqrt(s.p.x * s.p.x + s.p.y * s.p.y + s.p.z * s.p.z);
    view.x = s.p.x * away;
    view.y = s.p.y * away;
    view.z = s.p.z * away;
#endif
    LANE(0) LANE(1) LANE(2) LANE(3) LANE(4) LANE(5) LANE(6) LANE(7)
}
#endif
