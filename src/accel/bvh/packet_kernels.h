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

#include "accel/bvh/wide_bvh.h"
#include "geometry/triangle_lanes.h"

namespace raysift::bvh::detail {

#if defined(__AVX2__)

/// The lanes of `lanes` (all in r.lanes) against the blocks of a leaf. A lane
/// whose hit precedes its best so far (hits[l], with tmax[l] its distance)
/// takes it. Returns the lanes whose hit changed. Any-hit lanes stop at their first.
template <int N, int K, Query kQuery>
inline uint32_t intersect_leaf_lanes(const WideBvh<N>& bvh, ChildRef leaf, const PacketLaneRays<K>& r,
                                     const float* tmin, float* tmax, Hit* hits, uint32_t lanes) {
    PacketHits<K> best;
    best.t = simd::load<K>(tmax);
    best.u = best.v = simd::F<K>{};
    best.prim = simd::U<K>{} + kInvalidPrim;
    for (uint32_t m = lanes; m; m &= m - 1) best.prim[std::countr_zero(m)] = hits[std::countr_zero(m)].prim;
    const simd::F<K> tmin_v = simd::load<K>(tmin);
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block()];
    const TriangleBlock* end = blk + leaf.block_count();
    for (; blk < end && lanes; ++blk)
        for (int i = 0; i < TriangleBlock::kWidth && lanes; ++i) {
            if (blk->prim[i] == kInvalidPrim) continue;
            const uint32_t took = intersect_triangle_packet<K, kQuery>(*blk, i, r, tmin_v, lanes, best);
            if constexpr (kQuery == Query::any) lanes &= ~took;
        }
    for (uint32_t m = best.found; m; m &= m - 1) {
        const int l = std::countr_zero(m);
        tmax[l] = best.t[l];
        hits[l] = {best.t[l], best.prim[l], best.u[l], best.v[l]};
    }
    return best.found;
}

#endif  // __AVX2__

}  // namespace raysift::bvh::detail
