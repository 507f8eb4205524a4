// The kernels of the wide BVH: one ray against all N child boxes of a node
// (Ize 2013's robust slabs, as in ray_box.h, lane-parallel; SSE for 4 lanes,
// AVX for 8, or a scalar form, picked by kSimd at compile time), and the
// ordered single-ray traversal. Leaf triangles go through the one lane
// kernel of geometry/triangle_lanes.h.
#pragma once

#include <immintrin.h>

#include <bit>
#include <cstdint>

#include "accel/bvh/ray_box.h"
#include "accel/bvh/wide_bvh.h"
#include "geometry/triangle_lanes.h"

namespace raysift::bvh::detail {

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
inline constexpr bool kUseLanes = kSimd && (N == 4 || simd::kHave8);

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

/// One ray against the blocks of a leaf, in [tmin, best.t] (best is the hit
/// so far, its t the current tmax): the lane kernel's epilog folds a hit into
/// `best` under the one tie rule. Returns whether the leaf changed it;
/// any-hit stops at the first.
template <int N, bool kSimd, Query kQuery, bool kCount>
inline bool intersect_leaf(const WideBvh<N>& bvh, ChildRef leaf, const LaneRay& ray, float tmin, Hit& best,
                           const CounterSink<kCount>& sink) {
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block()];
    if constexpr (kCount)
        for (uint32_t k = 0; k < leaf.block_count(); ++k)
            for (uint32_t p : blk[k].prim) sink.triangle(p != kInvalidPrim);
    return intersect_block_run<kSimd, kQuery>(blk, leaf.block_count(), ray, tmin, best);
}

/// Ordered single-ray traversal of the subtree under `start` (the root, or a
/// node where a packet hands its last few rays over): hit children are pushed
/// nearest-last, so the nearest is descended first, and entries beyond the
/// current hit distance are dropped when popped. A hit in [ray.tmin, tmax]
/// is written to `hit` and shrinks tmax; returns whether there was one.
template <int N, bool kSimd, Query kQuery, bool kCount>
inline bool traverse_subtree(const WideBvh<N>& bvh, ChildRef start, const NodeRay<N, kSimd>& node_ray,
                             const LaneRay& block_ray, float& tmax, Hit& hit, const CounterSink<kCount>& sink) {
    // A local, not the references, inside the loop: the compiler cannot tell
    // that `hit` does not alias `tmax`, and would keep both in memory.
    // best.t is the current hit distance (tmax while nothing is hit).
    Hit best{tmax, hit.prim, hit.u, hit.v};
    bool found = false;
    StackEntry stack[kStackSize];
    int sp = 0;
    ChildRef cur = start;
    while (true) {
        sink.node();
        if (!cur.is_leaf()) {
            const WideNode<N>& node = bvh.nodes[cur.node()];
            alignas(32) float tnear[N];
            uint32_t mask = intersect_node<N, kSimd>(node, node_ray, best.t, tnear);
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
        } else if (intersect_leaf<N, kSimd, kQuery, kCount>(bvh, cur, block_ray, node_ray.box.tmin, best, sink)) {
            found = true;
            if constexpr (kQuery == Query::any) break;
        }
        while (sp > 0 && stack[sp - 1].tnear > best.t) --sp;
        if (sp == 0) break;
        cur = ChildRef{stack[--sp].ref};
    }
    tmax = best.t;
    if (found) hit = best;
    return found;
}

}  // namespace raysift::bvh::detail
