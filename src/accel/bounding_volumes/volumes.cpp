// The slab tables, the oriented-box fits (DiTO-style frames, Larsson &
// Kallberg, "Fast Computation of Tight-Fitting Oriented Bounding Boxes",
// Game Engine Gems 2, 2011; fixed frames after Kern et al. 2025) and the
// double-precision sphere and OBB tests.
#include <algorithm>
#include <cmath>

#include "volumes.h"

namespace raysift::bv::detail {
namespace {

template <int M>
std::array<std::array<float, 3>, M> table(std::initializer_list<std::span<const float[3]>> parts) {
    std::array<std::array<float, 3>, M> t{};
    int i = 0;
    for (const auto& part : parts)
        for (const auto& d : part) t[size_t(i++)] = {d[0], d[1], d[2]};
    return t;
}

struct DVec {
    double x, y, z;
};
DVec sub(const Vec3& a, const Vec3& b) { return {double(a.x) - b.x, double(a.y) - b.y, double(a.z) - b.z}; }
double ddot(const DVec& a, const DVec& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
DVec dcross(const DVec& a, const DVec& b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
double dlen(const DVec& a) { return std::sqrt(ddot(a, a)); }
DVec unit(const DVec& a) {
    const double l = dlen(a);
    return {a.x / l, a.y / l, a.z / l};
}

/// Surface area of the box a frame (3 float directions) gives the vertices; its extents in lo, hi.
double frame_area(const float (*axes)[3], std::span<const Vec3> verts, float* lo, float* hi) {
    double e[3];
    for (int i = 0; i < 3; ++i) {
        slab_extent(axes[i], verts, lo[i], hi[i]);
        e[i] = double(hi[i]) - lo[i];
    }
    return e[0] * e[1] + e[1] * e[2] + e[2] * e[0];
}

/// A frame from a unit edge direction and a unit normal, as floats.
void frame_from(const DVec& edge, const DVec& normal, float (*axes)[3]) {
    const DVec third = dcross(normal, edge);
    const DVec f[3] = {edge, third, normal};
    for (int i = 0; i < 3; ++i) axes[i][0] = float(f[i].x), axes[i][1] = float(f[i].y), axes[i][2] = float(f[i].z);
}

/// The candidate frames of DiTO: the triangle of the two most distant extremal points (along
/// the 7 k-DOP-14 directions) and the extremal point farthest from their line; one frame per
/// triangle edge. None when the points are collinear.
int dito_frames(std::span<const Vec3> verts, float (*frames)[3][3]) {
    Vec3 ext[14];
    for (int d = 0; d < 7; ++d) {
        const float* dir = d < 3 ? kAxes[d] : kCorners[d - 3];
        double lo = INFINITY, hi = -INFINITY;
        for (const Vec3& v : verts) {
            const double p = dot3(dir, v);
            if (p < lo) lo = p, ext[2 * d] = v;
            if (p > hi) hi = p, ext[2 * d + 1] = v;
        }
    }
    int best = 0;
    double best_d = -1;
    for (int d = 0; d < 7; ++d) {
        const double l = dlen(sub(ext[2 * d + 1], ext[2 * d]));
        if (l > best_d) best_d = l, best = d;
    }
    if (!(best_d > 0)) return 0;
    const Vec3 p0 = ext[2 * best], p1 = ext[2 * best + 1];
    const DVec e0 = unit(sub(p1, p0));
    Vec3 p2 = p0;
    double far = 0;
    for (const Vec3& q : ext) {
        const double dist = dlen(dcross(sub(q, p0), e0));
        if (dist > far) far = dist, p2 = q;
    }
    if (!(far > 0)) return 0;
    const DVec normal = unit(dcross(sub(p1, p0), sub(p2, p0)));
    const DVec edges[3] = {e0, unit(sub(p2, p1)), unit(sub(p0, p2))};
    for (int i = 0; i < 3; ++i) frame_from(edges[i], normal, frames[i]);
    return 3;
}

/// A slab of one OBB axis in double: the ray's interval within it, padded by the rounding of the projection.
bool obb_slab(const float* axis, float lo, float hi, const Obb::RayData& r, double& tn, double& tf) {
    const double a[3] = {axis[0], axis[1], axis[2]};
    const double o = a[0] * r.org[0] + a[1] * r.org[1] + a[2] * r.org[2];
    const double den = a[0] * r.dir[0] + a[1] * r.dir[1] + a[2] * r.dir[2];
    // The watertight test may place a hit a few float roundings outside its triangle: pad as the k-DOPs do.
    const double pad = kOriginPad * (std::fabs(a[0] * r.org[0]) + std::fabs(a[1] * r.org[1]) + std::fabs(a[2] * r.org[2]) +
                                   std::fabs(double(lo)) + std::fabs(double(hi)));
    const double l = lo - pad, h = hi + pad;
    if (den == 0) return o >= l && o <= h;  // parallel: inside the slab or never
    double t0 = (l - o) / den, t1 = (h - o) / den;
    if (t0 > t1) std::swap(t0, t1);
    tn = std::max(tn, t0 - std::fabs(t0) * 0x1p-40);
    tf = std::min(tf, t1 + std::fabs(t1) * 0x1p-40);
    return tn <= tf;
}

}  // namespace

template <>
const std::array<std::array<float, 3>, 3>& Dop<3>::directions() {
    static const auto t = table<3>({kAxes});
    return t;
}
template <>
const std::array<std::array<float, 3>, 7>& Dop<7>::directions() {
    static const auto t = table<7>({kAxes, kCorners});
    return t;
}
template <>
const std::array<std::array<float, 3>, 9>& Dop<9>::directions() {
    static const auto t = table<9>({kAxes, kEdges});
    return t;
}
template <>
const std::array<std::array<float, 3>, 13>& Dop<13>::directions() {
    static const auto t = table<13>({kAxes, kCorners, kEdges});
    return t;
}

const std::array<std::array<float, 3>, 3 * kFrames>& frame_directions() {
    static const auto t = [] {
        std::array<std::array<float, 3>, 3 * kFrames> out{};
        const double step = M_PI / 8;  // 22.5 degrees
        int f = 0;
        for (int ix = 0; ix < 2; ++ix)
            for (int iy = 0; iy < 4; ++iy)
                for (int iz = 0; iz < 4; ++iz, ++f) {
                    const double ax = 2 * ix * step, ay = iy * step, az = iz * step;
                    const double cx = std::cos(ax), sx = std::sin(ax), cy = std::cos(ay), sy = std::sin(ay);
                    const double cz = std::cos(az), sz = std::sin(az);
                    // R = Rx * Ry * Rz; its rows are the frame's axes.
                    const double r[3][3] = {{cy * cz, -cy * sz, sy},
                                            {sx * sy * cz + cx * sz, -sx * sy * sz + cx * cz, -sx * cy},
                                            {-cx * sy * cz + sx * sz, cx * sy * sz + sx * cz, cx * cy}};
                    for (int i = 0; i < 3; ++i) out[size_t(3 * f + i)] = {float(r[i][0]), float(r[i][1]), float(r[i][2])};
                }
        return out;
    }();
    return t;
}

void DiscreteObb::fit(std::span<const Vec3> verts, float* out) {
    uint32_t best = 0;
    double best_area = INFINITY;
    float lo[3], hi[3];
    for (uint32_t f = 0; f < kFrames; ++f) {
        const double a = frame_area(dirs() + 3 * f, verts, lo, hi);
        if (a < best_area) {
            best_area = a, best = f;
            std::copy(lo, lo + 3, out + 1), std::copy(hi, hi + 3, out + 4);
        }
    }
    std::memcpy(out, &best, sizeof best);
    out[7] = 0;
}

void Obb::fit(std::span<const Vec3> verts, float* out) {
    float frames[4][3][3];
    const int n = dito_frames(verts, frames);
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) frames[n][i][j] = kAxes[i][j];  // the AABB frame is always a candidate
    double best_area = INFINITY;
    float lo[3], hi[3];
    for (int f = 0; f <= n; ++f) {
        const double a = frame_area(frames[f], verts, lo, hi);
        if (a < best_area) {
            best_area = a;
            for (int i = 0; i < 3; ++i) std::copy(frames[f][i], frames[f][i] + 3, out + 3 * i);
            std::copy(lo, lo + 3, out + 9), std::copy(hi, hi + 3, out + 12);
        }
    }
    out[15] = 0;
}

bool Obb::hit(const RayData& r, const float* v, float tmax, float& tnear) {
    double tn = r.tmin, tf = tmax;
    for (int i = 0; i < 3; ++i)
        if (!obb_slab(v + 3 * i, v[9 + i], v[12 + i], r, tn, tf)) return false;
    tnear = down(tn);  // rounded down: it orders and culls subtrees
    return true;
}

void Sphere::fit(std::span<const Vec3> verts, float* out) {
    BBox box;
    for (const Vec3& v : verts) box.extend(v);
    const Vec3 c = box.center();
    double r2 = 0;
    for (const Vec3& v : verts) {
        const DVec d = sub(v, c);
        r2 = std::max(r2, ddot(d, d));
    }
    out[0] = c.x, out[1] = c.y, out[2] = c.z;
    out[3] = up(std::sqrt(r2) * (1 + 1e-6));
}

bool Sphere::hit(const RayData& r, const float* v, float tmax, float& tnear) {
    const double oc[3] = {r.org[0] - v[0], r.org[1] - v[1], r.org[2] - v[2]};
    const double oc_len = std::sqrt(oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2]);
    // The radius padded as the slabs are: for the float roundings of the watertight test's hit
    // points, which grow with the coordinates, and of the distances below.
    const double radius =
        double(v[3]) + kOriginPad * (oc_len + std::fabs(double(v[0])) + std::fabs(double(v[1])) + std::fabs(double(v[2])));
    const double b = oc[0] * r.dir[0] + oc[1] * r.dir[1] + oc[2] * r.dir[2];
    // b^2 - |dir|^2 (|oc|^2 - radius^2) without its cancellation: |dir|^2 radius^2 - |oc x dir|^2.
    const DVec cr = dcross({oc[0], oc[1], oc[2]}, {r.dir[0], r.dir[1], r.dir[2]});
    const double disc = r.dir_len2 * radius * radius - ddot(cr, cr);
    if (disc < 0) return false;
    const double root = std::sqrt(disc);
    const double t0 = (-b - root) / r.dir_len2, t1 = (-b + root) / r.dir_len2;
    const double slack = 0x1p-40 * (std::fabs(t0) + std::fabs(t1));
    if (t1 + slack < r.tmin || t0 - slack > tmax) return false;
    tnear = down(std::max(t0 - slack, double(r.tmin)));
    return true;
}

}  // namespace raysift::bv::detail
