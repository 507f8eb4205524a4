// The kernels of the wide BVH: one ray against all N child boxes of a node
// (Ize 2013's robust slabs, as in ray_box.h, lane-parallel), and one ray
// against a block of four triangles (an exact lane-parallel transcription of
// geometry/triangle.h: the same operations in the same order, and the same
// double-precision recomputation of a lane whose edge function is zero).
// Each comes in a SIMD form (SSE for 4 lanes, AVX for 8) and a scalar form;
// kSimd picks one at compile time.
#pragma once

#include <immintrin.h>

#include <bit>
#include <cstdint>

#include "raysift/accel/bvh/ray_box.h"
#include "raysift/accel/bvh/wide_bvh.h"
#include "raysift/geometry/triangle.h"

namespace raysift::bvh::detail {

#if defined(__AVX2__)
inline constexpr bool kHaveAvx = true;
#else
inline constexpr bool kHaveAvx = false;
#endif

/// Lane-parallel float operations for 4 (SSE) and 8 (AVX) lanes.
template <int N>
struct Lanes;

template <>
struct Lanes<4> {
    using V = __m128;
    static V load(const float* p) { return _mm_load_ps(p); }
    static V set1(float f) { return _mm_set1_ps(f); }
    static V sub(V a, V b) { return _mm_sub_ps(a, b); }
    static V add(V a, V b) { return _mm_add_ps(a, b); }
    static V mul(V a, V b) { return _mm_mul_ps(a, b); }
    static V max(V a, V b) { return _mm_max_ps(a, b); }  // b when either is NaN
    static V min(V a, V b) { return _mm_min_ps(a, b); }  // b when either is NaN
    static V abs(V a) { return _mm_andnot_ps(_mm_set1_ps(-0.0f), a); }
    static uint32_t le_mask(V a, V b) { return uint32_t(_mm_movemask_ps(_mm_cmple_ps(a, b))); }
    static void store(float* p, V a) { _mm_store_ps(p, a); }
};

#if defined(__AVX2__)
template <>
struct Lanes<8> {
    using V = __m256;
    static V load(const float* p) { return _mm256_load_ps(p); }
    static V set1(float f) { return _mm256_set1_ps(f); }
    static V sub(V a, V b) { return _mm256_sub_ps(a, b); }
    static V add(V a, V b) { return _mm256_add_ps(a, b); }
    static V mul(V a, V b) { return _mm256_mul_ps(a, b); }
    static V max(V a, V b) { return _mm256_max_ps(a, b); }
    static V min(V a, V b) { return _mm256_min_ps(a, b); }
    static V abs(V a) { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
    static uint32_t le_mask(V a, V b) { return uint32_t(_mm256_movemask_ps(_mm256_cmp_ps(a, b, _CMP_LE_OQ))); }
    static void store(float* p, V a) { _mm256_store_ps(p, a); }
};
#endif

template <int N, bool kSimd>
inline constexpr bool kUseLanes = kSimd && (N == 4 || kHaveAvx);

/// The per-ray part of the node test.
template <int N, bool kSimd>
struct NodeRay {
    BoxRay box;
    int near_row[3], far_row[3];

    explicit NodeRay(const Ray& r) : box(r) {
        for (int a = 0; a < 3; ++a) {
            near_row[a] = 2 * a + box.near_hi[a];
            far_row[a] = 2 * a + 1 - box.near_hi[a];
        }
    }
};

/// Tests the ray against every child box of `node`; returns the mask of hit
/// children and writes their entry distances to tnear.
template <int N, bool kSimd>
inline uint32_t intersect_node(const WideNode<N>& node, const NodeRay<N, kSimd>& r, float tmax, float* tnear) {
    if constexpr (kUseLanes<N, kSimd>) {
        using L = Lanes<N>;
        typename L::V tn = L::set1(r.box.tmin), tf = L::set1(tmax);
        for (int a = 0; a < 3; ++a) {
            const auto org = L::set1(r.box.org[a]), inv = L::set1(r.box.inv_dir[a]);
            tn = L::max(L::mul(L::sub(L::load(node.bounds[r.near_row[a]]), org), inv), tn);
            tf = L::min(L::mul(L::sub(L::load(node.bounds[r.far_row[a]]), org), inv), tf);
        }
        tf = L::add(tf, L::mul(L::abs(tf), L::set1(kFarWidening)));
        L::store(tnear, tn);
        return L::le_mask(tn, tf);
    } else {
        uint32_t mask = 0;
        for (int j = 0; j < N; ++j) {
            float tn = r.box.tmin, tf = tmax;
            for (int a = 0; a < 3; ++a) {
                tn = max_ignoring_nan((node.bounds[r.near_row[a]][j] - r.box.org[a]) * r.box.inv_dir[a], tn);
                tf = min_ignoring_nan((node.bounds[r.far_row[a]][j] - r.box.org[a]) * r.box.inv_dir[a], tf);
            }
            tnear[j] = tn;
            if (tn <= widen_far(tf)) mask |= 1u << j;
        }
        return mask;
    }
}

/// The per-ray part of the triangle-block test: the watertight ray.
struct BlockRay {
    WatertightRay w;
    Vec3 org;  ///< origin in the permuted axes kx, ky, kz

    explicit BlockRay(const Ray& r) : w(r), org(r.org[w.kx], r.org[w.ky], r.org[w.kz]) {}
};

/// Triangle lanes: one block in SSE (W = 4), or two consecutive blocks in AVX (W = 8).
/// Arithmetic uses GCC's vector operators, which compile to exactly the IEEE
/// operations written (no contraction: the project builds with -ffp-contract=off).
template <int W>
struct TriLanes;

template <>
struct TriLanes<4> {
    using V = __m128;
    using M = __m128i;
    static V load(const TriangleBlock* b, int vertex, int axis) { return _mm_load_ps(b[0].v[vertex][axis]); }
    static M valid(const TriangleBlock* b) {
        return _mm_cmpeq_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(b[0].prim)), _mm_set1_epi32(-1)) ^
               _mm_set1_epi32(-1);
    }
    static uint32_t bits(M m) { return uint32_t(_mm_movemask_ps(_mm_castsi128_ps(m))); }
    static uint32_t prim(const TriangleBlock* b, int lane) { return b[0].prim[lane]; }
};

#if defined(__AVX2__)
template <>
struct TriLanes<8> {
    using V = __m256;
    using M = __m256i;
    static V load(const TriangleBlock* b, int vertex, int axis) {
        return _mm256_set_m128(_mm_load_ps(b[1].v[vertex][axis]), _mm_load_ps(b[0].v[vertex][axis]));
    }
    static M valid(const TriangleBlock* b) {
        const __m256i p = _mm256_set_m128i(_mm_load_si128(reinterpret_cast<const __m128i*>(b[1].prim)),
                                           _mm_load_si128(reinterpret_cast<const __m128i*>(b[0].prim)));
        return _mm256_cmpeq_epi32(p, _mm256_set1_epi32(-1)) ^ _mm256_set1_epi32(-1);
    }
    static uint32_t bits(M m) { return uint32_t(_mm256_movemask_ps(_mm256_castsi256_ps(m))); }
    static uint32_t prim(const TriangleBlock* b, int lane) { return b[lane >> 2].prim[lane & 3]; }
};
#endif

/// Lane-parallel watertight test of W triangles (blocks b[0 .. W/4)). Returns
/// the lane of the nearest hit in [tmin, tmax] (written to out), or -1.
template <int W>
inline int intersect_lanes(const TriangleBlock* b, const BlockRay& r, float tmin, float tmax, TriangleHit& out) {
    using L = TriLanes<W>;
    using V = typename L::V;
    using M = typename L::M;
    const int kx = r.w.kx, ky = r.w.ky, kz = r.w.kz;
    const float sx = r.w.sx, sy = r.w.sy;
    // Vertex minus origin, then the shear, in the scalar test's order.
    const V az0 = L::load(b, 0, kz) - r.org.z, bz0 = L::load(b, 1, kz) - r.org.z, cz0 = L::load(b, 2, kz) - r.org.z;
    const V ax = (L::load(b, 0, kx) - r.org.x) - sx * az0, ay = (L::load(b, 0, ky) - r.org.y) - sy * az0;
    const V bx = (L::load(b, 1, kx) - r.org.x) - sx * bz0, by = (L::load(b, 1, ky) - r.org.y) - sy * bz0;
    const V cx = (L::load(b, 2, kx) - r.org.x) - sx * cz0, cy = (L::load(b, 2, ky) - r.org.y) - sy * cz0;
    V u = cx * by - cy * bx;
    V v = ax * cy - ay * cx;
    V w = bx * ay - by * ax;
    const M valid = L::valid(b);
    if (uint32_t m = L::bits(valid & M((u == 0.0f) | (v == 0.0f) | (w == 0.0f)))) [[unlikely]] {
        // Exactly on an edge in float: the scalar test's double recomputation, lane by lane.
        for (; m; m &= m - 1) {
            const int l = std::countr_zero(m);
            u[l] = static_cast<float>(double(cx[l]) * double(by[l]) - double(cy[l]) * double(bx[l]));
            v[l] = static_cast<float>(double(ax[l]) * double(cy[l]) - double(ay[l]) * double(cx[l]));
            w[l] = static_cast<float>(double(bx[l]) * double(ay[l]) - double(by[l]) * double(ax[l]));
        }
    }
    const M neg = M((u < 0.0f) | (v < 0.0f) | (w < 0.0f));
    const M pos = M((u > 0.0f) | (v > 0.0f) | (w > 0.0f));
    const V det = u + v + w;
    M ok = valid & ~(neg & pos) & ~M(det == 0.0f);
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
        if (t[l] < t[best]) best = l;
    }
    out = {t[best], v[best] * inv_det[best], w[best] * inv_det[best]};
    return best;
}

/// The scalar path: geometry/triangle.h lane by lane. Same contract as intersect_lanes.
inline int intersect_block_scalar(const TriangleBlock& blk, const BlockRay& r, float tmin, float tmax,
                                  TriangleHit& out) {
    int best = -1;
    TriangleHit th;
    for (int l = 0; l < TriangleBlock::kWidth; ++l) {
        if (blk.prim[l] == kInvalidPrim) continue;
        const Vec3 v0{blk.v[0][0][l], blk.v[0][1][l], blk.v[0][2][l]};
        const Vec3 v1{blk.v[1][0][l], blk.v[1][1][l], blk.v[1][2][l]};
        const Vec3 v2{blk.v[2][0][l], blk.v[2][1][l], blk.v[2][2][l]};
        if (intersect_triangle(r.w, v0, v1, v2, tmin, tmax, th)) {
            tmax = th.t;
            out = th;
            best = l;
        }
    }
    return best;
}

}  // namespace raysift::bvh::detail

namespace raysift::bvh::detail {

/// Enough for any tree the builders make: depth is bounded (median splits
/// beyond depth 48) and each level pushes at most N - 1 entries.
inline constexpr int kStackSize = 1024;

/// A single-ray stack entry. Plain words (no default member initialisers),
/// so the stack is never cleared per ray.
struct StackEntry {
    uint32_t ref;
    float tnear;
};

/// Starts loading a child that will be visited later (a stack entry): the
/// node's box rows, or a leaf's first block. Incoherent rays wait on memory
/// more than on arithmetic, and the load overlaps the nearer siblings' work.
template <int N>
inline void prefetch_child(const WideBvh<N>& bvh, ChildRef c) {
    const char* p = c.is_leaf() ? reinterpret_cast<const char*>(&bvh.blocks[c.first_block()])
                                : reinterpret_cast<const char*>(&bvh.nodes[c.node()]);
    for (int line = 0; line < 3; ++line) _mm_prefetch(p + 64 * line, _MM_HINT_T0);
}

/// One ray against the blocks of a leaf. A hit in [tmin, tmax] (an equal t
/// replaces the hit so far; within one lane test the lowest lane wins) is
/// written to `hit` and shrinks tmax. Returns whether the leaf had a hit;
/// any-hit stops at the first.
template <int N, bool kSimd, Query kQuery, bool kCount>
inline bool intersect_leaf(const WideBvh<N>& bvh, ChildRef leaf, const BlockRay& block_ray, float tmin, float& tmax,
                           Hit& hit, const CounterSink<kCount>& sink) {
    bool found = false;
    TriangleHit th{};
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block()];
    const TriangleBlock* end = blk + leaf.block_count();
    while (blk < end) {
        if constexpr (kCount)
            for (uint32_t p : blk->prim) sink.triangle(p != kInvalidPrim);
        int lane;
        uint32_t prim = kInvalidPrim;
        if constexpr (!kSimd) {
            lane = intersect_block_scalar(*blk, block_ray, tmin, tmax, th);
            if (lane >= 0) prim = blk->prim[lane];
            ++blk;
        } else if (kHaveAvx && N == 8 && end - blk >= 2) {  // two blocks as one 8-lane test
#if defined(__AVX2__)
            if constexpr (kCount)
                for (uint32_t p : blk[1].prim) sink.triangle(p != kInvalidPrim);
            lane = intersect_lanes<8>(blk, block_ray, tmin, tmax, th);
            if (lane >= 0) prim = TriLanes<8>::prim(blk, lane);
#endif
            blk += 2;
        } else {
            lane = intersect_lanes<4>(blk, block_ray, tmin, tmax, th);
            if (lane >= 0) prim = blk->prim[lane];
            ++blk;
        }
        if (prim != kInvalidPrim) {
            tmax = th.t;
            hit = {th.t, prim, th.u, th.v};
            found = true;
            if constexpr (kQuery == Query::any) return true;
        }
    }
    return found;
}

/// Ordered single-ray traversal of the subtree under `start` (the root, or a
/// node where a packet hands its last few rays over): hit children are pushed
/// nearest-last, so the nearest is descended first, and entries beyond the
/// current hit distance are dropped when popped. A hit in [ray.tmin, tmax]
/// is written to `hit` and shrinks tmax; returns whether there was one.
template <int N, bool kSimd, Query kQuery, bool kCount>
inline bool traverse_subtree(const WideBvh<N>& bvh, ChildRef start, const NodeRay<N, kSimd>& node_ray,
                             const BlockRay& block_ray, float& tmax, Hit& hit, const CounterSink<kCount>& sink) {
    // Locals, not the references, inside the loop: the compiler cannot tell
    // that `hit` does not alias `tmax`, and would keep both in memory.
    float t_far = tmax;
    Hit best = hit;
    bool found = false;
    StackEntry stack[kStackSize];
    int sp = 0;
    ChildRef cur = start;
    while (true) {
        sink.node();
        if (!cur.is_leaf()) {
            const WideNode<N>& node = bvh.nodes[cur.node()];
            alignas(32) float tnear[N];
            uint32_t mask = intersect_node<N, kSimd>(node, node_ray, t_far, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = node.child[first];
                    continue;
                }
                const int base = sp;
                stack[sp++] = {node.child[first].bits, tnear[first]};
                prefetch_child(bvh, node.child[first]);
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    StackEntry e{node.child[j].bits, tnear[j]};
                    prefetch_child(bvh, node.child[j]);
                    int k = sp++;
                    if constexpr (kQuery == Query::closest)  // insertion sort: farthest deepest
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = ChildRef{stack[--sp].ref};
                continue;
            }
        } else if (intersect_leaf<N, kSimd, kQuery, kCount>(bvh, cur, block_ray, node_ray.box.tmin, t_far, best,
                                                              sink)) {
            found = true;
            if constexpr (kQuery == Query::any) break;
        }
        while (sp > 0 && stack[sp - 1].tnear > t_far) --sp;
        if (sp == 0) break;
        cur = ChildRef{stack[--sp].ref};
    }
    tmax = t_far;
    hit = best;
    return found;
}

}  // namespace raysift::bvh::detail
