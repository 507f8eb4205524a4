// Eight triangles of a cell against one ray at once: a lane-parallel
// transcription of the watertight test of geometry/triangle.h (Woop, Benthin
// and Wald, JCGT 2013), the same IEEE operations in the same order (the
// project builds with -ffp-contract=off), the same double-precision
// recomputation of a lane whose edge function is zero, and the degenerate
// check on the lane that would win. The triangles stay where they are (one
// array of Triangle); their vertices are gathered by id. Without AVX2 the
// grids use the scalar loop, which gives the same hits.
#pragma once

#include <bit>
#include <cstdint>

#ifdef __AVX2__
#include <immintrin.h>
#endif

#include "raysift/core/ray.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

#ifdef __AVX2__
inline constexpr bool kCellLanes = true;
#else
inline constexpr bool kCellLanes = false;
#endif

/// Triangles per lane batch.
inline constexpr unsigned kCellLaneWidth = 8;
/// Cells with fewer references use the scalar loop: gathering costs more than it saves.
inline constexpr uint32_t kCellLanesMin = 3;

#ifdef __AVX2__
namespace cell_lanes_detail {

typedef float F8 __attribute__((vector_size(32)));
typedef int32_t I8 __attribute__((vector_size(32)));

static_assert(sizeof(Triangle) == 9 * sizeof(float), "Triangle must be nine packed floats");

/// Coordinate `axis` of vertex `vertex` of the triangles `idx` (in floats from the array's start).
inline F8 gather(const float* base, __m256i idx9, int vertex, int axis) {
    return F8(_mm256_i32gather_ps(base + 3 * vertex + axis, idx9, 4));
}

inline uint32_t bits(I8 m) {
    return uint32_t(_mm256_movemask_ps(__m256(m)));
}

}  // namespace cell_lanes_detail

/// Tests the n (1..8) triangles ids[0, n) with tmin <= t <= best.t. Closest
/// query: keeps the nearest (the last of equal ones, as the scalar loop in
/// id-list order does) in `best` and returns whether it changed. Any query
/// (kFirst): takes the first hitting lane in list order.
template <bool kFirst = false>
inline bool intersect_cell_lanes(const uint32_t* ids, unsigned n, const Triangle* tris, const WatertightRay& r,
                                 float tmin, Hit& best) {
    using namespace cell_lanes_detail;
    alignas(32) int32_t lane_ids[8];
    for (unsigned l = 0; l < 8; ++l) lane_ids[l] = int32_t(ids[l < n ? l : 0]);
    const __m256i id = _mm256_load_si256(reinterpret_cast<const __m256i*>(lane_ids));
    const __m256i idx9 = _mm256_mullo_epi32(id, _mm256_set1_epi32(9));
    const float* base = reinterpret_cast<const float*>(tris);
    const int kx = r.kx, ky = r.ky, kz = r.kz;
    const float ox = r.org[kx], oy = r.org[ky], oz = r.org[kz];
    const float sx = r.sx, sy = r.sy;
    // Vertex minus origin, then the shear, in the scalar test's order.
    const F8 az0 = gather(base, idx9, 0, kz) - oz, bz0 = gather(base, idx9, 1, kz) - oz,
             cz0 = gather(base, idx9, 2, kz) - oz;
    const F8 ax = (gather(base, idx9, 0, kx) - ox) - sx * az0, ay = (gather(base, idx9, 0, ky) - oy) - sy * az0;
    const F8 bx = (gather(base, idx9, 1, kx) - ox) - sx * bz0, by = (gather(base, idx9, 1, ky) - oy) - sy * bz0;
    const F8 cx = (gather(base, idx9, 2, kx) - ox) - sx * cz0, cy = (gather(base, idx9, 2, ky) - oy) - sy * cz0;
    F8 u = cx * by - cy * bx;
    F8 v = ax * cy - ay * cx;
    F8 w = bx * ay - by * ax;
    const I8 lane{0, 1, 2, 3, 4, 5, 6, 7};
    const I8 valid = lane < int32_t(n);
    if (uint32_t m = bits(valid & ((u == 0.0f) | (v == 0.0f) | (w == 0.0f)))) [[unlikely]] {
        // Exactly on an edge in float: the scalar test's double recomputation, lane by lane.
        for (; m; m &= m - 1) {
            const int l = std::countr_zero(m);
            u[l] = static_cast<float>(double(cx[l]) * double(by[l]) - double(cy[l]) * double(bx[l]));
            v[l] = static_cast<float>(double(ax[l]) * double(cy[l]) - double(ay[l]) * double(cx[l]));
            w[l] = static_cast<float>(double(bx[l]) * double(ay[l]) - double(by[l]) * double(ax[l]));
        }
    }
    const I8 neg = (u < 0.0f) | (v < 0.0f) | (w < 0.0f);
    const I8 pos = (u > 0.0f) | (v > 0.0f) | (w > 0.0f);
    const F8 det = u + v + w;
    I8 ok = valid & ~(neg & pos) & ~(det == 0.0f);
    if (bits(ok) == 0) return false;
    const float sz = r.sz;
    const F8 inv_det = 1.0f / det;
    const F8 t = (u * (sz * az0) + v * (sz * bz0) + w * (sz * cz0)) * inv_det;
    ok &= (t >= tmin) & (t <= best.t);
    for (uint32_t m = bits(ok); m;) {
        int pick = std::countr_zero(m);
        if constexpr (!kFirst)
            for (uint32_t rest = m & (m - 1); rest; rest &= rest - 1) {
                const int l = std::countr_zero(rest);
                if (t[l] <= t[pick]) pick = l;  // the later of equal ones, as the scalar loop
            }
        const Triangle& tri = tris[ids[pick]];
        if (!is_degenerate(tri.v0, tri.v1, tri.v2)) {
            best = {t[pick], ids[pick], v[pick] * inv_det[pick], w[pick] * inv_det[pick]};
            return true;
        }
        m &= ~(1u << pick);
    }
    return false;
}
#else
template <bool kFirst = false>
inline bool intersect_cell_lanes(const uint32_t*, unsigned, const Triangle*, const WatertightRay&, float, Hit&) {
    return false;
}
#endif

}  // namespace raysift
