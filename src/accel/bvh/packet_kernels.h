// The leaf kernel of packet traversal: one triangle at a time against K rays
// of a packet that share the watertight test's axis permutation (Woop,
// Benthin, Wald, "Watertight Ray/Triangle Intersection", JCGT 2013). Per ray
// lane it performs exactly the operations of the single-ray lane kernel
// (wide_kernels.h: intersect_lanes), in the same order, with the same
// double-precision recomputation of a lane whose edge function is zero, and
// it groups the triangles as the single-ray path does (two blocks at a time
// in bvh8, one in bvh4), taking within a group the lowest triangle among
// equal distances. So each lane finds the hit single-ray traversal finds in
// that leaf, bit for bit, while the triangle's vertices are loaded and
// broadcast once for the whole packet. O(triangles) per leaf.
#pragma once

#include <immintrin.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>

#include "raysift/accel/bvh/wide_bvh.h"
#include "wide_kernels.h"

namespace raysift::bvh::detail {

#if defined(__AVX2__)

/// K float / int32 lanes as GCC vectors: the operators compile to exactly the
/// IEEE operations written (the project builds with -ffp-contract=off).
/// (Concrete typedefs: GCC ignores vector_size on an alias template.)
template <int K>
struct LaneTypes;
template <>
struct LaneTypes<8> {
    typedef float F __attribute__((vector_size(32)));
    typedef int32_t I __attribute__((vector_size(32)));
};
template <>
struct LaneTypes<16> {
    typedef float F __attribute__((vector_size(64)));
    typedef int32_t I __attribute__((vector_size(64)));
};
template <int K>
using FloatLanes = typename LaneTypes<K>::F;
template <int K>
using IntLanes = typename LaneTypes<K>::I;

template <int K>
inline FloatLanes<K> load_lanes(const float* p) {
    FloatLanes<K> v;
    std::memcpy(&v, p, sizeof(v));
    return v;
}
template <int K>
inline void store_lanes(float* p, FloatLanes<K> v) {
    std::memcpy(p, &v, sizeof(v));
}

/// The lanes whose mask element is set (all ones), as bits.
template <int K>
inline uint32_t lane_bits(IntLanes<K> m) {
#if defined(__AVX512F__)
    if constexpr (K == 16) return _mm512_cmplt_epi32_mask(__m512i(m), _mm512_setzero_si512());
#endif
    if constexpr (K == 8) return uint32_t(_mm256_movemask_ps(__m256(m)));
    return 0;
}

/// The mask vector with the lanes of `bits` set.
template <int K>
inline IntLanes<K> lane_mask(uint32_t bits) {
    IntLanes<K> m;
    for (int l = 0; l < K; ++l) m[l] = (bits >> l) & 1 ? -1 : 0;
    return m;
}

template <int K>
inline FloatLanes<K> select(IntLanes<K> m, FloatLanes<K> a, FloatLanes<K> b) {
    return FloatLanes<K>((IntLanes<K>(a) & m) | (IntLanes<K>(b) & ~m));
}

/// The watertight rays of the lanes that share one axis permutation (kx, ky,
/// kz): their sheared origins and shear factors, as lanes.
template <int K>
struct PacketTriangleRays {
    alignas(64) float org[3][K];  ///< origin in the permuted axes kx, ky, kz
    alignas(64) float sx[K], sy[K], sz[K];
    int kx = 0, ky = 1, kz = 2;
    uint32_t lanes = 0;  ///< the lanes with this permutation

    /// Takes the permutation of the first of `candidates` (WatertightRay's:
    /// kz the axis of largest |dir|, kx and ky swapped where dir[kz] < 0), and
    /// every lane of them that shares it; org and dir are the packet's lanes.
    PacketTriangleRays(uint32_t candidates, const float (*org_lanes)[K], const float (*dir_lanes)[K]) {
        if (!candidates) return;
        using V = FloatLanes<K>;
        using M = IntLanes<K>;
        const V d[3] = {load_lanes<K>(dir_lanes[0]), load_lanes<K>(dir_lanes[1]), load_lanes<K>(dir_lanes[2])};
        const V zero = V() + 0.0f, ax = select<K>(M(d[0] < 0.0f), -d[0], d[0]),
                ay = select<K>(M(d[1] < 0.0f), -d[1], d[1]), az = select<K>(M(d[2] < 0.0f), -d[2], d[2]);
        const M x_largest = M(ax >= ay) & M(ax >= az), y_largest = ~M(ax >= ay) & M(ay >= az);
        const uint32_t by_axis[3] = {lane_bits<K>(x_largest), lane_bits<K>(y_largest),
                                     lane_bits<K>(~x_largest & ~y_largest)};
        const int first = std::countr_zero(candidates);
        kz = (by_axis[0] >> first) & 1 ? 0 : (by_axis[1] >> first) & 1 ? 1 : 2;
        kx = kz == 2 ? 0 : kz + 1;
        ky = kx == 2 ? 0 : kx + 1;
        const uint32_t flipped = lane_bits<K>(M(d[kz] < zero));
        if ((flipped >> first) & 1) std::swap(kx, ky);
        lanes = candidates & by_axis[kz] & ((flipped >> first) & 1 ? flipped : ~flipped);
        // WatertightRay's shear, lane-parallel (the same divisions); other lanes are never read.
        store_lanes<K>(sx, d[kx] / d[kz]);
        store_lanes<K>(sy, d[ky] / d[kz]);
        store_lanes<K>(sz, 1.0f / d[kz]);
        for (int l = 0; l < K; ++l)
            org[0][l] = org_lanes[kx][l], org[1][l] = org_lanes[ky][l], org[2][l] = org_lanes[kz][l];
    }
};

/// The nearest hit of each lane in one group of triangles (as intersect_lanes).
template <int K>
struct GroupHits {
    FloatLanes<K> t, u, v;
    IntLanes<K> prim;
    uint32_t found = 0;
};

/// Triangle `i` of block `b` against the lanes; folds the lanes it is the
/// group's nearest hit for (strictly nearer, so the lowest triangle wins a tie)
/// into `best`. tlimit is each lane's hit distance before the group.
template <int K>
inline void intersect_triangle_lanes(const TriangleBlock& b, int i, const PacketTriangleRays<K>& r, FloatLanes<K> tmin,
                                     FloatLanes<K> tlimit, uint32_t lanes, GroupHits<K>& best) {
    using V = FloatLanes<K>;
    using M = IntLanes<K>;
    const V ox = load_lanes<K>(r.org[0]), oy = load_lanes<K>(r.org[1]), oz = load_lanes<K>(r.org[2]);
    const V sx = load_lanes<K>(r.sx), sy = load_lanes<K>(r.sy);
    const int kx = r.kx, ky = r.ky, kz = r.kz;
    const V az0 = b.v[0][kz][i] - oz, bz0 = b.v[1][kz][i] - oz, cz0 = b.v[2][kz][i] - oz;
    const V ax = (b.v[0][kx][i] - ox) - sx * az0, ay = (b.v[0][ky][i] - oy) - sy * az0;
    const V bx = (b.v[1][kx][i] - ox) - sx * bz0, by = (b.v[1][ky][i] - oy) - sy * bz0;
    const V cx = (b.v[2][kx][i] - ox) - sx * cz0, cy = (b.v[2][ky][i] - oy) - sy * cz0;
    V u = cx * by - cy * bx;
    V v = ax * cy - ay * cx;
    V w = bx * ay - by * ax;
    if (uint32_t m = lane_bits<K>(M((u == 0.0f) | (v == 0.0f) | (w == 0.0f))) & lanes) [[unlikely]] {
        for (; m; m &= m - 1) {  // exactly on an edge in float: the double recomputation
            const int l = std::countr_zero(m);
            u[l] = static_cast<float>(double(cx[l]) * double(by[l]) - double(cy[l]) * double(bx[l]));
            v[l] = static_cast<float>(double(ax[l]) * double(cy[l]) - double(ay[l]) * double(cx[l]));
            w[l] = static_cast<float>(double(bx[l]) * double(ay[l]) - double(by[l]) * double(ax[l]));
        }
    }
    const M neg = M((u < 0.0f) | (v < 0.0f) | (w < 0.0f));
    const M pos = M((u > 0.0f) | (v > 0.0f) | (w > 0.0f));
    const V det = u + v + w;
    const uint32_t inside = lane_bits<K>(~(neg & pos) & ~M(det == 0.0f)) & lanes;
    if (!inside) return;
    const V sz = load_lanes<K>(r.sz);
    const V az = sz * az0, bz = sz * bz0, cz = sz * cz0;
    const V inv_det = 1.0f / det;
    const V t = (u * az + v * bz + w * cz) * inv_det;
    const uint32_t take = inside & lane_bits<K>(M((t >= tmin) & (t <= tlimit) & (t < best.t)));
    if (!take) return;
    const M m = lane_mask<K>(take);
    best.t = select<K>(m, t, best.t);
    best.u = select<K>(m, v * inv_det, best.u);
    best.v = select<K>(m, w * inv_det, best.v);
    best.prim = ((M() + int32_t(b.prim[i])) & m) | (best.prim & ~m);
    best.found |= take;
}

/// The lanes of `lanes` (all in r.lanes) against the blocks of a leaf, in the
/// single-ray path's groups; a group's hit replaces a lane's hit so far when
/// not farther (as the single path). Writes hits and shrinks tmax; returns
/// the lanes that found a hit. Any-hit lanes stop at their first.
template <int N, int K, Query kQuery>
inline uint32_t intersect_leaf_lanes(const WideBvh<N>& bvh, ChildRef leaf, const PacketTriangleRays<K>& r,
                                     const float* tmin, float* tmax, Hit* hits, uint32_t lanes) {
    uint32_t found = 0;
    const FloatLanes<K> tmin_v = load_lanes<K>(tmin);
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block()];
    const TriangleBlock* end = blk + leaf.block_count();
    while (blk < end && lanes) {
        const int group = N == 8 && end - blk >= 2 ? 2 : 1;  // as intersect_leaf pairs blocks
        GroupHits<K> best;
        best.t = FloatLanes<K>() + INFINITY;
        best.u = best.v = FloatLanes<K>();
        best.prim = IntLanes<K>();
        const FloatLanes<K> tlimit = load_lanes<K>(tmax);
        for (int b = 0; b < group; ++b)
            for (int i = 0; i < TriangleBlock::kWidth; ++i)
                if (blk[b].prim[i] != kInvalidPrim)
                    intersect_triangle_lanes<K>(blk[b], i, r, tmin_v, tlimit, lanes, best);
        blk += group;
        for (uint32_t m = best.found; m; m &= m - 1) {
            const int l = std::countr_zero(m);
            tmax[l] = best.t[l];
            hits[l] = {best.t[l], uint32_t(best.prim[l]), best.u[l], best.v[l]};
        }
        found |= best.found;
        if constexpr (kQuery == Query::any) lanes &= ~best.found;
    }
    return found;
}

#endif  // __AVX2__

}  // namespace raysift::bvh::detail
