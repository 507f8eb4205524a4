// The traversal of the two-level structure (accel/instanced.h): a ray
// walks each group's wide top level (top_level.h: quantised planes, or
// float ones where the level places groups; Ize's robust slab test), tests
// a leaf's placements four at a time (carried into their spaces against
// their geometries' boxes, or against their boxes at the ray's time where
// they move), is carried into each placement that passes by its inverse
// map (interpolated at the ray's time where it moves), gated by the
// geometry's cover boxes and handed to the geometry's own structure (a
// bvh8's traversal inline, gated by its own root node). Compiled at every kernel level (docs/isa.md),
// each level installing its copy, so the top level runs 8 lanes wide with
// AVX2 in a build that dispatches, as in a native one.
#include <algorithm>
#include <bit>
#include <type_traits>

#include "accel/instance/two_level.h"
#include "raysift/core/parallel.h"
#include "raysift/core/ray_time.h"

namespace raysift {
namespace {

/// A bvh8 bottom's single-ray trace (its trace_serial, WideBvhAccel's
/// trace_ray) walked inline, on the node ray carried into its space: its
/// root's test is the gate (no lane ray is made for a ray it rejects), and
/// the walk descends from that test's result.
template <class Node, Query kQuery>
bool trace_wide(const bvh::WideBvh<instance::kGateWidth>& tree, const Ray& local,
                const bvh::detail::NodeRay<instance::kGateWidth, true>& node_ray, Hit& hit) {
    constexpr int N = instance::kGateWidth;
    const bvh::detail::NodeTest<Node, N, true> test_node(node_ray);
    bvh::detail::TestedNode<N> root;
    root.mask = test_node(bvh::detail::node_array<Node>(tree)[0], local.tmax, root.tnear);
    if (!root.mask || !is_traceable(local)) return false;
    const LaneRay lane_ray(local);
    float tmax = local.tmax;
    return bvh::detail::walk_nodes<Node, N, true, kQuery, false, true>(tree, bvh::ChildRef::inner(0), test_node, &root,
                                                                       lane_ray, tmax, hit, CounterSink<false>{});
}

template <Query kQuery>
bool trace_wide(const bvh::WideBvh<instance::kGateWidth>& tree, const Ray& local,
                const bvh::detail::NodeRay<instance::kGateWidth, true>& node_ray, Hit& hit) {
    return tree.quantised() ? trace_wide<bvh::QuantNode<instance::kGateWidth>, kQuery>(tree, local, node_ray, hit)
                            : trace_wide<bvh::WideNode<instance::kGateWidth>, kQuery>(tree, local, node_ray, hit);
}

/// Ize's robust slabs for four boxes at once (as bvh::detail::intersect_node),
/// each lane its box's near and far planes per axis and its ray's origin and
/// 1/dir: the lanes whose box the ray meets within [tmin, tmax].
uint32_t meets_four(const __m128 near_plane[3], const __m128 far_plane[3], const __m128 org[3], const __m128 inv[3],
                    float tmin, float tmax) {
    __m128 tn = _mm_set1_ps(tmin), tf = _mm_set1_ps(tmax);
    for (int a = 0; a < 3; ++a) {
        tn = _mm_max_ps(_mm_mul_ps(_mm_sub_ps(near_plane[a], org[a]), inv[a]), tn);  // tn when the product is NaN
        tf = _mm_min_ps(_mm_mul_ps(_mm_sub_ps(far_plane[a], org[a]), inv[a]), tf);
    }
    tf = _mm_add_ps(tf, _mm_mul_ps(_mm_andnot_ps(_mm_set1_ps(-0.0f), tf), _mm_set1_ps(bvh::kFarWidening)));
    return uint32_t(_mm_movemask_ps(_mm_cmple_ps(tn, tf)));
}

}  // namespace

uint32_t InstancedAccel::leaf_candidates(const Record* records, int n, const Ray& ray, float tmax, bool plain) const {
    // Lanes past n repeat record 0 and are masked out.
    const Record* rec[4];
    for (int l = 0; l < 4; ++l) rec[l] = &records[l < n ? l : 0];
    uint32_t forced = 0;  // moving and group records: their own tests decide
    if (!plain)
        for (int l = 0; l < n; ++l) forced |= uint32_t((rec[l]->object & (kGroupBit | kMovingBit)) != 0) << l;
    // Column k of each map row, one record per lane; the map's arithmetic
    // as Affine::ray's (no contraction), so the carried ray is its ray.
    __m128 org[3], inv[3];
    for (int row = 0; row < 3; ++row) {
        __m128 c0 = _mm_loadu_ps(rec[0]->to_object.m[row].data()), c1 = _mm_loadu_ps(rec[1]->to_object.m[row].data());
        __m128 c2 = _mm_loadu_ps(rec[2]->to_object.m[row].data()), c3 = _mm_loadu_ps(rec[3]->to_object.m[row].data());
        _MM_TRANSPOSE4_PS(c0, c1, c2, c3);
        const auto times = [](__m128 c, float f) { return _mm_mul_ps(c, _mm_set1_ps(f)); };
        org[row] = _mm_add_ps(
            _mm_add_ps(_mm_add_ps(times(c0, ray.org.x), times(c1, ray.org.y)), times(c2, ray.org.z)), c3);
        const __m128 dir = _mm_add_ps(_mm_add_ps(times(c0, ray.dir.x), times(c1, ray.dir.y)), times(c2, ray.dir.z));
        inv[row] = _mm_div_ps(_mm_set1_ps(1.0f), dir);
    }
    // The geometries' boxes, one per lane (group records read geometry 0's: forced anyway).
    __m128 lo[4], hi[4];
    for (int l = 0; l < 4; ++l) {
        const Gate& g = gates_[rec[l]->object & kGroupBit ? 0 : rec[l]->object & kIndexMask];
        lo[l] = _mm_load_ps(g.lo), hi[l] = _mm_load_ps(g.hi);
    }
    _MM_TRANSPOSE4_PS(lo[0], lo[1], lo[2], lo[3]);
    _MM_TRANSPOSE4_PS(hi[0], hi[1], hi[2], hi[3]);
    // The near plane by the sign of each lane's 1/dir.
    __m128 near_plane[3], far_plane[3];
    for (int a = 0; a < 3; ++a)
        near_plane[a] = _mm_blendv_ps(lo[a], hi[a], inv[a]), far_plane[a] = _mm_blendv_ps(hi[a], lo[a], inv[a]);
    const uint32_t met = meets_four(near_plane, far_plane, org, inv, ray.tmin, tmax);
    return (met | forced) & ((1u << n) - 1);
}

uint32_t InstancedAccel::moving_candidates(const Level& level, uint32_t first, int n, const bvh::BoxRay& ray,
                                           float time, float tmax) const {
    // Per lane its record's boxes at open and close (lanes past n repeat the first, masked out).
    __m128 lo0[4], hi0[4], lo1[4], hi1[4];
    uint32_t still = 0;  // no boxes at the ray's time: trace_record carries them
    for (int l = 0; l < 4; ++l) {
        const uint32_t i = first + uint32_t(l < n ? l : 0);
        still |= uint32_t(!(level.records[i].object & kMovingBit)) << l;
        const instance::MotionMaps& m = level.motion[i];
        lo0[l] = _mm_setr_ps(m.open_box.lo.x, m.open_box.lo.y, m.open_box.lo.z, 0.0f);
        hi0[l] = _mm_setr_ps(m.open_box.hi.x, m.open_box.hi.y, m.open_box.hi.z, 0.0f);
        lo1[l] = _mm_setr_ps(m.close_box.lo.x, m.close_box.lo.y, m.close_box.lo.z, 0.0f);
        hi1[l] = _mm_setr_ps(m.close_box.hi.x, m.close_box.hi.y, m.close_box.hi.z, 0.0f);
    }
    _MM_TRANSPOSE4_PS(lo0[0], lo0[1], lo0[2], lo0[3]);
    _MM_TRANSPOSE4_PS(hi0[0], hi0[1], hi0[2], hi0[3]);
    _MM_TRANSPOSE4_PS(lo1[0], lo1[1], lo1[2], lo1[3]);
    _MM_TRANSPOSE4_PS(hi1[0], hi1[1], hi1[2], hi1[3]);
    // instance::meets_box_at, lane-parallel: the box at the ray's time (the
    // same products and sums), then the robust slab test on the parent's ray.
    const __m128 s = _mm_set1_ps(1.0f - time), t = _mm_set1_ps(time);
    __m128 near_plane[3], far_plane[3], org[3], inv[3];
    for (int a = 0; a < 3; ++a) {
        const __m128 lo = _mm_add_ps(_mm_mul_ps(lo0[a], s), _mm_mul_ps(lo1[a], t));
        const __m128 hi = _mm_add_ps(_mm_mul_ps(hi0[a], s), _mm_mul_ps(hi1[a], t));
        org[a] = _mm_set1_ps(ray.org[a]), inv[a] = _mm_set1_ps(ray.inv_dir[a]);
        near_plane[a] = ray.near_hi[a] ? hi : lo, far_plane[a] = ray.near_hi[a] ? lo : hi;
    }
    const uint32_t met = meets_four(near_plane, far_plane, org, inv, ray.tmin, tmax);
    return (met | still) & ((1u << n) - 1);
}

bool InstancedAccel::trace_record(const Level& level, uint32_t i, Query query, const Ray& ray,
                                  const bvh::BoxRay& box_ray, float time, uint32_t leaf_base, Best& best) const {
    const Record& rec = level.records[i];
    Ray local;
    if (rec.object & kMovingBit) {
        // The map at the ray's time, inverted per ray (as the reference does), where the box at that time is met.
        const instance::MotionMaps& m = level.motion[i];
        if (!instance::meets_box_at(m, box_ray, time, best.hit.t)) return false;
        local = Affine::lerp(m.open, m.close, time).inverse().ray(ray);
    } else {
        local = rec.to_object.ray(ray);
    }
    local.tmax = std::min(ray.tmax, best.hit.t);
    const uint32_t inst = leaf_base + rec.leaf_offset;
    const uint32_t object = rec.object & kIndexMask;
    if (rec.object & kGroupBit) return trace_level(object, query, local, time, inst, best);
    const Gate& gate = gates_[object];
    const bvh::detail::NodeRay<instance::kGateWidth, true> gate_ray(local);
    Hit h;
    if (gate.tree) {
        if (!(query == Query::closest ? trace_wide<Query::closest>(*gate.tree, local, gate_ray, h)
                                      : trace_wide<Query::any>(*gate.tree, local, gate_ray, h)))
            return false;
    } else {
        alignas(32) float tnear[instance::kGateWidth];
        if (!bvh::detail::intersect_node(gate.node, gate_ray, local.tmax, tnear)) return false;
        bottoms_[object]->trace_serial(query, {&local, 1}, {&h, 1});
    }
    if (!h.is_hit() || (query == Query::closest && !instance::instance_precedes(h.t, inst, h.prim, best.hit, best.ids)))
        return false;
    best = {h, {inst, object}};
    return query == Query::any;
}

bool InstancedAccel::trace_level(uint32_t group, Query query, const Ray& ray, float time, uint32_t leaf_base,
                                 Best& best) const {
    const Level& level = levels_[group];
    // A ray carried to infinite or NaN terms stays so below (and finds no
    // hit there); it is stopped here, before it meets a float-plane node's
    // unused slot, which only finite terms miss.
    if (level.empty() || !is_traceable(ray)) return false;
    const instance::TopRay top_ray(ray);
    const bool full = !level.full.empty();
    bvh::detail::StackEntry stack[bvh::detail::kStackSize];
    int sp = 0;
    uint32_t cur = 0;  // the root
    while (true) {
        if (!instance::TopRef::is_leaf(cur)) {
            alignas(32) float tnear[instance::kTopWidth];
            const uint32_t node = cur;
            uint32_t mask = full ? bvh::detail::intersect_node(level.full[node], top_ray, best.hit.t, tnear)
                                 : instance::intersect_top_node(level.nodes[node], top_ray, best.hit.t, tnear);
            // The node's child refs, either layout (a ChildRef is its 32 bits).
            static_assert(sizeof(bvh::ChildRef) == sizeof(uint32_t) && std::is_standard_layout_v<bvh::ChildRef>);
            const uint32_t* refs =
                full ? reinterpret_cast<const uint32_t*>(level.full[node].child) : level.nodes[node].child;
            const auto child = [&](int j) { return refs[j]; };
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = child(first);
                    continue;
                }
                // Closest hit: the nearest child descended first, the farthest deepest
                // on the stack (insertion sort); any hit: in slot order.
                const int base = sp;
                stack[sp++] = {child(first), tnear[first]};
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    const bvh::detail::StackEntry e{child(j), tnear[j]};
                    int k = sp++;
                    if (query == Query::closest)
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = stack[--sp].ref;
                continue;
            }
        } else {
            const uint32_t first = instance::TopRef::first(cur), end = first + instance::TopRef::count(cur);
            // A lone placement is entered directly; the others of a leaf pass
            // leaf_candidates (or moving_candidates where placements move) first.
            if (end - first == 1) {
                if (trace_record(level, first, query, ray, top_ray.box, time, leaf_base, best)) return true;
            } else {
                for (uint32_t i = first; i < end; i += 4) {
                    const int n = int(std::min(end - i, 4u));
                    uint32_t m = level.motion.empty() ? leaf_candidates(&level.records[i], n, ray, best.hit.t, !full)
                                                      : moving_candidates(level, i, n, top_ray.box, time, best.hit.t);
                    for (; m; m &= m - 1)
                        if (trace_record(level, i + std::countr_zero(m), query, ray, top_ray.box, time, leaf_base,
                                         best))
                            return true;
                }
            }
        }
        while (sp > 0 && stack[sp - 1].tnear > best.hit.t) --sp;
        if (sp == 0) return false;
        cur = stack[--sp].ref;
    }
}

InstancedAccel::Best InstancedAccel::trace_ray(Query query, const Ray& ray, float time) const {
    Best best;  // an untraceable ray is stopped by trace_level
    best.hit.t = ray.tmax;  // the window's end: a first hit at exactly tmax is taken (its prim beats kInvalidPrim)
    trace_level(scene_.root, query, ray, time, 0, best);
    if (!best.hit.is_hit()) best = Best{};
    return best;
}

void InstancedAccel::trace_rays(const InstancedAccel& accel, Query query, std::span<const Ray> rays,
                                std::span<const float> times, std::span<Hit> hits,
                                std::span<InstanceHit> instance_hits) {
    for (size_t i = 0; i < rays.size(); ++i) {
        const Best b = accel.trace_ray(query, rays[i], ray_time(times, i));
        hits[i] = b.hit;
        if (!instance_hits.empty())
            instance_hits[i] = b.ids;
        else if (accel.options_.flat_prim_ids && b.hit.is_hit())
            hits[i].prim = uint32_t(accel.first_flat_prim_[b.ids.inst] + b.hit.prim);
    }
}

void instance::install_traversal() {
    installed_trace_rays = &InstancedAccel::trace_rays;
}

}  // namespace raysift
