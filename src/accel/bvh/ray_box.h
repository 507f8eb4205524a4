// The robust ray/box slab test of Ize, "Robust BVH Ray Traversal" (JCGT 2(2),
// 2013), for one ray against one box: no box a ray really crosses is missed
// to rounding.
//
// Per axis the near and far planes are chosen once per ray from the sign of
// 1/dir (a zero component gives 1/dir = +-inf). The far distance of the box
// is widened by 2 gamma(3) of its magnitude, which bounds the rounding of the
// three operations (subtraction, product, reciprocal) behind each distance.
// A ray lying in a slab's plane (dir = 0 and org on the plane) yields 0 * inf
// = NaN; the max/min below are written so that a NaN operand is ignored,
// which leaves the closed slab unconstrained, as it should be.
#pragma once

#include <cmath>
#include <limits>

#include "raysift/core/ray.h"

namespace raysift::bvh {

/// gamma(n) = n eps / (1 - n eps) for float, Higham's bound on n roundings.
constexpr float gamma_bound(int n) {
    constexpr float eps = std::numeric_limits<float>::epsilon() * 0.5f;
    return (n * eps) / (1 - n * eps);
}
/// The relative widening of a box's far distance.
inline constexpr float kFarWidening = 2.0f * gamma_bound(3);

/// max(a, b) that returns b when a is NaN (maxss semantics); b must not be NaN.
inline float max_ignoring_nan(float a, float b) {
    return a > b ? a : b;
}
/// min(a, b) that returns b when a is NaN (minss semantics); b must not be NaN.
inline float min_ignoring_nan(float a, float b) {
    return a < b ? a : b;
}
/// The widened far distance: t + |t| * kFarWidening (also right for t < 0).
inline float widen_far(float t) {
    return t + std::fabs(t) * kFarWidening;
}

/// The per-ray part of the slab test.
struct BoxRay {
    Vec3 org, inv_dir;
    int near_hi[3];  ///< 1 where the near plane of that axis is the box's hi side
    float tmin, tmax;

    explicit BoxRay(const Ray& r) : org(r.org), tmin(r.tmin), tmax(r.tmax) {
        for (int a = 0; a < 3; ++a) {
            inv_dir[a] = 1.0f / r.dir[a];  // +-inf for a zero component, with the sign of the zero
            near_hi[a] = std::signbit(inv_dir[a]) ? 1 : 0;
        }
    }
};

/// Entry and exit distances of the ray in the box [lo, hi], clipped to [tmin, tmax]; a hit when tnear <= tfar.
inline bool intersect_box(const BoxRay& r, const Vec3& lo, const Vec3& hi, float tmax, float& tnear) {
    float tn = r.tmin, tf = tmax;
    for (int a = 0; a < 3; ++a) {
        const float near_plane = r.near_hi[a] ? hi[a] : lo[a];
        const float far_plane = r.near_hi[a] ? lo[a] : hi[a];
        tn = max_ignoring_nan((near_plane - r.org[a]) * r.inv_dir[a], tn);
        tf = min_ignoring_nan((far_plane - r.org[a]) * r.inv_dir[a], tf);
    }
    tnear = tn;
    return tn <= widen_far(tf);
}

}  // namespace raysift::bvh
