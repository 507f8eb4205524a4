// Bvh2: ordered single-ray traversal of the binary BVH (closest and any hit).
#include "accel/bvh/bvh2.h"
#include "geometry/watertight.h"

#include "accel/bvh/ray_box.h"

namespace raysift::bvh {

Bvh2::Bvh2(const Scene& scene, const BvhOptions& options)
    : options_(options), bvh_(build_binary(scene, options)), scene_triangles_(scene.size()) {
    triangles_.resize(bvh_.prims.size());
    for (size_t i = 0; i < bvh_.prims.size(); ++i) triangles_[i] = scene.triangle(bvh_.prims[i]);
}

uint64_t Bvh2::memory_bytes() const {
    return bvh_.nodes.size() * sizeof(Bvh2Node) + bvh_.prims.size() * sizeof(uint32_t) +
           triangles_.size() * sizeof(Triangle);
}

AccelStats Bvh2::stats() const {
    const size_t leaves = bvh_.leaf_count(), refs = triangles_.size(), tris = scene_triangles_;
    AccelStats s{build_ms(), memory_bytes(), {}};
    s.figures = {{"inner_nodes", double(bvh_.nodes.size() - leaves)},
                 {"leaves", double(leaves)},
                 {"depth", double(bvh_.depth())},
                 {"refs_per_leaf", leaves ? double(refs) / double(leaves) : 0.0},
                 {"refs_per_triangle", tris ? double(refs) / double(tris) : 0.0},
                 {"bytes_per_triangle", tris ? double(memory_bytes()) / double(tris) : 0.0},
                 {"build_mtris_per_s", build_ms() > 0 ? double(tris) / (build_ms() * 1e3) : 0.0},
                 {"sah_cost", bvh_.sah_cost()}};
    return s;
}

template <Query kQuery, bool kCount>
Hit Bvh2::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    Hit hit;
    if (!is_traceable(ray) || bvh_.empty()) return hit;
    const CounterSink<kCount> sink{counters};
    const BoxRay box_ray(ray);
    const WatertightRay tri_ray(ray);
    float tmax = ray.tmax, tnear;
    const Bvh2Node* nodes = bvh_.nodes.data();
    if (!intersect_box(box_ray, nodes[0].lo, nodes[0].hi, tmax, tnear)) return hit;
    Bvh2Walk walk;
    while (true) {
        const Bvh2Node& node = nodes[walk.cur];
        sink.node();
        if (node.is_leaf()) {
            TriangleHit th{};
            for (uint32_t i = node.index, end = node.index + node.count; i < end; ++i) {
                sink.triangle();
                if (intersect_triangle(tri_ray, triangles_[i], ray.tmin, tmax, th) &&
                    (kQuery == Query::any || precedes(th.t, bvh_.prims[i], tmax, hit.prim))) {
                    tmax = th.t;
                    hit = {th.t, bvh_.prims[i], th.u, th.v};
                    if constexpr (kQuery == Query::any) return hit;
                }
            }
        } else if (walk.descend(nodes, node, box_ray, tmax)) {
            continue;
        }
        // The next subtree that may still hold a nearer hit.
        if (!walk.pop(tmax)) break;
    }
    return hit;
}

template <Query kQuery, bool kCount>
void Bvh2::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i)
        hits[i] = trace_ray<kQuery, kCount>(rays[i], kCount ? counters + i : nullptr);
}

void Bvh2::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                       TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQuery, bool kCount>() {
        trace_rays<kQuery, kCount>(rays, hits, kCount ? counters : nullptr);
    });
}

}  // namespace raysift::bvh
