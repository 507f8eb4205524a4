// The traversal of the two-level structure (accel/instanced.h): a ray
// walks each group's quantised wide top level (top_level.h; Ize's robust
// slab test), is carried into a placement's object space by its inverse map
// (interpolated at the ray's time where it moves) and handed to the
// geometry's own structure. Compiled at every kernel level (docs/isa.md),
// each level installing its copy, so the top level runs 8 lanes wide with
// AVX2 in a build that dispatches, as in a native one.
#include <algorithm>
#include <bit>

#include "accel/instance/two_level.h"
#include "raysift/core/parallel.h"
#include "raysift/core/ray_time.h"

namespace raysift {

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
    const bvh::detail::NodeRay<instance::kGateWidth, true> gate_ray(local);
    alignas(32) float tnear[instance::kGateWidth];
    if (!bvh::detail::intersect_node(gates_[object].node, gate_ray, local.tmax, tnear)) return false;
    Hit h;
    bottoms_[object]->trace_serial(query, {&local, 1}, {&h, 1});
    if (!h.is_hit() || (query == Query::closest && !instance::instance_precedes(h.t, inst, h.prim, best.hit, best.ids)))
        return false;
    best = {h, {inst, object}};
    return query == Query::any;
}

bool InstancedAccel::trace_level(uint32_t group, Query query, const Ray& ray, float time, uint32_t leaf_base,
                                 Best& best) const {
    const Level& level = levels_[group];
    if (level.nodes.empty()) return false;
    const instance::TopRay top_ray(ray);
    const instance::TopNode* nodes = level.nodes.data();
    bvh::detail::StackEntry stack[bvh::detail::kStackSize];
    int sp = 0;
    uint32_t cur = 0;  // the root
    while (true) {
        if (!instance::TopRef::is_leaf(cur)) {
            const instance::TopNode& node = nodes[cur];
            alignas(32) float tnear[instance::kTopWidth];
            uint32_t mask = instance::intersect_top_node(node, top_ray, best.hit.t, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = node.child[first];
                    continue;
                }
                // Closest hit: the nearest child descended first, the farthest deepest
                // on the stack (insertion sort); any hit: in slot order.
                const int base = sp;
                stack[sp++] = {node.child[first], tnear[first]};
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    const bvh::detail::StackEntry e{node.child[j], tnear[j]};
                    int k = sp++;
                    if (query == Query::closest)
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = stack[--sp].ref;
                continue;
            }
        } else {
            const uint32_t end = instance::TopRef::first(cur) + instance::TopRef::count(cur);
            for (uint32_t i = instance::TopRef::first(cur); i < end; ++i)
                if (trace_record(level, i, query, ray, top_ray.box, time, leaf_base, best)) return true;
        }
        while (sp > 0 && stack[sp - 1].tnear > best.hit.t) --sp;
        if (sp == 0) return false;
        cur = stack[--sp].ref;
    }
}

InstancedAccel::Best InstancedAccel::trace_ray(Query query, const Ray& ray, float time) const {
    Best best;
    if (!is_traceable(ray)) return best;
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
