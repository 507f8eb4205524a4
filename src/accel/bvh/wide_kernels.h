// The kernels of the wide BVH: one ray against all N child boxes of a node
// (Ize 2013's robust slabs, as in ray_box.h, lane-parallel; SSE for 4 lanes,
// AVX for 8, or a scalar form, picked by kSimd at compile time; with FMA,
// full nodes take Embree's fused distance form with the rounding margins in
// the per-ray constants), for full nodes and for quantised ones (the fused
// form with a bound on its rounding, or the slab test on the exact planes),
// and the ordered single-ray traversal. Leaf triangles go through the one
// lane kernel of geometry/triangle_lanes.h.
#pragma once

#include <immintrin.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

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
    /// Lane A of a 4-lane vector in every lane.
    template <int A>
    static V broadcast(__m128 v) {
        return _mm_shuffle_ps(v, v, _MM_SHUFFLE(A, A, A, A));
    }
    /// 4 bytes as floats.
    static V bytes_to_float(const uint8_t* q) {
        uint32_t bytes;
        std::memcpy(&bytes, q, 4);
        return _mm_cvtepi32_ps(_mm_cvtepu8_epi32(_mm_cvtsi32_si128(int(bytes))));
    }
    static V fmadd(V a, V b, V c) {
#if defined(__FMA__)
        return _mm_fmadd_ps(a, b, c);
#else
        return _mm_add_ps(_mm_mul_ps(a, b), c);
#endif
    }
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
    template <int A>
    static V broadcast(__m128 v) {
        return _mm256_broadcastss_ps(_mm_shuffle_ps(v, v, _MM_SHUFFLE(A, A, A, A)));
    }
    static V bytes_to_float(const uint8_t* q) {
        return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(q))));
    }
    static V fmadd(V a, V b, V c) {
#if defined(__FMA__)
        return _mm256_fmadd_ps(a, b, c);
#else
        return _mm256_add_ps(_mm256_mul_ps(a, b), c);
#endif
    }
};
#endif

template <int N, bool kSimd>
inline constexpr bool kUseLanes = kSimd && (N == 4 || simd::kHave8);

#if defined(__FMA__)
inline constexpr bool kHaveFusedNodeTest = true;
#else
inline constexpr bool kHaveFusedNodeTest = false;
#endif

/// The fused node test's per-ray constants (below): a plane b's distances
/// are b * scale + shift, rounded once, for the near and the far planes.
/// Scales 1 -+ 2^-21 times 1/dir and the shifts' absolute margins of 2^-22
/// |org * scale| (plus 2^-120 against underflow) bound every rounding of the
/// form: for a ray with tmin >= 0, a near distance is never later than the
/// exact (b - org) / dir once clipped to tmin, and a far one never earlier,
/// so no box the ray crosses is lost and no entry distance is overstated.
inline constexpr float kFusedNearScale = 1.0f - 0x1p-21f, kFusedFarScale = 1.0f + 0x1p-21f;
inline constexpr float kFusedShiftMargin = 0x1p-22f, kFusedTinyMargin = 0x1p-120f;

/// The fused test's constants of W rays at once (one per lane: NodeRay's x,
/// y, z lanes, or a packet's rays on one axis), from their origins and
/// 1/dir, and the lanes where all of them are finite.
template <int W>
struct FusedPlanes {
    simd::F<W> near_scale, near_shift, far_scale, far_shift;
    uint32_t finite;

    RAYSIFT_LANE_INLINE FusedPlanes(simd::F<W> org, simd::F<W> inv) {
        using F = simd::F<W>;
        const auto abs = [](F x) { return simd::abs<W>(x); };
        near_scale = inv * kFusedNearScale;
        far_scale = inv * kFusedFarScale;
        const F near_org = org * near_scale, far_org = org * far_scale;
        near_shift = -(abs(near_org) * kFusedShiftMargin + kFusedTinyMargin) - near_org;
        far_shift = (abs(far_org) * kFusedShiftMargin + kFusedTinyMargin) - far_org;
        const float inf = std::numeric_limits<float>::infinity();
        finite = simd::bits<W>((abs(far_scale) < inf) & (abs(near_shift) < inf) & (abs(far_shift) < inf));
    }
};

/// One ray's constants of the fused form per axis (x, y, z and an unused
/// lane), and whether the form applies to the ray: the part of the node
/// test's per-ray data that bvh4/bvh8, the motion BVH and the instanced top
/// level share.
struct FusedConstants {
    alignas(16) float near_scale[4], near_shift[4], far_scale[4], far_shift[4];
    bool fused = false;

    /// From the ray's origin and 1/dir as x, y, z, 0 lanes; the form applies
    /// where every constant is finite and `usable` (tmin >= 0) holds.
    void set(__m128 org, __m128 inv, bool usable) {
        const FusedPlanes<4> planes{simd::F<4>(org), simd::F<4>(inv)};
        _mm_store_ps(near_scale, __m128(planes.near_scale));
        _mm_store_ps(near_shift, __m128(planes.near_shift));
        _mm_store_ps(far_scale, __m128(planes.far_scale));
        _mm_store_ps(far_shift, __m128(planes.far_shift));
        fused = kHaveFusedNodeTest && (planes.finite & 7) == 7 && usable;
    }
};

/// The per-ray part of the node test: the slab test's ray, the near and far
/// rows per axis, and the fused form's constants.
template <int N, bool kSimd>
struct NodeRay : FusedConstants {
    BoxRay box;
    alignas(16) int near_row[4], far_row[4];  ///< x, y, z and an unused lane

    explicit NodeRay(const Ray& r) : NodeRay(r, BoxRay::reciprocal_dir(r)) {}

  private:
    NodeRay(const Ray& r, __m128 reciprocal) : box(r, reciprocal) {
        // Row 2a is the lo side of axis a, 2a + 1 its hi side; the near side
        // is hi where 1/dir is negative (its sign bit).
        const __m128i negative = _mm_srli_epi32(_mm_castps_si128(reciprocal), 31);
        _mm_store_si128(reinterpret_cast<__m128i*>(near_row), _mm_add_epi32(_mm_setr_epi32(0, 2, 4, 6), negative));
        _mm_store_si128(reinterpret_cast<__m128i*>(far_row), _mm_sub_epi32(_mm_setr_epi32(1, 3, 5, 7), negative));
        // x, y, z lanes at once, the reciprocals from the register that
        // computed them (reading box's stores back as one vector would stall
        // on store forwarding). The fourth lanes of the results go unused.
        set(_mm_loadu_ps(&r.org.x), reciprocal, r.tmin >= 0.0f);
    }
};

/// The fused node test's constants of one ray as lanes, made once per
/// traversal so that they stay in registers. R: a ray with FusedConstants,
/// its near and far rows and its slab test's ray (NodeRay, the motion
/// BVH's ray).
template <int N>
struct FusedLanes {
    using L = Lanes<N>;
    typename L::V near_scale[3], near_shift[3], far_scale[3], far_shift[3], tmin;
    int near_row[3], far_row[3];

    template <class R>
    explicit FusedLanes(const R& r) : tmin(L::set1(r.box.tmin)) {
        for (int a = 0; a < 3; ++a) {
            near_scale[a] = L::set1(r.near_scale[a]), near_shift[a] = L::set1(r.near_shift[a]);
            far_scale[a] = L::set1(r.far_scale[a]), far_shift[a] = L::set1(r.far_shift[a]);
            near_row[a] = r.near_row[a], far_row[a] = r.far_row[a];
        }
    }
};

/// FusedLanes<N> of a ray where the traversal tests nodes in the fused form
/// with lanes (kUse), and an empty placeholder otherwise (no lanes of width
/// N in this build, or no FMA): the lanes of one traversal, made once.
template <bool kUse, int N>
using FusedLanesIf = std::conditional_t<kUse, FusedLanes<N>, char>;

template <bool kUse, int N, class R>
FusedLanesIf<kUse, N> fused_lanes_if(const R& r) {
    if constexpr (kUse)
        return FusedLanes<N>(r);
    else
        return char{};
}

/// The fused test on N children's near and far planes per axis, wherever
/// they come from (a full node's rows, the motion BVH's planes at a time,
/// the instanced top level's dequantised ones): the mask of the children
/// met in [tmin, tmax], their entry distances written to tnear.
template <int N>
[[gnu::always_inline]] inline uint32_t fused_slabs(const typename Lanes<N>::V (&near_plane)[3],
                                                 const typename Lanes<N>::V (&far_plane)[3], const FusedLanes<N>& r,
                                                 float tmax, float* tnear) {
    using L = Lanes<N>;
    typename L::V tn[3], tf[3];
    for (int a = 0; a < 3; ++a) {
        tn[a] = L::fmadd(near_plane[a], r.near_scale[a], r.near_shift[a]);
        tf[a] = L::fmadd(far_plane[a], r.far_scale[a], r.far_shift[a]);
    }
    // Pairwise, so the dependent chain is two deep.
    const auto near = L::max(L::max(tn[0], tn[1]), L::max(tn[2], r.tmin));
    const auto far = L::min(L::min(tf[0], tf[1]), L::min(tf[2], L::set1(tmax)));
    L::store(tnear, near);
    return L::le_mask(near, far);
}

/// The fused test of a full node's children (intersect_node below).
template <int N>
[[gnu::always_inline]] inline uint32_t intersect_node_fused(const WideNode<N>& node, const FusedLanes<N>& r, float tmax,
                                                          float* tnear) {
    using L = Lanes<N>;
    typename L::V near[3], far[3];
    for (int a = 0; a < 3; ++a) near[a] = L::load(node.bounds[r.near_row[a]]), far[a] = L::load(node.bounds[r.far_row[a]]);
    return fused_slabs<N>(near, far, r, tmax, tnear);
}

/// Tests the ray against every child box of `node`; returns the mask of hit
/// children and writes their entry distances to tnear.
///
/// With FMA, for a ray whose 1/dir is finite on every axis and whose tmin is
/// not negative, a plane's distance is one fused b * scale + shift (as
/// Embree's node test, one operation per plane), the near and far planes
/// with NodeRay's constants, whose margins make every near distance an
/// under- and every far one an overestimate of the exact distance: in
/// rounding terms, the reciprocal, the scaled reciprocal, org * scale, the
/// shift and the fused result are five roundings of at most u (2^-24) each,
/// which the scales' 8 u and the shifts' 4 u |org * scale| exceed. The
/// widening is in the constants, so none is left on a node's dependent
/// path. Other rays (a zero direction component, whose slab-plane NaN rule
/// needs the difference first, or tmin < 0) take Ize's form below.
template <int N, bool kSimd>
inline uint32_t intersect_node(const WideNode<N>& node, const NodeRay<N, kSimd>& r, float tmax, float* tnear) {
    if constexpr (kUseLanes<N, kSimd>) {
        using L = Lanes<N>;
#if defined(__FMA__)
        if (r.fused) return intersect_node_fused<N>(node, FusedLanes<N>(r), tmax, tnear);
#endif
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

/// Bound on the rounding of the quantised node test's distances, relative
/// to 255 |S| + |B| (below): the test's own roundings are within gamma(5)
/// of it, the slack's within 3 more.
inline constexpr float kQuantSlack = gamma_bound(8);
/// Absolute slack, for distances whose terms underflow (tiny scenes).
inline constexpr float kQuantTinySlack = 1e-30f;

/// A quantised node's children against the ray. SIMD (Embree's form): per
/// axis a plane's distance is q S + B with S = step / dir and B = (origin -
/// org) / dir, one fused operation per row; the near distances are lowered
/// and the far ones raised by a bound on the rounding of that form (exact
/// planes, see QuantNode), so no box a ray crosses is missed. A zero
/// direction component gives infinite or NaN terms, which only widen (NaN
/// is ignored, as in ray_box.h). Scalar: the planes (QuantNode::plane) in
/// ray_box.h's slab test. Unused slots are masked out.
template <int N, bool kSimd>
inline uint32_t intersect_node(const QuantNode<N>& node, const NodeRay<N, kSimd>& r, float tmax, float* tnear) {
    if constexpr (kUseLanes<N, kSimd>) {
        using L = Lanes<N>;
        // Per-node setup, lanes x, y, z (the fourth is unused).
        uint32_t exponent_bytes;
        std::memcpy(&exponent_bytes, node.exponent, 4);
        const __m128i biased =
            _mm_add_epi32(_mm_cvtepi8_epi32(_mm_cvtsi32_si128(int(exponent_bytes))), _mm_set1_epi32(127));
        const __m128 step = _mm_castsi128_ps(_mm_slli_epi32(biased, 23));
        const __m128 inv = _mm_load_ps(&r.box.inv_dir.x);  // its fourth lane (tmax) feeds only unused lanes
        const __m128 scale = _mm_mul_ps(step, inv);                                                      // S
        const __m128 base = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(node.origin), _mm_load_ps(&r.box.org.x)), inv);  // B
        const __m128 sign = _mm_set1_ps(-0.0f);
        const __m128 size =
            _mm_add_ps(_mm_mul_ps(_mm_andnot_ps(sign, scale), _mm_set1_ps(255.0f)), _mm_andnot_ps(sign, base));
        const __m128 slack = _mm_add_ps(_mm_mul_ps(size, _mm_set1_ps(kQuantSlack)), _mm_set1_ps(kQuantTinySlack));
        const __m128 near_base = _mm_sub_ps(base, slack), far_base = _mm_add_ps(base, slack);
        typename L::V tn = L::set1(r.box.tmin), tf = L::set1(tmax);
        auto axis = [&]<int A>() {
            const auto s = L::template broadcast<A>(scale);
            tn = L::max(L::fmadd(L::bytes_to_float(node.q[r.near_row[A]]), s, L::template broadcast<A>(near_base)), tn);
            tf = L::min(L::fmadd(L::bytes_to_float(node.q[r.far_row[A]]), s, L::template broadcast<A>(far_base)), tf);
        };
        axis.template operator()<0>();
        axis.template operator()<1>();
        axis.template operator()<2>();
        L::store(tnear, tn);
        return L::le_mask(tn, tf) & node.valid;
    } else {
        uint32_t mask = 0;
        for (int j = 0; j < N; ++j) {
            float tn = r.box.tmin, tf = tmax;
            for (int a = 0; a < 3; ++a) {
                tn = max_ignoring_nan((node.plane(r.near_row[a], j) - r.box.org[a]) * r.box.inv_dir[a], tn);
                tf = min_ignoring_nan((node.plane(r.far_row[a], j) - r.box.org[a]) * r.box.inv_dir[a], tf);
            }
            tnear[j] = tn;
            if (tn <= widen_far(tf)) mask |= 1u << j;
        }
        return mask & node.valid;
    }
}

}  // namespace raysift::bvh::detail

namespace raysift::bvh::detail {

/// Enough for any tree the builders make: depth is bounded (median splits
/// beyond depth 48) and each level pushes at most N - 1 entries.
inline constexpr int kStackSize = 1024;

/// The node array of the tree's layout.
template <class Node, int N>
inline const Node* node_array(const WideBvh<N>& bvh) {
    if constexpr (std::is_same_v<Node, QuantNode<N>>)
        return bvh.qnodes.data();
    else
        return bvh.nodes.data();
}

/// The node test of one traversal: intersect_node, with the fused form's
/// constants made into lanes once (full nodes, where the target has FMA).
template <class Node, int N, bool kSimd>
struct NodeTest {
    static constexpr bool kFusedLanes = kHaveFusedNodeTest && kUseLanes<N, kSimd> && std::is_same_v<Node, WideNode<N>>;
    const NodeRay<N, kSimd>& ray;
    const bool fused;
    const FusedLanesIf<kFusedLanes, N> lanes;

    explicit NodeTest(const NodeRay<N, kSimd>& r) : ray(r), fused(r.fused), lanes(fused_lanes_if<kFusedLanes, N>(r)) {}

    [[gnu::always_inline]] uint32_t operator()(const Node& node, float tmax, float* tnear) const {
        if constexpr (kFusedLanes)
            if (fused) return intersect_node_fused<N>(node, lanes, tmax, tnear);
        return intersect_node<N, kSimd>(node, ray, tmax, tnear);
    }
};

/// A single-ray stack entry. Plain words (no default member initialisers),
/// so the stack is never cleared per ray.
struct StackEntry {
    uint32_t ref;
    float tnear;
};

/// Starts loading a child that will be visited later (a stack entry): the
/// node's box rows, or a leaf's first block. Incoherent rays wait on memory
/// more than on arithmetic, and the load overlaps the nearer siblings' work.
/// Node is the tree's node type (WideNode or QuantNode). Always inlined: GCC
/// 12 takes a function that only prefetches for one without effect and
/// deletes its calls (its mod/ref analysis), so out of line it prefetched
/// nothing.
template <class Node, int N>
[[gnu::always_inline]] inline void prefetch_child(const WideBvh<N>& bvh, ChildRef c) {
    if (c.is_leaf()) {
        // Every line of the leaf's blocks (2.5 lines a block).
        const char* p = reinterpret_cast<const char*>(&bvh.blocks[c.first_block()]);
        const char* end = p + c.block_count() * sizeof(TriangleBlock);
        for (; p < end; p += 64) _mm_prefetch(p, _MM_HINT_T0);
        _mm_prefetch(end - 1, _MM_HINT_T0);
    } else {
        // Every line of the node, its child references included (N = 4: 112
        // bytes at any 16-byte offset, so up to 3 lines).
        const char* p = reinterpret_cast<const char*>(&node_array<Node>(bvh)[c.node()]);
        for (int at = 0; at < int(sizeof(Node)); at += 64) _mm_prefetch(p + at, _MM_HINT_T0);
        _mm_prefetch(p + sizeof(Node) - 1, _MM_HINT_T0);
    }
}
/// The same, for a tree of either layout (packet traversal).
template <int N>
[[gnu::always_inline]] inline void prefetch_child(const WideBvh<N>& bvh, ChildRef c) {
    bvh.quantised() ? prefetch_child<QuantNode<N>>(bvh, c) : prefetch_child<WideNode<N>>(bvh, c);
}

/// Whether a single-ray walk prefetches the children it stacks: always for
/// closest hit; for any hit only in trees beyond the caches
/// (WideBvh::prefetch_any_hit), since an any-hit walk leaves many stacked
/// children unvisited.
template <Query kQuery, int N>
inline bool prefetches_stacked(const WideBvh<N>& bvh) {
    return kQuery == Query::closest || bvh.prefetch_any_hit;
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

/// Pushes the children in `mask` (hit by the node's test, entry distances
/// tnear) and starts loading them; for closest hit the nearest last (an
/// insertion sort). Any-hit neither orders nor drops entries: their
/// distances are not kept.
template <class Node, int N, Query kQuery>
[[gnu::always_inline]] inline void push_children(const WideBvh<N>& bvh, const Node& node, uint32_t mask,
                                                 const float* tnear, StackEntry* stack, int& sp, bool prefetch) {
    const int base = sp;
    for (; mask; mask &= mask - 1) {
        const int j = std::countr_zero(mask);
        const StackEntry e{node.child[j].bits, kQuery == Query::closest ? tnear[j] : 0.0f};
        if (prefetch) prefetch_child<Node>(bvh, node.child[j]);
        int k = sp++;
        if constexpr (kQuery == Query::closest)
            for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
        stack[k] = e;
    }
}

/// A node's test made by the caller before the walk (the instanced walk's
/// gate on a bottom tree's root): the children it hit and their entry
/// distances.
template <int N>
struct TestedNode {
    uint32_t mask;
    alignas(32) float tnear[N];
};

/// Ordered single-ray traversal of the subtree under `start` (the root, or a
/// node where a packet hands its last few rays over): hit children are pushed
/// nearest-last, so the nearest is descended first, and entries beyond the
/// current hit distance are dropped when popped. A hit in [ray.tmin, tmax]
/// is written to `hit` and shrinks tmax; returns whether there was one.
/// With kTested, `start` is an inner node whose test by this test_node
/// `tested` holds (mask non-zero), and the walk goes on from its result.
template <class Node, int N, bool kSimd, Query kQuery, bool kCount, bool kTested>
[[gnu::always_inline]] inline bool walk_nodes(const WideBvh<N>& bvh, ChildRef start,
                                              const NodeTest<Node, N, kSimd>& test_node, const TestedNode<N>* tested,
                                              const LaneRay& block_ray, float& tmax, Hit& hit,
                                              const CounterSink<kCount>& sink) {
    const Node* nodes = node_array<Node>(bvh);
    // A local, not the references, inside the loop: the compiler cannot tell
    // that `hit` does not alias `tmax`, and would keep both in memory.
    // best.t is the current hit distance (tmax while nothing is hit).
    Hit best{tmax, hit.prim, hit.u, hit.v};
    bool found = false;
    StackEntry stack[kStackSize];
    int sp = 0;
    const bool prefetch = prefetches_stacked<kQuery>(bvh);
    ChildRef cur = start;
    if constexpr (kTested) {  // the first node's test is the caller's
        sink.node();
        push_children<Node, N, kQuery>(bvh, nodes[start.node()], tested->mask, tested->tnear, stack, sp, prefetch);
        cur = ChildRef{stack[--sp].ref};
    }
    while (true) {
        sink.node();
        if (!cur.is_leaf()) {
            const Node& node = nodes[cur.node()];
            // The child references' line, loaded with the boxes rather than
            // after their test (a node not prefetched: the nearest child).
            _mm_prefetch(reinterpret_cast<const char*>(node.child), _MM_HINT_T0);
            alignas(32) float tnear[N];
            const uint32_t mask = test_node(node, best.t, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                const uint32_t rest = mask & (mask - 1);
                if (!rest) {
                    cur = node.child[first];
                    continue;
                }
                if constexpr (kQuery == Query::closest) {
                    const int second = std::countr_zero(rest);
                    if (!(rest & (rest - 1))) {  // two children, the commonest case: no sort
                        const bool first_nearer = tnear[first] <= tnear[second];
                        const int near = first_nearer ? first : second, far = first_nearer ? second : first;
                        stack[sp++] = {node.child[far].bits, tnear[far]};
                        prefetch_child<Node>(bvh, node.child[far]);
                        cur = node.child[near];
                        continue;
                    }
                }
                // Any-hit neither orders nor drops entries: their distances are not kept.
                const auto entry = [&](int j) -> float { return kQuery == Query::closest ? tnear[j] : 0.0f; };
                const int base = sp;
                stack[sp++] = {node.child[first].bits, entry(first)};
                if (prefetch) prefetch_child<Node>(bvh, node.child[first]);
                for (uint32_t more = rest; more; more &= more - 1) {
                    const int j = std::countr_zero(more);
                    StackEntry e{node.child[j].bits, entry(j)};
                    if (prefetch) prefetch_child<Node>(bvh, node.child[j]);
                    int k = sp++;
                    if constexpr (kQuery == Query::closest)  // insertion sort: farthest deepest
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = ChildRef{stack[--sp].ref};
                continue;
            }
        } else if (intersect_leaf<N, kSimd, kQuery, kCount>(bvh, cur, block_ray, test_node.ray.box.tmin, best, sink)) {
            found = true;
            if constexpr (kQuery == Query::any) break;
        }
        if constexpr (kQuery == Query::closest)
            while (sp > 0 && stack[sp - 1].tnear > best.t) --sp;
        if (sp == 0) break;
        cur = ChildRef{stack[--sp].ref};
    }
    tmax = best.t;
    if (found) hit = best;
    return found;
}

/// walk_nodes from an untested node.
template <class Node, int N, bool kSimd, Query kQuery, bool kCount>
inline bool traverse_nodes(const WideBvh<N>& bvh, ChildRef start, const NodeRay<N, kSimd>& node_ray,
                           const LaneRay& block_ray, float& tmax, Hit& hit, const CounterSink<kCount>& sink) {
    const NodeTest<Node, N, kSimd> test_node(node_ray);
    return walk_nodes<Node, N, kSimd, kQuery, kCount, false>(bvh, start, test_node, nullptr, block_ray, tmax, hit,
                                                             sink);
}

/// traverse_nodes for the tree's node layout.
template <int N, bool kSimd, Query kQuery, bool kCount>
inline bool traverse_subtree(const WideBvh<N>& bvh, ChildRef start, const NodeRay<N, kSimd>& node_ray,
                             const LaneRay& block_ray, float& tmax, Hit& hit, const CounterSink<kCount>& sink) {
    return bvh.quantised() ? traverse_nodes<QuantNode<N>, N, kSimd, kQuery, kCount>(bvh, start, node_ray, block_ray,
                                                                                    tmax, hit, sink)
                           : traverse_nodes<WideNode<N>, N, kSimd, kQuery, kCount>(bvh, start, node_ray, block_ray,
                                                                                   tmax, hit, sink);
}

}  // namespace raysift::bvh::detail
