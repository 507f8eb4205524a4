// Triangle/box clipping for the perfect splits of the SAH kd-tree builder.
#include "accel/kdtree/clip.h"

#include <array>
#include <cmath>

namespace raysift::kdtree {
namespace {

struct DVec {
    double v[3];
};

/// One Sutherland-Hodgman pass: keeps the part with sign * (p[axis] - plane) <= 0.
int clip_polygon(const DVec* in, int n, DVec* out, int axis, double plane, double sign) {
    int m = 0;
    for (int i = 0; i < n; ++i) {
        const DVec& a = in[i];
        const DVec& b = in[(i + 1) % n];
        const double da = sign * (a.v[axis] - plane), db = sign * (b.v[axis] - plane);
        if (da <= 0) out[m++] = a;
        if ((da < 0 && db > 0) || (da > 0 && db < 0)) {
            const double s = da / (da - db);
            DVec p;
            for (int k = 0; k < 3; ++k) p.v[k] = a.v[k] + s * (b.v[k] - a.v[k]);
            p.v[axis] = plane;  // exactly on the plane
            out[m++] = p;
        }
    }
    return m;
}

}  // namespace

std::optional<BBox> clip_triangle_to_box(const Triangle& tri, const BBox& cell) {
    // Grow the clip box by a hair relative to its size and position, so that
    // rounding in the clipping never drops a part of the triangle inside it.
    const Vec3 ext = cell.diagonal();
    const double grow =
        1e-9 * std::max({double(ext.x), double(ext.y), double(ext.z), double(std::fabs(cell.lo.x)),
                         double(std::fabs(cell.lo.y)), double(std::fabs(cell.lo.z)), double(std::fabs(cell.hi.x)),
                         double(std::fabs(cell.hi.y)), double(std::fabs(cell.hi.z))});
    std::array<DVec, 10> buf_a, buf_b;
    buf_a[0] = {{tri.v0.x, tri.v0.y, tri.v0.z}};
    buf_a[1] = {{tri.v1.x, tri.v1.y, tri.v1.z}};
    buf_a[2] = {{tri.v2.x, tri.v2.y, tri.v2.z}};
    int n = 3;
    DVec* in = buf_a.data();
    DVec* out = buf_b.data();
    for (int axis = 0; axis < 3 && n > 0; ++axis) {
        n = clip_polygon(in, n, out, axis, double(cell.hi[axis]) + grow, 1.0);
        std::swap(in, out);
        n = clip_polygon(in, n, out, axis, double(cell.lo[axis]) - grow, -1.0);
        std::swap(in, out);
    }
    if (n == 0) return std::nullopt;
    double lo[3] = {in[0].v[0], in[0].v[1], in[0].v[2]}, hi[3] = {lo[0], lo[1], lo[2]};
    for (int i = 1; i < n; ++i)
        for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], in[i].v[k]), hi[k] = std::max(hi[k], in[i].v[k]);
    BBox b;
    for (int k = 0; k < 3; ++k) {
        // Round outwards, then keep inside the cell.
        float l = float(lo[k]), h = float(hi[k]);
        if (double(l) > lo[k]) l = std::nextafter(l, -INFINITY);
        if (double(h) < hi[k]) h = std::nextafter(h, INFINITY);
        b.lo[k] = std::max(l, cell.lo[k]);
        b.hi[k] = std::min(h, cell.hi[k]);
        if (b.lo[k] > b.hi[k]) return std::nullopt;
    }
    return b;
}

}  // namespace raysift::kdtree
