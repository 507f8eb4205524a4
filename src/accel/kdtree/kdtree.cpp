// KdTree: leaf triangles in reference order, the single-ray kernels, stats.
#include "raysift/accel/kdtree/kdtree.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "raysift/accel/kdtree/packet.h"
#include "raysift/accel/kdtree/traversal.h"

namespace raysift::kdtree {

KdTree::KdTree(const Scene& scene, KdLayout layout, std::string kind, float k_traversal, float k_intersect)
    : bounds_(layout.bounds),
      nodes_(std::move(layout.nodes)),
      prims_(std::move(layout.refs)),
      kind_(std::move(kind)),
      k_traversal_(k_traversal),
      k_intersect_(k_intersect),
      scene_triangles_(scene.size()) {
    triangles_.resize(prims_.size());
    for (size_t i = 0; i < prims_.size(); ++i) triangles_[i] = scene.triangle(prims_[i]);
}

uint64_t KdTree::memory_bytes() const {
    return nodes_.size() * sizeof(KdNode) + prims_.size() * sizeof(uint32_t) + triangles_.size() * sizeof(Triangle);
}

TreeShape KdTree::shape() const {
    TreeShape s;
    s.references = prims_.size();
    double depth_sum = 0;
    std::vector<std::pair<uint32_t, int>> stack{{0, 0}};
    while (!stack.empty()) {
        auto [index, depth] = stack.back();
        stack.pop_back();
        const KdNode& n = nodes_[index];
        if (n.is_leaf()) {
            ++s.leaves;
            s.max_depth = std::max(s.max_depth, depth);
            if (n.ref_count() == 0) {
                ++s.empty_leaves;
            } else {
                depth_sum += depth;
            }
            continue;
        }
        ++s.inner_nodes;
        stack.push_back({n.left_child() + 1, depth + 1});
        stack.push_back({n.left_child(), depth + 1});
    }
    const size_t full = s.leaves - s.empty_leaves;
    s.average_leaf_depth = full ? depth_sum / double(full) : 0.0;
    return s;
}

double KdTree::sah_cost() const {
    const double root_area = bounds_.area();
    if (!(root_area > 0)) return k_intersect_ * double(prims_.size());
    double cost = 0;
    std::vector<std::pair<uint32_t, BBox>> stack{{0, bounds_}};
    while (!stack.empty()) {
        auto [index, cell] = stack.back();
        stack.pop_back();
        const KdNode& n = nodes_[index];
        const double weight = cell.area() / root_area;
        if (n.is_leaf()) {
            cost += weight * k_intersect_ * n.ref_count();
            continue;
        }
        cost += weight * k_traversal_;
        BBox left = cell, right = cell;
        left.hi[n.axis()] = n.split();
        right.lo[n.axis()] = n.split();
        stack.push_back({n.left_child(), left});
        stack.push_back({n.left_child() + 1, right});
    }
    return cost;
}

AccelStats KdTree::stats() const {
    const TreeShape s = shape();
    const double tris = double(std::max<size_t>(scene_triangles_, 1));
    const double build_s = build_ms() / 1000.0;
    return {build_ms(),
            memory_bytes(),
            {{"max depth", double(s.max_depth)},
             {"average leaf depth", s.average_leaf_depth},
             {"inner nodes", double(s.inner_nodes)},
             {"leaves", double(s.leaves)},
             {"empty leaves", double(s.empty_leaves)},
             {"references per triangle", double(s.references) / tris},
             {"bytes per triangle", double(memory_bytes()) / tris},
             {"SAH cost", sah_cost()},
             {"build Mtris/s", build_s > 0 ? double(scene_triangles_) / build_s * 1e-6 : 0.0}}};
}

bool KdTree::has_packets() const {
    return kHavePackets;
}

template <Query kQuery, bool kCount>
Hit KdTree::trace_ray(const Ray& ray, CounterSink<kCount> sink) const {
    Hit hit;
    if (!is_traceable(ray)) return hit;
    TraversalRay tr;
    if (!tr.setup(ray, bounds_)) return hit;
    const WatertightRay wray(ray);
    float tmax = ray.tmax;
    traverse(nodes_.data(), tr, sink, [&](KdNode leaf, float, float) {
        const uint32_t first = leaf.first_ref(), end = first + leaf.ref_count();
        sink.triangle(leaf.ref_count());
        TriangleHit th;
        for (uint32_t i = first; i < end; ++i) {
            if (!intersect_triangle(wray, triangles_[i], ray.tmin, tmax, th)) continue;
            hit = {th.t, prims_[i], th.u, th.v};
            if constexpr (kQuery == Query::any) return -INFINITY;
            tmax = th.t;
        }
        return tmax;  // cells starting beyond the nearest hit cannot hold a nearer one
    });
    return hit;
}

template <Query kQuery, bool kCount>
void KdTree::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i) {
        CounterSink<kCount> sink;
        if constexpr (kCount) sink.c = counters + i;
        hits[i] = trace_ray<kQuery, kCount>(rays[i], sink);
    }
}

template <Query kQuery>
void KdTree::trace_packets(std::span<const Ray> rays, std::span<Hit> hits) const {
    size_t i = 0;
    if constexpr (kHavePackets) {
        const PacketTree tree{nodes_.data(), triangles_.data(), prims_.data(), bounds_};
        for (; i + kPacketWidth <= rays.size(); i += kPacketWidth) {
            if (trace_packet<kQuery>(tree, rays.data() + i, hits.data() + i)) continue;
            for (int k = 0; k < kPacketWidth; ++k) hits[i + k] = trace_ray<kQuery, false>(rays[i + k], {});
        }
    }
    for (; i < rays.size(); ++i) hits[i] = trace_ray<kQuery, false>(rays[i], {});
}

void KdTree::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                         TraversalCounters* counters) const {
    const bool closest = query == Query::closest;
    if (counters) {
        closest ? trace_rays<Query::closest, true>(rays, hits, counters)
                : trace_rays<Query::any, true>(rays, hits, counters);
    } else if (mode == TraceMode::packet) {
        closest ? trace_packets<Query::closest>(rays, hits) : trace_packets<Query::any>(rays, hits);
    } else {
        closest ? trace_rays<Query::closest, false>(rays, hits, nullptr)
                : trace_rays<Query::any, false>(rays, hits, nullptr);
    }
}

}  // namespace raysift::kdtree
