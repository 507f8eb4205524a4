// Splitting a triangle reference at an axis plane, conservatively: the part
// of the triangle on each side gets the box of its vertices there and of its
// edges' crossings of the plane (computed in double, rounded outwards),
// intersected with the reference's own box. So a part's box always contains
// the true part of the triangle, and the two parts cover all of it. Shared by
// the spatial split builder (Stich et al. 2009) and the pre-splitting of
// large triangles before a binned build (presplit.h).
#pragma once

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <utility>

#include "raysift/core/bbox.h"
#include "raysift/geometry/triangle.h"

namespace raysift::bvh {

/// The next float above f (f itself for +inf and NaN); inline, as libm's nextafterf is a call.
inline float next_up(float f) {
    if (!(f < std::numeric_limits<float>::infinity())) return f;
    if (f == 0.0f) return std::numeric_limits<float>::denorm_min();
    const auto bits = std::bit_cast<uint32_t>(f);
    return std::bit_cast<float>(f > 0 ? bits + 1 : bits - 1);
}
inline float next_down(float f) {
    return -next_up(-f);
}

/// Extends b by a box that surely contains the double point p (one float ulp
/// each way), lying exactly on the plane along `plane_axis`.
inline void extend_rounded(BBox& b, int plane_axis, const double p[3], float plane) {
    Vec3 lo, hi;
    for (int a = 0; a < 3; ++a) {
        if (a == plane_axis) {
            lo[a] = hi[a] = plane;
            continue;
        }
        const float f = float(p[a]);
        lo[a] = next_down(f);
        hi[a] = next_up(f);
    }
    b.extend(BBox{lo, hi});
}

/// Splits a reference at the plane x[axis] = plane: the boxes of the parts of
/// its triangle on either side, each within the reference's box (either may
/// come out empty when the part on that side lies outside the box).
inline std::pair<BBox, BBox> split_reference(const Triangle& t, const BBox& box, int axis, float plane) {
    const Vec3* v[3] = {&t.v0, &t.v1, &t.v2};
    BBox left, right;
    for (int i = 0; i < 3; ++i) {
        const Vec3& a = *v[i];
        const Vec3& b = *v[(i + 1) % 3];
        if (a[axis] <= plane) left.extend(a);
        if (a[axis] >= plane) right.extend(a);
        if ((a[axis] < plane && b[axis] > plane) || (a[axis] > plane && b[axis] < plane)) {
            const double s = (double(plane) - a[axis]) / (double(b[axis]) - a[axis]);
            const double p[3] = {a.x + (double(b.x) - a.x) * s, a.y + (double(b.y) - a.y) * s,
                                 a.z + (double(b.z) - a.z) * s};
            extend_rounded(left, axis, p, plane);
            extend_rounded(right, axis, p, plane);
        }
    }
    left.hi[axis] = std::min(left.hi[axis], plane);
    right.lo[axis] = std::max(right.lo[axis], plane);
    return {intersection(left, box), intersection(right, box)};
}

}  // namespace raysift::bvh
