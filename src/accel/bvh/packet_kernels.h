// The leaf kernel of packet traversal: each triangle of a leaf against the K
// rays of a packet that share the watertight test's axis permutation, through
// the one lane kernel of geometry/triangle_lanes.h ("one triangle, K rays"
// loader, packet epilog). The vertices are loaded and broadcast once for the
// whole packet; each lane performs the single-ray test's operations, and the
// tie rule is a total order, so each lane finds the hit single-ray traversal
// finds in that leaf, bit for bit. O(triangles) per leaf.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "accel/bvh/wide_bvh.h"
#include "geometry/triangle_lanes.h"

namespace raysift::bvh::detail {

#if defined(__AVX2__)

/// The lanes of `lanes` (all in r.lanes) against the blocks of a leaf; a
/// lane whose hit precedes its best in `best` takes it.
template <int N, int K, Query kQuery>
RAYSIFT_LANE_INLINE void intersect_leaf_blocks(const WideBvh<N>& bvh, ChildRef leaf, const PacketLaneRays<K>& r,
                                               simd::F<K> tmin, uint32_t lanes, PacketHits<K>& best) {
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block()];
    const TriangleBlock* end = blk + leaf.block_count();
    for (; blk < end && lanes; ++blk)
        for (int i = 0; i < TriangleBlock::kWidth && lanes; ++i) {
            if (blk->prim[i] == kInvalidPrim) continue;
            const uint32_t took = intersect_triangle_packet<K, kQuery>(*blk, i, r, tmin, lanes, best);
            if constexpr (kQuery == Query::any) lanes &= ~took;
        }
}

/// The lanes of `lanes` against a leaf, their best hits so far as records:
/// hits[l], with tmax[l] its distance. Returns the lanes whose hit changed.
/// Any-hit lanes stop at their first.
template <int N, int K, Query kQuery>
inline uint32_t intersect_leaf_lanes(const WideBvh<N>& bvh, ChildRef leaf, const PacketLaneRays<K>& r,
                                     const float* tmin, float* tmax, Hit* hits, uint32_t lanes) {
    PacketHits<K> best;
    best.t = simd::load<K>(tmax);
    best.u = best.v = simd::F<K>{};
    best.prim = simd::U<K>{} + kInvalidPrim;
    for (uint32_t m = lanes; m; m &= m - 1) best.prim[std::countr_zero(m)] = hits[std::countr_zero(m)].prim;
    intersect_leaf_blocks<N, K, kQuery>(bvh, leaf, r, simd::load<K>(tmin), lanes, best);
    for (uint32_t m = best.found; m; m &= m - 1) {
        const int l = std::countr_zero(m);
        tmax[l] = best.t[l];
        hits[l] = {best.t[l], best.prim[l], best.u[l], best.v[l]};
    }
    return best.found;
}

/// The same with the best hits as lane arrays (t = tmax, prim, u, v), read
/// and written as whole vectors.
template <int N, int K, Query kQuery>
inline uint32_t intersect_leaf_lanes(const WideBvh<N>& bvh, ChildRef leaf, const PacketLaneRays<K>& r,
                                     const float* tmin, float* tmax, uint32_t* prim, float* u, float* v,
                                     uint32_t lanes) {
    PacketHits<K> best;
    best.t = simd::load<K>(tmax);
    best.u = simd::load<K>(u);
    best.v = simd::load<K>(v);
    std::memcpy(&best.prim, prim, sizeof(best.prim));
    intersect_leaf_blocks<N, K, kQuery>(bvh, leaf, r, simd::load<K>(tmin), lanes, best);
    if (best.found) {
        simd::store<K>(tmax, best.t), simd::store<K>(u, best.u), simd::store<K>(v, best.v);
        std::memcpy(prim, &best.prim, sizeof(best.prim));
    }
    return best.found;
}

#endif  // __AVX2__

}  // namespace raysift::bvh::detail
