// LeafBlock: a kd-tree leaf's triangles, copied in leaf order into blocks
// of four in structure-of-arrays form, and the test of one ray against a
// block (SSE, 4 lanes) or two consecutive blocks (AVX, 8 lanes). The lane
// test is an exact transcription of the watertight test of
// geometry/triangle.h (Woop, Benthin, Wald, JCGT 2013): the same float
// operations in the same order (the build has -ffp-contract=off), the same
// recomputation in double of a lane whose edge function is zero, and the
// nearest hit chosen as the scalar loop would choose it (the later of two
// equal distances), so SIMD and scalar leaves return the same hits.
//
// A leaf starts at a block boundary; lanes past its end, and triangles of
// zero area, hold NaN vertices, which every edge and distance test rejects:
// the scalar test rejects zero-area triangles too, so no lane needs a mask.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "raysift/geometry/triangle.h"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace raysift::kdtree {

struct alignas(16) LeafBlock {
    static constexpr int kWidth = 4;
    float v[3][3][kWidth];  ///< [vertex][axis][lane]
    uint32_t prim[kWidth];  ///< scene triangle of each lane (kInvalidPrim past the leaf's end)

    /// A block of empty lanes.
    static LeafBlock empty() {
        LeafBlock b;
        for (auto& vertex : b.v)
            for (auto& axis : vertex)
                for (float& f : axis) f = std::numeric_limits<float>::quiet_NaN();
        for (uint32_t& p : b.prim) p = kInvalidPrim;
        return b;
    }
    /// Stores `tri` in `lane`; a zero-area triangle is stored as NaN (never hit).
    void set(int lane, const Triangle& tri, uint32_t id) {
        prim[lane] = id;
        if (is_degenerate(tri.v0, tri.v1, tri.v2)) return;
        const Vec3* verts[3] = {&tri.v0, &tri.v1, &tri.v2};
        for (int i = 0; i < 3; ++i)
            for (int a = 0; a < 3; ++a) v[i][a][lane] = (*verts[i])[a];
    }
    Vec3 vertex(int i, int lane) const { return {v[i][0][lane], v[i][1][lane], v[i][2][lane]}; }
};
static_assert(sizeof(LeafBlock) == 160, "a block is 2.5 cache lines");

/// Blocks a leaf of `count` references spans.
inline uint32_t leaf_blocks(uint32_t count) {
    return (count + LeafBlock::kWidth - 1) / LeafBlock::kWidth;
}

/// The per-ray part of the block test: the watertight ray and its origin in
/// the permuted axes.
struct LeafRay {
    WatertightRay w;
    float ox, oy, oz;

    explicit LeafRay(const Ray& r) : w(r), ox(r.org[w.kx]), oy(r.org[w.ky]), oz(r.org[w.kz]) {}
};

/// The scalar test, lane by lane over `blocks` consecutive blocks. Returns
/// the lane (block * 4 + lane) of the nearest hit in [tmin, tmax], or -1;
/// with `kAny` the first hit found.
template <bool kAny>
inline int intersect_blocks_scalar(const LeafBlock* b, int blocks, const LeafRay& r, float tmin, float tmax,
                                   TriangleHit& out) {
    int best = -1;
    TriangleHit th;
    for (int k = 0; k < blocks; ++k) {
        for (int l = 0; l < LeafBlock::kWidth; ++l) {
            if (!intersect_triangle(r.w, b[k].vertex(0, l), b[k].vertex(1, l), b[k].vertex(2, l), tmin, tmax, th))
                continue;
            tmax = th.t;
            out = th;
            best = k * LeafBlock::kWidth + l;
            if constexpr (kAny) return best;
        }
    }
    return best;
}

#if defined(__AVX2__)
inline constexpr bool kHaveLeafLanes = true;

/// W lanes of floats and of compare masks (GCC vector types: the operators
/// compile to exactly the IEEE operations written).
template <int W>
struct LeafLanes {
    typedef float V __attribute__((vector_size(4 * W)));
    typedef int32_t M __attribute__((vector_size(4 * W)));
    static V load(const LeafBlock* b, int vertex, int axis) {
        V r;
        for (int k = 0; k < W / LeafBlock::kWidth; ++k)
            std::memcpy(reinterpret_cast<char*>(&r) + 16 * k, b[k].v[vertex][axis], 16);
        return r;
    }
    static uint32_t bits(M m) {
        if constexpr (W == 8) {
            return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(__m256i(m))));
        } else {
            return uint32_t(_mm_movemask_ps(_mm_castsi128_ps(__m128i(m))));
        }
    }
};

/// Lane-parallel watertight test of W / 4 consecutive blocks. Same contract
/// as intersect_blocks_scalar.
template <int W>
inline int intersect_lanes(const LeafBlock* b, const LeafRay& r, float tmin, float tmax, TriangleHit& out) {
    using L = LeafLanes<W>;
    using V = typename L::V;
    using M = typename L::M;
    const int kx = r.w.kx, ky = r.w.ky, kz = r.w.kz;
    const float sx = r.w.sx, sy = r.w.sy;
    // Vertex minus origin, then the shear: the scalar test's operations.
    const V az0 = L::load(b, 0, kz) - r.oz, bz0 = L::load(b, 1, kz) - r.oz, cz0 = L::load(b, 2, kz) - r.oz;
    const V ax = (L::load(b, 0, kx) - r.ox) - sx * az0, ay = (L::load(b, 0, ky) - r.oy) - sy * az0;
    const V bx = (L::load(b, 1, kx) - r.ox) - sx * bz0, by = (L::load(b, 1, ky) - r.oy) - sy * bz0;
    const V cx = (L::load(b, 2, kx) - r.ox) - sx * cz0, cy = (L::load(b, 2, ky) - r.oy) - sy * cz0;
    V u = cx * by - cy * bx;
    V v = ax * cy - ay * cx;
    V w = bx * ay - by * ax;
    if (uint32_t z = L::bits(M((u == 0.0f) | (v == 0.0f) | (w == 0.0f)))) [[unlikely]] {
        for (; z; z &= z - 1) {  // exactly on an edge in float: decided in double, as the scalar test does
            const int l = std::countr_zero(z);
            u[l] = static_cast<float>(double(cx[l]) * double(by[l]) - double(cy[l]) * double(bx[l]));
            v[l] = static_cast<float>(double(ax[l]) * double(cy[l]) - double(ay[l]) * double(cx[l]));
            w[l] = static_cast<float>(double(bx[l]) * double(ay[l]) - double(by[l]) * double(ax[l]));
        }
    }
    const M neg = M((u < 0.0f) | (v < 0.0f) | (w < 0.0f));
    const M pos = M((u > 0.0f) | (v > 0.0f) | (w > 0.0f));
    const V det = u + v + w;
    M ok = ~(neg & pos) & ~M(det == 0.0f);
    if (L::bits(ok) == 0) return -1;
    const float sz = r.w.sz;
    const V az = sz * az0, bz = sz * bz0, cz = sz * cz0;
    const V inv_det = 1.0f / det;
    const V t = (u * az + v * bz + w * cz) * inv_det;
    ok &= M((t >= tmin) & (t <= tmax));
    uint32_t m = L::bits(ok);
    if (m == 0) return -1;
    int best = std::countr_zero(m);
    for (m &= m - 1; m; m &= m - 1) {
        const int l = std::countr_zero(m);
        if (t[l] <= t[best]) best = l;  // the later of equal distances, as the scalar loop keeps it
    }
    out = {t[best], v[best] * inv_det[best], w[best] * inv_det[best]};
    return best;
}
#else
inline constexpr bool kHaveLeafLanes = false;
#endif

/// Tests a leaf's blocks, two at a time in AVX and a last one in SSE (or
/// all of them with the scalar test); returns the lane of the nearest hit
/// in [tmin, tmax] counted from `b`, or -1. With `kAny` the first hit found ends the test.
template <bool kSimd, bool kAny>
inline int intersect_leaf(const LeafBlock* b, uint32_t blocks, const LeafRay& r, float tmin, float tmax,
                          TriangleHit& out) {
    if constexpr (!(kSimd && kHaveLeafLanes)) {
        return intersect_blocks_scalar<kAny>(b, int(blocks), r, tmin, tmax, out);
    } else {
        int best = -1;
        uint32_t k = 0;
        for (; k + 2 <= blocks; k += 2) {
            const int l = intersect_lanes<8>(b + k, r, tmin, tmax, out);
            if (l < 0) continue;
            best = int(k) * LeafBlock::kWidth + l;
            if constexpr (kAny) return best;
            tmax = out.t;
        }
        if (k < blocks) {
            const int l = intersect_lanes<4>(b + k, r, tmin, tmax, out);
            if (l >= 0) best = int(k) * LeafBlock::kWidth + l;
        }
        return best;
    }
}

}  // namespace raysift::kdtree
