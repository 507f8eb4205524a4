// Triangle/box overlap by the separating axis theorem, after Akenine-Möller,
// "Fast 3D Triangle-Box Overlap Testing", JGT 6(1), 2001: a triangle and an
// axis-aligned box are disjoint exactly when one of 13 axes separates them
// (the 3 box normals, the triangle normal, and the 9 cross products of box
// and triangle edges). O(1) per pair.
//
// Robust by construction rather than by luck: the test runs in double on
// the float vertices (so its own rounding is far below a float ulp), the
// box is enlarged by a caller-chosen margin, and an axis separates only
// when the projections are strictly apart. A triangle that touches a face
// shared by two cells is therefore in both cells. Zero-area triangles are
// kept wherever their box reaches (they are never hit, so over-inclusion
// costs only a test).
#pragma once

#include <algorithm>
#include <cmath>

#include "raysift/core/vec.h"

namespace raysift {

/// A double-precision point or extent, only for exact-enough predicates.
struct DVec3 {
    double x = 0, y = 0, z = 0;
};

/// Whether the triangle (a, b, c) meets the box centre +- half (half already enlarged by any margin).
inline bool triangle_overlaps_box(const Vec3& a, const Vec3& b, const Vec3& c, const DVec3& centre, const DVec3& half) {
    const DVec3 v0{a.x - centre.x, a.y - centre.y, a.z - centre.z};
    const DVec3 v1{b.x - centre.x, b.y - centre.y, b.z - centre.z};
    const DVec3 v2{c.x - centre.x, c.y - centre.y, c.z - centre.z};
    // The 3 box normals: the triangle's bounds against the box.
    if (std::min({v0.x, v1.x, v2.x}) > half.x || std::max({v0.x, v1.x, v2.x}) < -half.x) return false;
    if (std::min({v0.y, v1.y, v2.y}) > half.y || std::max({v0.y, v1.y, v2.y}) < -half.y) return false;
    if (std::min({v0.z, v1.z, v2.z}) > half.z || std::max({v0.z, v1.z, v2.z}) < -half.z) return false;

    const DVec3 e0{v1.x - v0.x, v1.y - v0.y, v1.z - v0.z};
    const DVec3 e1{v2.x - v1.x, v2.y - v1.y, v2.z - v1.z};
    const DVec3 e2{v0.x - v2.x, v0.y - v2.y, v0.z - v2.z};
    // The 9 edge axes (box axis x edge). Each projection of the triangle is
    // the interval of its 3 vertices (two of them coincide for the edge's own ends).
    auto separated = [&](double ax, double ay, double az) {
        const double p0 = ax * v0.x + ay * v0.y + az * v0.z;
        const double p1 = ax * v1.x + ay * v1.y + az * v1.z;
        const double p2 = ax * v2.x + ay * v2.y + az * v2.z;
        const double r = half.x * std::fabs(ax) + half.y * std::fabs(ay) + half.z * std::fabs(az);
        return std::min({p0, p1, p2}) > r || std::max({p0, p1, p2}) < -r;
    };
    for (const DVec3& e : {e0, e1, e2}) {
        if (separated(0, -e.z, e.y)) return false;  // x cross e
        if (separated(e.z, 0, -e.x)) return false;  // y cross e
        if (separated(-e.y, e.x, 0)) return false;  // z cross e
    }
    // The triangle's plane against the box.
    const DVec3 n{e0.y * e1.z - e0.z * e1.y, e0.z * e1.x - e0.x * e1.z, e0.x * e1.y - e0.y * e1.x};
    const double d = n.x * v0.x + n.y * v0.y + n.z * v0.z;
    const double r = half.x * std::fabs(n.x) + half.y * std::fabs(n.y) + half.z * std::fabs(n.z);
    return std::fabs(d) <= r;
}

/// The same test for one triangle against many boxes of one size (the cells
/// of a grid): the 13 axes, the triangle's projection on each and the box's
/// radius are computed once, so each box costs 13 dot products with its centre.
class TriangleBoxTester {
public:
    TriangleBoxTester(const Vec3& a, const Vec3& b, const Vec3& c, const DVec3& half) {
        const DVec3 v[3] = {{a.x, a.y, a.z}, {b.x, b.y, b.z}, {c.x, c.y, c.z}};
        const DVec3 e[3] = {sub(v[1], v[0]), sub(v[2], v[1]), sub(v[0], v[2])};
        int n = 0;
        for (const DVec3& ed : e) {
            axes_[n++] = {0, -ed.z, ed.y};
            axes_[n++] = {ed.z, 0, -ed.x};
            axes_[n++] = {-ed.y, ed.x, 0};
        }
        axes_[n++] = {e[0].y * e[1].z - e[0].z * e[1].y, e[0].z * e[1].x - e[0].x * e[1].z,
                      e[0].x * e[1].y - e[0].y * e[1].x};
        for (int i = 0; i < kAxes; ++i) {
            const DVec3& ax = axes_[i];
            double lo = dot(ax, v[0]), hi = lo;
            for (int k = 1; k < 3; ++k) {
                const double p = dot(ax, v[k]);
                lo = std::min(lo, p);
                hi = std::max(hi, p);
            }
            lo_[i] = lo;
            hi_[i] = hi;
            radius_[i] = half.x * std::fabs(ax.x) + half.y * std::fabs(ax.y) + half.z * std::fabs(ax.z);
        }
    }

    /// Whether the triangle meets the box of this tester's half size around centre.
    /// (The box normals are the caller's: it only asks for boxes the triangle's bounds reach.)
    bool overlaps(const DVec3& centre) const {
        for (int i = 0; i < kAxes; ++i) {
            const double c = dot(axes_[i], centre);
            if (lo_[i] - c > radius_[i] || hi_[i] - c < -radius_[i]) return false;
        }
        return true;
    }

private:
    static constexpr int kAxes = 10;  // 9 edge axes and the normal
    static DVec3 sub(const DVec3& a, const DVec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
    static double dot(const DVec3& a, const DVec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
    DVec3 axes_[kAxes];
    double lo_[kAxes], hi_[kAxes], radius_[kAxes];
};

}  // namespace raysift
