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
    const m8 has = isgreater(z, (v8)(0.0f));
    if (!any(has)) {
        vstore8((v8)(NAN), 0, out + o);
        vstore8((v8)(NAN), 0, out + ROW * height + o);
        vstore8((v8)(NAN), 0, out + 2 * ROW * height + o);
        vstore8((uchar8)(0), 0, valid + o);
        return;
    }
    const v8 ax = ((v8)(0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f) + (float)x0 - cx) / fx;
    const float ay = -((float)y - cy) / fy;
    const v8 limit = EDGE * z;
    p8 p;
    p.x = ax * z;
    p.y = ay * z;
    p.z = -z;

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
    found = found & has & isgreater(length, (v8)(0.0f));
    const v8 towards = select((v8)(-1.0f), (v8)(1.0f), isless(n.x * p.x + n.y * p.y + n.z * p.z, (v8)(0.0f)));
    const v8 scale = select((v8)(NAN), towards / length, found);
    vstore8(n.x * scale, 0, out + o);
    vstore8(n.y * scale, 0, out + ROW * height + o);
    vstore8(n.z * scale, 0, out + 2 * ROW * height + o);
    vstore8(convert_uchar8(found & 1), 0, valid + o);
}
