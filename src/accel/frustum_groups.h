// The groups of frustum traversal, shared by the structures that trace a
// chunk of rays as one bounded group (the wide BVH and the kd-trees): a
// chunk's rays split by direction octant, and the interval bounds of a
// group's origins and reciprocal directions, as in Reshetov, Soupikov and
// Hurley, "Multi-Level Ray Tracing Algorithm" (SIGGRAPH 2005), with no
// assumption of corner rays: the bounds come from every ray, so rays with
// different origins (shadow rays from surface points) are bounded too.
//
// Interval arithmetic is exact enough to cull with: float subtraction and
// multiplication are monotone in each operand, so for a plane p the products
// (p - o) * r over the corners of [org_lo, org_hi] x [inv_lo, inv_hi] bound
// every ray's rounded distance (p - o_i) * r_i. An axis where some ray's
// reciprocal is not finite (a zero direction component) is left free: the
// bounds say nothing about it, which is conservative.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>

#include "raysift/accel/accel.h"
#include "raysift/core/counters.h"
#include "raysift/core/ray.h"

namespace raysift {

/// The octant of a direction: bit a set where dir[a] has its sign bit set
/// (-0 included, as 1/-0 = -inf, which is how traversal picks near planes).
inline int direction_octant(const Vec3& d) {
    return int(std::signbit(d.x)) | int(std::signbit(d.y)) << 1 | int(std::signbit(d.z)) << 2;
}

/// Interval bounds over a group of rays of one octant.
struct RayInterval {
    float org_lo[3] = {INFINITY, INFINITY, INFINITY}, org_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    float inv_lo[3] = {INFINITY, INFINITY, INFINITY}, inv_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    float tmin_lo = INFINITY;
    uint32_t free_axes = 0;  ///< bit a: some ray's 1/dir[a] is not finite, so axis a is not bounded

    void add(const Ray& r) {
        tmin_lo = std::min(tmin_lo, r.tmin);
        for (int a = 0; a < 3; ++a) {
            const float inv = 1.0f / r.dir[a];
            if (!std::isfinite(inv)) free_axes |= 1u << a;
            org_lo[a] = std::min(org_lo[a], r.org[a]), org_hi[a] = std::max(org_hi[a], r.org[a]);
            inv_lo[a] = std::min(inv_lo[a], inv), inv_hi[a] = std::max(inv_hi[a], inv);
        }
    }
    /// The lowest and highest distance (plane - o) * r over the group on axis a (not a free axis).
    void distance_range(int a, float plane, float& lo, float& hi) const {
        const float d0 = plane - org_hi[a], d1 = plane - org_lo[a];
        const float p[4] = {d0 * inv_lo[a], d0 * inv_hi[a], d1 * inv_lo[a], d1 * inv_hi[a]};
        lo = std::min(std::min(p[0], p[1]), std::min(p[2], p[3]));
        hi = std::max(std::max(p[0], p[1]), std::max(p[2], p[3]));
    }
};

/// Calls trace(rays, hits, counters) once per direction octant of the chunk
/// with that octant's traceable rays, in their order: the chunk itself when
/// all its rays are traceable and share one octant, contiguous copies
/// otherwise (hits and counters copied back). Untraceable rays get
/// Hit::miss(). `counters` is null or one per ray.
template <class Trace>
void for_each_octant_group(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters,
                           Trace&& trace) {
    const size_t n = rays.size();
    if (n == 0) return;
    bool uniform = true;
    const int first = n ? direction_octant(rays[0].dir) : 0;
    for (const Ray& r : rays) uniform &= is_traceable(r) && direction_octant(r.dir) == first;
    if (uniform) {
        std::fill(hits.begin(), hits.end(), Hit::miss());
        trace(rays, hits, counters);
        return;
    }
    Ray group_rays[Accel::kChunk];
    Hit group_hits[Accel::kChunk];
    TraversalCounters group_counters[Accel::kChunk];
    uint16_t index[Accel::kChunk];
    for (int oct = 0; oct < 8; ++oct) {
        size_t m = 0;
        for (size_t i = 0; i < n; ++i) {
            if (!is_traceable(rays[i]) || direction_octant(rays[i].dir) != oct) continue;
            index[m] = uint16_t(i);
            group_rays[m] = rays[i];
            group_hits[m] = Hit::miss();
            if (counters) group_counters[m] = counters[i];
            ++m;
        }
        if (!m) continue;
        trace(std::span<const Ray>(group_rays, m), std::span<Hit>(group_hits, m), counters ? group_counters : nullptr);
        for (size_t k = 0; k < m; ++k) {
            hits[index[k]] = group_hits[k];
            if (counters) counters[index[k]] = group_counters[k];
        }
    }
    for (size_t i = 0; i < n; ++i)
        if (!is_traceable(rays[i])) hits[i] = Hit::miss();
}

}  // namespace raysift
