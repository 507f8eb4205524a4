// Polytope: clipping a convex cell by a plane, and the areas of its parts
// (the exact cell areas of Ize, Wald and Parker 2008's BSP SAH).
#include "accel/bsp/polytope.h"

#include <algorithm>

namespace raysift::bsp {
namespace {

/// Twice the vector area of a polygon streamed vertex by vertex (relative to a fixed origin).
struct VectorArea {
    DVec3 first, prev, sum;
    bool started = false;
    void add(const DVec3& p) {
        if (started) sum = sum + cross(prev, p);
        else first = p, started = true;
        prev = p;
    }
    DVec3 close() {
        if (started) sum = sum + cross(prev, first);
        return sum;
    }
};

/// Where the edge a-b (distances sa, sb of opposite signs) crosses the plane.
DVec3 crossing(const DVec3& a, const DVec3& b, double sa, double sb) {
    return a + (b - a) * (sa / (sa - sb));
}

/// Calls emit for each vertex of the polygon clipped to side * distance <= 0.
template <class Emit>
void clip_stream(const DVec3* v, size_t n, const double* s, double side, Emit&& emit) {
    for (size_t i = 0; i < n; ++i) {
        const size_t j = i + 1 == n ? 0 : i + 1;
        const double si = side * s[i], sj = side * s[j];
        if (si <= 0) emit(v[i]);
        if ((si < 0 && sj > 0) || (si > 0 && sj < 0)) emit(crossing(v[i], v[j], s[i], s[j]));
    }
}

/// The cap of a cut: the points on the plane, ordered counter-clockwise about `outward`, near-duplicates dropped.
std::vector<DVec3> cap_polygon(std::vector<DVec3> pts, const DVec3& outward, double tolerance) {
    if (pts.size() < 3) return {};
    DVec3 c;
    for (const DVec3& p : pts) c = c + p;
    c = c * (1.0 / double(pts.size()));
    const DVec3 a = std::fabs(outward.x) < 0.6 ? DVec3{1, 0, 0} : DVec3{0, 1, 0};
    const DVec3 u = cross(outward, a), w = cross(outward, u);
    std::vector<std::pair<double, DVec3>> by_angle;
    by_angle.reserve(pts.size());
    for (const DVec3& p : pts) by_angle.push_back({std::atan2(dot(p - c, w), dot(p - c, u)), p});
    std::sort(by_angle.begin(), by_angle.end(), [](const auto& l, const auto& r) { return l.first < r.first; });
    std::vector<DVec3> out;
    for (const auto& [angle, p] : by_angle)
        if (out.empty() || length(p - out.back()) > tolerance) out.push_back(p);
    while (out.size() > 1 && length(out.front() - out.back()) <= tolerance) out.pop_back();
    return out.size() >= 3 ? out : std::vector<DVec3>{};
}

}  // namespace

void clip_polygon(const DVec3* in, size_t count, const Plane& plane, double side, std::vector<DVec3>& out) {
    double s[64];
    std::vector<double> heap;
    double* dist = s;
    if (count > 64) heap.resize(count), dist = heap.data();
    for (size_t i = 0; i < count; ++i) dist[i] = plane.distance(in[i]);
    clip_stream(in, count, dist, side, [&](const DVec3& p) { out.push_back(p); });
}

Polytope Polytope::box(const BBox& b) {
    const DVec3 lo = to_double(b.lo), hi = to_double(b.hi);
    auto corner = [&](int i) { return DVec3{i & 1 ? hi.x : lo.x, i & 2 ? hi.y : lo.y, i & 4 ? hi.z : lo.z}; };
    // Corner indices of each face, counter-clockwise seen from outside.
    static constexpr int kFaces[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                         {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
    Polytope p;
    for (const auto& f : kFaces) p.add_face({corner(f[0]), corner(f[1]), corner(f[2]), corner(f[3])});
    return p;
}

void Polytope::add_face(const std::vector<DVec3>& face) {
    if (face.size() < 3) return;
    if (face_start_.empty()) face_start_.push_back(0);
    verts_.insert(verts_.end(), face.begin(), face.end());
    face_start_.push_back(uint32_t(verts_.size()));
}

double Polytope::area() const {
    if (empty()) return 0;
    const DVec3 origin = verts_[0];
    double sum = 0;
    for (size_t f = 0; f + 1 < face_start_.size(); ++f) {
        VectorArea a;
        for (uint32_t i = face_start_[f]; i < face_start_[f + 1]; ++i) a.add(verts_[i] - origin);
        sum += length(a.close());
    }
    return 0.5 * sum;
}

std::pair<double, double> Polytope::split_areas(const Plane& plane) const {
    if (empty()) return {0, 0};
    const DVec3 origin = verts_[0];
    thread_local std::vector<double> s;  // called for every candidate plane: no allocation per call
    s.resize(verts_.size());
    for (size_t i = 0; i < verts_.size(); ++i) s[i] = plane.distance(verts_[i]);
    double faces[2] = {0, 0};
    DVec3 caps[2];
    for (size_t f = 0; f + 1 < face_start_.size(); ++f) {
        const uint32_t b = face_start_[f], n = face_start_[f + 1] - b;
        for (int side = 0; side < 2; ++side) {
            VectorArea a;
            clip_stream(&verts_[b], n, &s[b], side == 0 ? 1.0 : -1.0, [&](const DVec3& p) { a.add(p - origin); });
            const DVec3 v = a.close();
            faces[side] += length(v);
            caps[side] = caps[side] + v;
        }
    }
    return {0.5 * (faces[0] + length(caps[0])), 0.5 * (faces[1] + length(caps[1]))};
}

std::pair<double, double> Polytope::extent(const DVec3& n) const {
    double lo = INFINITY, hi = -INFINITY;
    for (const DVec3& v : verts_) {
        const double d = dot(n, v);
        lo = std::min(lo, d), hi = std::max(hi, d);
    }
    return {lo, hi};
}

std::pair<Polytope, Polytope> Polytope::split(const Plane& plane) const {
    Polytope parts[2];
    if (empty()) return {};
    std::vector<double> s(verts_.size());
    double scale = 0;
    for (size_t i = 0; i < verts_.size(); ++i) {
        s[i] = plane.distance(verts_[i]);
        scale = std::max(scale, std::fabs(verts_[i].x) + std::fabs(verts_[i].y) + std::fabs(verts_[i].z));
    }
    std::vector<DVec3> cut, face;
    for (size_t f = 0; f + 1 < face_start_.size(); ++f) {
        const uint32_t b = face_start_[f], n = face_start_[f + 1] - b;
        for (uint32_t i = 0; i < n; ++i) {
            const uint32_t j = i + 1 == n ? 0 : i + 1;
            if (s[b + i] == 0) cut.push_back(verts_[b + i]);
            if ((s[b + i] < 0 && s[b + j] > 0) || (s[b + i] > 0 && s[b + j] < 0))
                cut.push_back(crossing(verts_[b + i], verts_[b + j], s[b + i], s[b + j]));
        }
        for (int side = 0; side < 2; ++side) {
            face.clear();
            clip_stream(&verts_[b], n, &s[b], side == 0 ? 1.0 : -1.0, [&](const DVec3& p) { face.push_back(p); });
            parts[side].add_face(face);
        }
    }
    const double tolerance = 1e-12 * std::max(scale, 1e-30);
    const DVec3 unit = plane.n * (1.0 / length(plane.n));
    parts[0].add_face(cap_polygon(cut, unit, tolerance));
    parts[1].add_face(cap_polygon(cut, unit * -1.0, tolerance));
    return {std::move(parts[0]), std::move(parts[1])};
}

}  // namespace raysift::bsp
