// The agreement of a coherent trace mode (packets, frustum groups) with
// single-ray traversal of the same structure, shared by the packet and
// frustum tests: closest hits the same in every bit, or another triangle
// the watertight test hits at exactly that t with its own (u, v); occlusion
// the same answer, every reported hit a real one in the ray's window.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "geometry/watertight.h"
#include "raysift/accel/accel.h"
#include "raysift/geometry/scene.h"

namespace raysift::test {

inline std::vector<Hit> trace_in_mode(const Accel& accel, Query q, std::span<const Ray> rays, TraceMode mode) {
    std::vector<Hit> hits(rays.size());
    accel.trace(q, rays, hits, {}, mode);
    return hits;
}

/// The exact watertight hit of one scene triangle: the values a structure must report for it.
inline bool exact_hit(const Scene& s, const Ray& ray, uint32_t prim, TriangleHit& out) {
    const Triangle tri = s.triangle(prim);
    return intersect_triangle(WatertightRay(ray), tri.v0, tri.v1, tri.v2, ray.tmin, ray.tmax, out);
}

/// Compares `other` with the single-ray hits, reporting (up to five) rays
/// that break the rule above as failures; returns how many rays were exact
/// ties (another triangle at the same t), which the caller may bound.
inline size_t expect_single_ray_hits(const Scene& s, Query q, std::span<const Ray> rays, std::span<const Hit> single,
                                     std::span<const Hit> other, const std::string& where) {
    size_t differ = 0, ties = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        const Hit &a = single[i], &b = other[i];
        TriangleHit th{};
        bool ok;
        if (q == Query::closest) {
            if (std::memcmp(&a, &b, sizeof(Hit)) == 0) continue;
            ok = a.is_hit() && b.is_hit() && std::memcmp(&a.t, &b.t, sizeof(float)) == 0 &&
                 exact_hit(s, rays[i], b.prim, th) && th.t == b.t && th.u == b.u && th.v == b.v;
            ties += ok;
        } else {
            ok = a.is_hit() == b.is_hit() && (!b.is_hit() || (exact_hit(s, rays[i], b.prim, th) && th.t == b.t));
        }
        if (!ok && differ++ < 5)
            ADD_FAILURE() << where << ": ray " << i << " single (" << a.t << ", " << a.prim << ") other (" << b.t
                          << ", " << b.prim << ")";
    }
    EXPECT_EQ(differ, 0u) << where;
    return ties;
}

}  // namespace raysift::test
