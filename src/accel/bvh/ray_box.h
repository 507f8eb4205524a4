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

#include <immintrin.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>

#include "accel/bvh/binary_bvh.h"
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

/// The per-ray part of the slab test. The origin and tmin, and 1/dir and
/// tmax, lie as the ray record's halves do, so each pair is one vector.
struct BoxRay {
    alignas(16) Vec3 org;
    float tmin;
    Vec3 inv_dir;
    float tmax;
    int near_hi[3];  ///< 1 where the near plane of that axis is the box's hi side

    explicit BoxRay(const Ray& r) : BoxRay(r, reciprocal_dir(r)) {}
    /// From 1/dir in the x, y, z lanes of `inv` (reciprocal_dir).
    BoxRay(const Ray& r, __m128 inv) {
        const __m128 tmax_lanes =
            _mm_shuffle_ps(inv, _mm_loadu_ps(&r.dir.x), _MM_SHUFFLE(3, 3, 2, 2));  // iz iz tmax tmax
        _mm_store_ps(&org.x, _mm_loadu_ps(&r.org.x));
        _mm_store_ps(&inv_dir.x, _mm_shuffle_ps(inv, tmax_lanes, _MM_SHUFFLE(2, 0, 1, 0)));
        // The sign bits: +-inf for a zero component, with its sign.
        const __m128i negative = _mm_srli_epi32(_mm_castps_si128(inv), 31);
        near_hi[0] = _mm_cvtsi128_si32(negative);
        near_hi[1] = _mm_extract_epi16(negative, 2);
        near_hi[2] = _mm_extract_epi16(negative, 4);
    }

    /// 1/dir in the x, y, z lanes (1 in the fourth): one division for the
    /// three, the same IEEE quotients as three scalar ones.
    static __m128 reciprocal_dir(const Ray& r) {
        return _mm_div_ps(_mm_set1_ps(1.0f), _mm_setr_ps(r.dir.x, r.dir.y, r.dir.z, 1.0f));
    }
};
static_assert(offsetof(BoxRay, tmin) == 12 && offsetof(BoxRay, inv_dir) == 16 && offsetof(BoxRay, tmax) == 28,
              "BoxRay's halves are vectors");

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

/// Front-to-back descent of a binary BVH for one ray: the node at hand and a
/// stack of the farther children still to visit, with their entry distances.
struct Bvh2Walk {
    /// Deeper than any tree the builders make (they split at the median beyond depth 48).
    static constexpr int kStackSize = 128;
    struct Entry {
        uint32_t node;
        float tnear;
    };
    uint32_t cur = 0;  ///< the node to visit next (the root first)
    int sp = 0;
    Entry stack[kStackSize];

    /// At the inner node `node`: moves to the nearer child the ray enters
    /// before `tmax`, pushing the other when it enters both. False when it
    /// enters neither.
    bool descend(const Bvh2Node* nodes, const Bvh2Node& node, const BoxRay& r, float tmax) {
        const Bvh2Node& left = nodes[node.index];
        const Bvh2Node& right = nodes[node.index + 1];
        float tl, tr;
        const bool hl = intersect_box(r, left.lo, left.hi, tmax, tl);
        const bool hr = intersect_box(r, right.lo, right.hi, tmax, tr);
        if (hl && hr) {
            const bool left_first = tl <= tr;
            cur = left_first ? node.index : node.index + 1;
            stack[sp++] = {left_first ? node.index + 1 : node.index, left_first ? tr : tl};
            return true;
        }
        if (!hl && !hr) return false;
        cur = hl ? node.index : node.index + 1;
        return true;
    }
    /// Moves to the next subtree that may still hold a hit nearer than
    /// `tmax`; false when none is left.
    bool pop(float tmax) {
        while (sp > 0 && stack[sp - 1].tnear > tmax) --sp;
        if (sp == 0) return false;
        cur = stack[--sp].node;
        return true;
    }
};

}  // namespace raysift::bvh
