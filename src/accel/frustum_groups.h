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

#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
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

/// direction_octant(r.dir), or 8 where the ray is not traceable: is_traceable's
/// tests without branches (a chunk's rays are sorted by it). With AVX, the
/// 32-byte ray (org, tmin, dir, tmax) as one 8-lane vector.
inline int octant_or_untraceable(const Ray& r) {
#if defined(__AVX2__)
    static_assert(sizeof(Ray) == 8 * sizeof(float) && offsetof(Ray, dir) == 4 * sizeof(float));
    const __m256 v = _mm256_loadu_ps(&r.org.x);
    const float big = std::numeric_limits<float>::max();
    // Lanes 0-6 finite, tmax (lane 7) not NaN: |lane| <= limit is false for NaN.
    const __m256 limit = _mm256_setr_ps(big, big, big, big, big, big, big, INFINITY);
    const __m256 magnitude = _mm256_andnot_ps(_mm256_set1_ps(-0.0f), v);
    const int finite = _mm256_movemask_ps(_mm256_cmp_ps(magnitude, limit, _CMP_LE_OQ));
    const int nonzero_dir = (_mm256_movemask_ps(_mm256_cmp_ps(v, _mm256_setzero_ps(), _CMP_NEQ_OQ)) >> 4) & 7;
    const bool ok = (finite == 0xFF) & (nonzero_dir != 0) & (r.tmin <= r.tmax);
    return ok ? (_mm256_movemask_ps(v) >> 4) & 7 : 8;  // the sign bits of dir
#else
    const auto finite = [](float f) { return std::fabs(f) <= std::numeric_limits<float>::max(); };  // not inf, not NaN
    const bool ok = finite(r.org.x) & finite(r.org.y) & finite(r.org.z) & finite(r.dir.x) & finite(r.dir.y) &
                    finite(r.dir.z) & ((r.dir.x != 0.0f) | (r.dir.y != 0.0f) | (r.dir.z != 0.0f)) & finite(r.tmin) &
                    !std::isnan(r.tmax) & (r.tmin <= r.tmax);
    return ok ? direction_octant(r.dir) : 8;
#endif
}

/// Interval bounds over a group of rays of one octant: add() the rays (or
/// merge() other groups), then finish() before asking for distances.
struct RayInterval {
    float org_lo[3] = {INFINITY, INFINITY, INFINITY}, org_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    float dir_lo[3] = {INFINITY, INFINITY, INFINITY}, dir_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    float inv_lo[3], inv_hi[3];  ///< made by finish()
    float tmin_lo = INFINITY;
    uint32_t free_axes = 0;  ///< bit a: some ray's 1/dir[a] is not finite, so axis a is not bounded

    void add(const Ray& r) {
        tmin_lo = std::min(tmin_lo, r.tmin);
        for (int a = 0; a < 3; ++a) {
            org_lo[a] = std::min(org_lo[a], r.org[a]), org_hi[a] = std::max(org_hi[a], r.org[a]);
            dir_lo[a] = std::min(dir_lo[a], r.dir[a]), dir_hi[a] = std::max(dir_hi[a], r.dir[a]);
        }
    }
    /// Widens the bounds to hold another group's.
    void merge(const RayInterval& o) {
        tmin_lo = std::min(tmin_lo, o.tmin_lo);
        for (int a = 0; a < 3; ++a) {
            org_lo[a] = std::min(org_lo[a], o.org_lo[a]), org_hi[a] = std::max(org_hi[a], o.org_hi[a]);
            dir_lo[a] = std::min(dir_lo[a], o.dir_lo[a]), dir_hi[a] = std::max(dir_hi[a], o.dir_hi[a]);
        }
    }
    /// The reciprocal bounds: one octant's directions have one sign per axis,
    /// where rounded division is monotone, so 1/dir_hi and 1/dir_lo bound
    /// every 1/dir; a zero (or tiny) component leaves its axis free.
    void finish() {
        free_axes = 0;
        for (int a = 0; a < 3; ++a) {
            inv_lo[a] = 1.0f / dir_hi[a];
            inv_hi[a] = 1.0f / dir_lo[a];
            const bool zero = dir_lo[a] == 0.0f || dir_hi[a] == 0.0f;  // +0 and -0 alike
            if (zero || !std::isfinite(inv_lo[a]) || !std::isfinite(inv_hi[a])) free_axes |= 1u << a;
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
    std::fill(hits.begin(), hits.end(), Hit::miss());
    // Each ray's octant (8: untraceable), counted, then the rays sorted by it.
    uint8_t octant[Accel::kChunk];
    uint8_t all_and = 0xFF, all_or = 0;  // equal where every ray has the same octant
    for (size_t i = 0; i < n; ++i) {
        octant[i] = uint8_t(octant_or_untraceable(rays[i]));
        all_and &= octant[i], all_or |= octant[i];
    }
    if (all_and == all_or && all_or < 8) {
        trace(rays, hits, counters);
        return;
    }
    uint16_t start[10] = {};
    for (size_t i = 0; i < n; ++i) ++start[octant[i] + 1];
    for (int o = 0; o < 9; ++o) start[o + 1] = uint16_t(start[o + 1] + start[o]);
    Ray group_rays[Accel::kChunk];
    Hit group_hits[Accel::kChunk];
    TraversalCounters group_counters[Accel::kChunk];
    uint16_t index[Accel::kChunk];
    uint16_t next[8];
    std::copy(start, start + 8, next);
    for (size_t i = 0; i < n; ++i) {
        if (octant[i] == 8) continue;
        const uint16_t k = next[octant[i]]++;
        index[k] = uint16_t(i);
        group_rays[k] = rays[i];
        group_hits[k] = Hit::miss();
        if (counters) group_counters[k] = counters[i];
    }
    for (int o = 0; o < 8; ++o) {
        const size_t lo = start[o], m = size_t(start[o + 1] - start[o]);
        if (m == 0) continue;
        trace(std::span<const Ray>(group_rays + lo, m), std::span<Hit>(group_hits + lo, m),
              counters ? group_counters + lo : nullptr);
    }
    for (size_t k = 0; k < start[8]; ++k) {
        hits[index[k]] = group_hits[k];
        if (counters) counters[index[k]] = group_counters[k];
    }
}

}  // namespace raysift
