// MotionBvhAccel: ordered single-ray traversal of the motion BVH at the
// ray's time, from the root of the time segment the time falls in. A node
// interpolates its children's linear bounds at the time in N SIMD lanes
// (only children whose time range holds the time take part; Woop, Áfra,
// Benthin, "STBVH", HPG 2017) and tests them with Ize's robust slabs; a
// leaf interpolates its triangles between the two time steps around the
// time as Scene::position_at does and tests them with the lane kernel of
// geometry/triangle_lanes.h. With FMA, the planes at the time are tested
// in bvh8's fused form (bvh/wide_kernels.h). The stack discipline is bvh/wide_kernels.h's
// (hit children pushed nearest-last, two of them ordered by one comparison,
// entries behind the current hit dropped when popped; any-hit rays keep
// child order).
#include <algorithm>
#include <bit>

#include "../bvh/wide_kernels.h"
#include "accel/motion_bvh/motion_bvh.h"
#include "geometry/watertight.h"
#include "raysift/core/ray_time.h"

namespace raysift::motion {
namespace {

using bvh::BoxRay;
using bvh::kFarWidening;

/// The scale of 1/dir for the far planes: at least the widening of
/// bvh/ray_box.h (2 gamma(3), about 3 ulps of 1) plus the rounding of the
/// product itself, rounded up to 8 ulps of 1 (2^-20).
inline constexpr float kFarScale = 1.0f + 0x1p-20f;

/// One ray at one time: the slab test's ray, the lane kernel's ray, and
/// where the time falls among the scene's steps (step k and weight w of
/// Scene::position_at). A ray with tmin >= 0 widens its far distances
/// through inv_far (1/dir times kFarScale): a far distance below 0 misses
/// whether widened or not, one above it grows by more than bvh8's widening,
/// so no box the widened test keeps is lost, and the node test saves three
/// dependent operations. A ray with tmin < 0 widens the far distance after
/// the slab test, as bvh8 does.
/// Its FusedConstants are bvh8's fused form (bvh/wide_kernels.h: a plane's
/// distances one FMA each, with the rounding margins in the constants), for
/// a ray whose constants are finite and whose tmin is not negative.
template <int N>
struct MotionRay : bvh::detail::NodeRay<N, true> {
    LaneRay lane;
    float inv_far[3];
    bool widen_after;
    float time = 0, w = 0;
    uint32_t step = 0;

    MotionRay(const Ray& r, float t, uint32_t steps)
        : bvh::detail::NodeRay<N, true>(r), lane(r), widen_after(!(r.tmin >= 0)), time(t) {
        for (int a = 0; a < 3; ++a) inv_far[a] = widen_after ? this->box.inv_dir[a] : this->box.inv_dir[a] * kFarScale;
        if (steps >= 2) {
            const float f = std::clamp(t, 0.0f, 1.0f) * float(steps - 1);
            step = std::min(uint32_t(f), steps - 2);
            w = f - float(step);
        }
    }
};

template <int N>
inline constexpr bool kLanes = N == 4 || simd::kHave8;

/// The fused test's constants as lanes, made once per ray so that they stay
/// in registers (or one load each) across its node tests.
template <int N>
inline constexpr bool kFusedLanes = kLanes<N>&& bvh::detail::kHaveFusedNodeTest;
template <int N>
using FusedLanes = bvh::detail::FusedLanesIf<kFusedLanes<N>, N>;

/// The ray against every child of `node` at its time (kLinear) or against
/// the start boxes (static boxes); returns the mask of hit children and
/// writes their entry distances to tnear.
template <int N, bool kLinear>
inline uint32_t intersect_node(const MotionBvh<N>& bvh, const MotionNode<N>& node, const MotionRay<N>& r,
                               const FusedLanes<N>& lanes, float tmax, float* tnear) {
    const TimeRows<N>* times = kLinear && node.times != MotionNode<N>::kShared ? &bvh.node_times[node.times] : nullptr;
    if constexpr (kLanes<N>) {
        using L = bvh::detail::Lanes<N>;
        const typename L::V time = L::set1(r.time);
        uint32_t in_time = (1u << N) - 1;
        if (kLinear && times)
            in_time = L::le_mask(L::load(times->rows[kTime0]), time) & L::le_mask(time, L::load(times->rows[kTime1]));
#if defined(__FMA__)
        if (r.fused) {  // near distances never later, far ones never earlier than the planes' exact ones
            typename L::V near[3], far[3];
            for (int a = 0; a < 3; ++a) {
                near[a] = L::load(node.rows[kLo0 + r.near_row[a]]), far[a] = L::load(node.rows[kLo0 + r.far_row[a]]);
                if constexpr (kLinear) {
                    near[a] = L::fmadd(L::load(node.rows[kDelta + r.near_row[a]]), time, near[a]);
                    far[a] = L::fmadd(L::load(node.rows[kDelta + r.far_row[a]]), time, far[a]);
                }
            }
            return bvh::detail::fused_slabs<N>(near, far, lanes, tmax, tnear) & in_time;
        }
#endif
        typename L::V tn = L::set1(r.box.tmin), tf = L::set1(r.widen_after ? tmax : bvh::widen_far(tmax));
        for (int a = 0; a < 3; ++a) {
            auto near = L::load(node.rows[kLo0 + r.near_row[a]]), far = L::load(node.rows[kLo0 + r.far_row[a]]);
            if constexpr (kLinear) {
                // The planes at the time: one fused multiply-add where the target has
                // it (rounded once instead of twice; the 64-ulp widening covers either).
                near = L::fmadd(L::load(node.rows[kDelta + r.near_row[a]]), time, near);
                far = L::fmadd(L::load(node.rows[kDelta + r.far_row[a]]), time, far);
            }
            const auto org = L::set1(r.box.org[a]);
            tn = L::max(L::mul(L::sub(near, org), L::set1(r.box.inv_dir[a])), tn);
            tf = L::min(L::mul(L::sub(far, org), L::set1(r.inv_far[a])), tf);
        }
        if (r.widen_after) tf = L::add(tf, L::mul(L::abs(tf), L::set1(kFarWidening)));
        L::store(tnear, tn);
        return L::le_mask(tn, tf) & in_time;
    } else {
        uint32_t mask = 0;
        for (int j = 0; j < N; ++j) {
            const float u = kLinear ? r.time : 0.0f;
            if (kLinear && times && !(times->rows[kTime0][j] <= r.time && r.time <= times->rows[kTime1][j])) continue;
            float tn = r.box.tmin, tf = tmax;
            for (int a = 0; a < 3; ++a) {
                const float near = node.rows[kLo0 + r.near_row[a]][j] + node.rows[kDelta + r.near_row[a]][j] * u;
                const float far = node.rows[kLo0 + r.far_row[a]][j] + node.rows[kDelta + r.far_row[a]][j] * u;
                tn = bvh::max_ignoring_nan((near - r.box.org[a]) * r.box.inv_dir[a], tn);
                tf = bvh::min_ignoring_nan((far - r.box.org[a]) * r.box.inv_dir[a], tf);
            }
            tnear[j] = tn;
            if (tn <= bvh::widen_far(tf)) mask |= 1u << j;
        }
        return mask;
    }
}

/// Vertex i of lane l of blocks a and b, interpolated with weight w exactly
/// as Scene::position_at does.
inline Vec3 lerp_vertex(const TriangleBlock& a, const TriangleBlock& b, int i, int l, float w) {
    return lerp(a.vertex(i, l), b.vertex(i, l), w);
}

/// W / 4 consecutive blocks interpolated between steps (a at w = 0, b at
/// w = 1) against one ray: the lane kernel on (a (1 - w) + b w) - org,
/// which is the scalar test's arithmetic on Scene::position_at's vertices.
/// A lane whose triangle has zero area at this time is dropped (as the
/// scalar test drops it). Folds the answer into `best`.
template <int W, Query kQuery>
RAYSIFT_LANE_INLINE bool intersect_moving_blocks(const TriangleBlock* a, const TriangleBlock* b, const LaneRay& r,
                                                 float w, float tmin, Hit& best) {
    constexpr int kBlocks = W / TriangleBlock::kWidth;
    const int axis[3] = {r.w.kx, r.w.ky, r.w.kz};
    const float org[3] = {r.ox, r.oy, r.oz};
    const simd::F<W> wa = simd::splat<W>(1.0f - w), wb = simd::splat<W>(w);
    simd::Vertices<W> d;
    simd::F<W>* out[3] = {d.x, d.y, d.z};
    for (int i = 0; i < 3; ++i)
        for (int k = 0; k < 3; ++k)
            out[k][i] = (simd::load_rows<kBlocks>(a, i, axis[k]) * wa + simd::load_rows<kBlocks>(b, i, axis[k]) * wb) -
                        org[k];
    simd::Hits<W> h;
    if (!simd::intersect<W>(d, r.shear<W>(), simd::splat<W>(tmin), simd::splat<W>(best.t), simd::kAll<W>, h))
        return false;
    for (uint32_t m = h.mask; m; m &= m - 1) {
        const int l = std::countr_zero(m);
        const TriangleBlock &ba = a[l / TriangleBlock::kWidth], &bb = b[l / TriangleBlock::kWidth];
        const int lane = l % TriangleBlock::kWidth;
        if (is_degenerate(lerp_vertex(ba, bb, 0, lane, w), lerp_vertex(ba, bb, 1, lane, w),
                          lerp_vertex(ba, bb, 2, lane, w)))
            h.mask &= ~(1u << l);
    }
    return take_hit<kQuery, W>(h, [a](int l) { return block_prim(a, l); }, best);
}

/// Blocks a (step k) and b (step k + 1), `blocks` of them, at the ray's time.
template <Query kQuery>
inline bool intersect_moving_run(const TriangleBlock* a, const TriangleBlock* b, uint32_t blocks,
                                 const LaneRay& ray, float w, float tmin, Hit& best) {
    bool changed = false;
    uint32_t k = 0;
    if constexpr (simd::kHave8)
        for (; k + 2 <= blocks; k += 2)
            if (intersect_moving_blocks<8, kQuery>(a + k, b + k, ray, w, tmin, best)) {
                changed = true;
                if constexpr (kQuery == Query::any) return true;
            }
    for (; k < blocks; ++k)
        if (intersect_moving_blocks<4, kQuery>(a + k, b + k, ray, w, tmin, best)) {
            changed = true;
            if constexpr (kQuery == Query::any) return true;
        }
    return changed;
}

/// Vertex i of the four triangles of `ib` at steps k and k + 1 (the step
/// the ray's time falls in), as rows by axis: ak[axis] and bk[axis], lane l
/// the vertex of triangle l. Each vertex's two steps are 24 adjacent bytes
/// (MotionBvh::vertices): two unaligned loads of four floats, (x y z x') and
/// (z x' y' z'), and two 4x4 transposes.
RAYSIFT_LANE_INLINE void gather_vertex(const float* vertices, const IndexBlock& ib, int i, size_t steps, uint32_t step,
                                       __m128 ak[3], __m128 bk[3]) {
    __m128 lo[4], hi[4];
    for (int l = 0; l < 4; ++l) {
        const float* p = vertices + (size_t(ib.v[i][l]) * steps + step) * 3;
        lo[l] = _mm_loadu_ps(p);
        hi[l] = _mm_loadu_ps(p + 2);
    }
    _MM_TRANSPOSE4_PS(lo[0], lo[1], lo[2], lo[3]);
    _MM_TRANSPOSE4_PS(hi[0], hi[1], hi[2], hi[3]);
    ak[0] = lo[0], ak[1] = lo[1], ak[2] = lo[2];
    bk[0] = hi[1], bk[1] = hi[2], bk[2] = hi[3];
}

/// The scalar vertex v of triangle l of `ib` at the ray's time, as Scene::position_at places it.
inline Vec3 indexed_vertex(const float* vertices, const IndexBlock& ib, int v, int l, size_t steps, uint32_t step,
                           float w) {
    const float* p = vertices + (size_t(ib.v[v][l]) * steps + step) * 3;
    return lerp(Vec3{p[0], p[1], p[2]}, Vec3{p[3], p[4], p[5]}, w);
}

/// W / 4 IndexBlocks at the ray's time: their vertices at steps k and k + 1
/// gathered straight into lanes (empty lanes gather the NaN vertex) and
/// interpolated as intersect_moving_blocks does, then the lane kernel; a hit
/// lane whose triangle has zero area at this time is dropped.
template <int W, Query kQuery>
RAYSIFT_LANE_INLINE bool intersect_indexed_blocks(const float* vertices, const IndexBlock* ib, size_t steps,
                                                  uint32_t step, const LaneRay& r, float w, float tmin, Hit& best) {
    const int axis[3] = {r.w.kx, r.w.ky, r.w.kz};
    const float org[3] = {r.ox, r.oy, r.oz};
    const simd::F<W> wa = simd::splat<W>(1.0f - w), wb = simd::splat<W>(w);
    simd::Vertices<W> d;
    simd::F<W>* out[3] = {d.x, d.y, d.z};
    for (int i = 0; i < 3; ++i) {
        simd::F<W> a[3], b[3];
        __m128 a0[3], b0[3];
        gather_vertex(vertices, ib[0], i, steps, step, a0, b0);
        if constexpr (W == 4) {
            for (int k = 0; k < 3; ++k) a[k] = simd::F<4>(a0[k]), b[k] = simd::F<4>(b0[k]);
        } else {
            __m128 a1[3], b1[3];
            gather_vertex(vertices, ib[1], i, steps, step, a1, b1);
            for (int k = 0; k < 3; ++k)
                a[k] = simd::F<8>(_mm256_set_m128(a1[k], a0[k])), b[k] = simd::F<8>(_mm256_set_m128(b1[k], b0[k]));
        }
        for (int k = 0; k < 3; ++k) out[k][i] = (a[axis[k]] * wa + b[axis[k]] * wb) - org[k];
    }
    simd::Hits<W> h;
    if (!simd::intersect<W>(d, r.shear<W>(), simd::splat<W>(tmin), simd::splat<W>(best.t), simd::kAll<W>, h))
        return false;
    for (uint32_t m = h.mask; m; m &= m - 1) {
        const int l = std::countr_zero(m);
        const IndexBlock& blk = ib[l / 4];
        if (is_degenerate(indexed_vertex(vertices, blk, 0, l % 4, steps, step, w),
                          indexed_vertex(vertices, blk, 1, l % 4, steps, step, w),
                          indexed_vertex(vertices, blk, 2, l % 4, steps, step, w)))
            h.mask &= ~(1u << l);
    }
    return take_hit<kQuery, W>(h, [ib](int l) { return ib[l / 4].prim[l % 4]; }, best);
}

/// An indexed leaf (one or two IndexBlocks) at the ray's time.
template <int N, Query kQuery>
inline bool intersect_indexed_leaf(const MotionBvh<N>& bvh, MotionRef leaf, const MotionRay<N>& r, Hit& best) {
    const IndexBlock* ib = &bvh.index_blocks[leaf.first_block()];
    const float* vertices = bvh.vertices.data();
    const size_t steps = bvh.time_steps;
    if constexpr (simd::kHave8)
        if (leaf.blocks() == 2)
            return intersect_indexed_blocks<8, kQuery>(vertices, ib, steps, r.step, r.lane, r.w, r.box.tmin, best);
    bool changed = false;
    for (uint32_t k = 0; k < leaf.blocks(); ++k)
        if (intersect_indexed_blocks<4, kQuery>(vertices, ib + k, steps, r.step, r.lane, r.w, r.box.tmin, best)) {
            changed = true;
            if constexpr (kQuery == Query::any) return true;
        }
    return changed;
}

/// The ray against a leaf at its time (kMoving) or against its one step.
template <int N, bool kMoving, Query kQuery, bool kCount>
inline bool intersect_leaf(const MotionBvh<N>& bvh, MotionRef ref, const MotionRay<N>& r, Hit& best,
                           const CounterSink<kCount>& sink) {
    if (kMoving && bvh.indexed) {
        if constexpr (kCount)
            for (uint32_t k = 0; k < ref.blocks(); ++k)
                for (uint32_t p : bvh.index_blocks[ref.first_block() + k].prim) sink.triangle(p != kInvalidPrim);
        return intersect_indexed_leaf<N, kQuery>(bvh, ref, r, best);
    }
    const MotionLeaf& leaf = bvh.leaves[ref.index()];
    const TriangleBlock* blk = &bvh.blocks[leaf.first_block];
    if constexpr (kCount)
        for (uint32_t k = 0; k < leaf.blocks; ++k)
            for (uint32_t p : blk[k].prim) sink.triangle(p != kInvalidPrim);
    if constexpr (!kMoving) {
        return intersect_block_run<true, kQuery>(blk, leaf.blocks, r.lane, r.box.tmin, best);
    } else {
        const TriangleBlock* a = blk + (r.step - leaf.first_step) * leaf.blocks;
        return intersect_moving_run<kQuery>(a, a + leaf.blocks, leaf.blocks, r.lane, r.w, r.box.tmin, best);
    }
}

struct StackEntry {
    uint32_t ref;
    float tnear;
};
constexpr int kStackSize = 1024;

template <int N>
inline void prefetch_child(const MotionBvh<N>& bvh, MotionRef c) {
    if (c.is_leaf()) {
        if (bvh.indexed) {
            const char* p = reinterpret_cast<const char*>(&bvh.index_blocks[c.first_block()]);
            _mm_prefetch(p, _MM_HINT_T0);
            if (c.blocks() > 1) _mm_prefetch(p + sizeof(IndexBlock), _MM_HINT_T0);
        } else {
            _mm_prefetch(reinterpret_cast<const char*>(&bvh.leaves[c.index()]), _MM_HINT_T0);
        }
        return;
    }
    const char* p = reinterpret_cast<const char*>(&bvh.nodes[c.index()]);
    for (size_t line = 0; line < sizeof(MotionNode<N>) / 64; ++line) _mm_prefetch(p + 64 * line, _MM_HINT_T0);
}

template <int N, bool kLinear, bool kMoving, Query kQuery, bool kCount>
Hit trace_ray(const MotionBvh<N>& bvh, const Ray& ray, float time, TraversalCounters* counters) {
    Hit best;
    if (!is_traceable(ray) || bvh.segments.empty()) return best;
    best.t = ray.tmax;
    const CounterSink<kCount> sink{counters};
    const MotionRay<N> r(ray, time, bvh.time_steps);
    const FusedLanes<N> lanes = bvh::detail::fused_lanes_if<kFusedLanes<N>, N>(r);
    bool found = false;
    StackEntry stack[kStackSize];
    int sp = 0;
    size_t segment = 0;  // the first whose range holds the time (time is in [0, 1])
    while (segment + 1 < bvh.segments.size() && time > bvh.segments[segment].t1) ++segment;
    MotionRef cur = bvh.segments[segment].root;
    while (true) {
        sink.node();
        if (!cur.is_leaf()) {
            const MotionNode<N>& node = bvh.nodes[cur.index()];
            alignas(32) float tnear[N];
            uint32_t mask = intersect_node<N, kLinear>(bvh, node, r, lanes, best.t, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = node.child[first];
                    continue;
                }
                if (!(mask & (mask - 1))) {  // two: the nearer next, the farther pushed (no insertion loop)
                    const int second = std::countr_zero(mask);
                    const bool swap = kQuery == Query::any || tnear[second] <= tnear[first];
                    const int next = swap ? second : first, later = swap ? first : second;
                    stack[sp++] = {node.child[later].bits, tnear[later]};
                    prefetch_child(bvh, node.child[later]);
                    cur = node.child[next];
                    continue;
                }
                const int base = sp;
                stack[sp++] = {node.child[first].bits, tnear[first]};
                prefetch_child(bvh, node.child[first]);
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    const StackEntry e{node.child[j].bits, tnear[j]};
                    prefetch_child(bvh, node.child[j]);
                    int k = sp++;
                    if constexpr (kQuery == Query::closest)  // insertion sort: farthest deepest
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = MotionRef{stack[--sp].ref};
                continue;
            }
        } else if (intersect_leaf<N, kMoving, kQuery, kCount>(bvh, cur, r, best, sink)) {
            found = true;
            if constexpr (kQuery == Query::any) break;
        }
        while (sp > 0 && stack[sp - 1].tnear > best.t) --sp;
        if (sp == 0) break;
        cur = MotionRef{stack[--sp].ref};
    }
    return found ? best : Hit::miss();
}

template <int N, bool kLinear, bool kMoving>
void trace_rays(const MotionBvh<N>& bvh, Query query, std::span<const Ray> rays, std::span<const float> times,
                std::span<Hit> hits, TraversalCounters* counters) {
    dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() {
        for (size_t i = 0; i < rays.size(); ++i)
            hits[i] = trace_ray<N, kLinear, kMoving, kQ, kC>(bvh, rays[i], kMoving ? ray_time(times, i) : 0.0f,
                                                             kC ? counters + i : nullptr);
    });
}

}  // namespace

template <int N>
MotionBvhAccel<N>::MotionBvhAccel(const Scene& scene, const MotionOptions& options)
    : scene_triangles_(scene.size()), bvh_(MotionBvh<N>::build(scene, options)) {}

template <int N>
uint64_t MotionBvhAccel<N>::memory_bytes() const {
    return bvh_.nodes.size() * sizeof(MotionNode<N>) + bvh_.node_times.size() * sizeof(TimeRows<N>) +
           bvh_.leaves.size() * sizeof(MotionLeaf) +
           bvh_.blocks.size() * sizeof(TriangleBlock) + bvh_.index_blocks.size() * sizeof(IndexBlock) +
           bvh_.vertices.size() * sizeof(float) + bvh_.segments.size() * sizeof(TimeSegment);
}

template <int N>
AccelStats MotionBvhAccel<N>::stats() const {
    const double tris = double(scene_triangles_);
    AccelStats s{build_ms(), memory_bytes(), {}};
    s.figures = {{"width", double(N)},
                 {"inner_nodes", double(bvh_.nodes.size())},
                 {"leaves", double(bvh_.leaf_count)},
                 {"binary_depth", double(bvh_.depth)},
                 {"time_steps", double(bvh_.time_steps)},
                 {"linear_bounds", bvh_.linear ? 1.0 : 0.0},
                 {"indexed_leaves", bvh_.indexed ? 1.0 : 0.0},
                 {"temporal_splits", double(bvh_.temporal_splits)},
                 {"time_segments", double(bvh_.segments.size())},
                 {"refs_per_triangle", tris > 0 ? double(bvh_.references) / tris : 0.0},
                 {"bytes_per_triangle", tris > 0 ? double(memory_bytes()) / tris : 0.0},
                 {"sah_cost", bvh_.sah_cost}};
    return s;
}

template <int N>
void MotionBvhAccel<N>::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                                    TraversalCounters* counters) const {
    trace_rays<N, false, false>(bvh_, query, rays, {}, hits, counters);
}

template <int N>
void MotionBvhAccel<N>::trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays,
                                       std::span<const float> times, std::span<Hit> hits,
                                       TraversalCounters* counters) const {
    if (bvh_.time_steps < 2)
        trace_chunk(query, mode, rays, hits, counters);
    else if (bvh_.linear)
        trace_rays<N, true, true>(bvh_, query, rays, times, hits, counters);
    else
        trace_rays<N, false, true>(bvh_, query, rays, times, hits, counters);
}

template class MotionBvhAccel<4>;
template class MotionBvhAccel<8>;

namespace {

std::unique_ptr<Accel> make_motion_bvh(const Scene& scene, const AccelConfig& config) {
    config.require_known({"temporal-splits", "bounds", "width", "leaves", "collapse", "segments"});
    MotionOptions options;
    options.temporal_splits = config.flag("temporal-splits", true);
    options.shutter_boxes = config.choice("bounds", "linear", {"linear", "shutter"}) == "shutter";
    options.indexed_leaves = config.choice("leaves", "indexed", {"indexed", "blocks"}) == "indexed";
    options.sah_collapse = config.choice("collapse", "sah", {"sah", "greedy"}) == "sah";
    options.segments = config.choice("segments", "4", {"2", "4"}) == "4" ? 4 : 2;
    options.bins = config.quality == Quality::low ? 8 : config.quality == Quality::high ? 32 : 16;
    if (config.choice("width", "8", {"4", "8"}) == "4") return std::make_unique<MotionBvhAccel<4>>(scene, options);
    return std::make_unique<MotionBvhAccel<8>>(scene, options);
}

}  // namespace

void register_motion_bvh(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(AccelInfo{
        .name = "motion-bvh",
        .description = "8-wide motion-blur BVH: linear bounds interpolated per ray, STBVH temporal splits by a motion "
                       "SAH, four time segments, an SAH collapse, leaves interpolated at the ray's time (width=4, "
                       "temporal-splits=off, bounds=shutter, leaves=blocks, segments=2, collapse=greedy)",
        .factory = make_motion_bvh,
        .capabilities = {.counts_traversal = true, .has_packets = false, .motion = true}});
    info.add_variant("no-temporal-splits", {.params = {{"temporal-splits", "off"}}});
    info.add_variant("shutter-bounds", {.params = {{"bounds", "shutter"}}});
    info.add_variant("width-4", {.params = {{"width", "4"}}});
    info.add_variant("block-leaves", {.params = {{"leaves", "blocks"}}});
}

}  // namespace raysift::motion
