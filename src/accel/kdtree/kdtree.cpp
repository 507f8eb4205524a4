// KdTree: leaf triangles in SIMD blocks in leaf order, the single-ray kernels, stats.
#include "accel/kdtree/kdtree.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

#include "accel/frustum_groups.h"
#include "accel/kdtree/frustum.h"
#include "accel/kdtree/packet.h"
#include "accel/kdtree/traversal.h"
#include "accel/kdtree/treelet.h"

namespace raysift::kdtree {

KdTree::KdTree(const Scene& scene, KdLayout layout, std::string kind, float k_traversal, float k_intersect,
               bool simd_leaves, NodeOrder order)
    : bounds_(layout.bounds),
      nodes_(layout.nodes.begin(), layout.nodes.end()),
      references_(layout.refs.size()),
      simd_leaves_(simd_leaves),
      kind_(std::move(kind)),
      k_traversal_(k_traversal),
      k_intersect_(k_intersect),
      scene_triangles_(scene.size()) {
    // Leaves in node order, so the blocks follow the depth-first node layout.
    size_t blocks = 0;
    for (const KdNode& n : nodes_)
        if (n.is_leaf()) blocks += blocks_for(n.ref_count());
    if (blocks * TriangleBlock::kWidth > KdNode::kMaxIndex) throw std::length_error("kd-tree: too many references");
    blocks_.assign(blocks, TriangleBlock::empty());
    uint32_t next = 0;
    for (KdNode& n : nodes_) {
        if (!n.is_leaf()) continue;
        const uint32_t* refs = layout.refs.data() + n.first_ref();
        for (uint32_t i = 0; i < n.ref_count(); ++i)
            blocks_[next + i / TriangleBlock::kWidth].set(int(i % TriangleBlock::kWidth), scene.triangle(refs[i]), refs[i]);
        n = KdNode::leaf(next * TriangleBlock::kWidth, n.ref_count());
        next += blocks_for(n.ref_count());
    }
    if (order == NodeOrder::treelets) nodes_ = treelet_layout(nodes_);
    for (KdNode& n : nodes_)
        if (!n.is_leaf()) n = n.with_empty_children(nodes_[n.left_child()], nodes_[n.left_child() + 1]);
}

uint64_t KdTree::memory_bytes() const {
    return nodes_.size() * sizeof(KdNode) + blocks_.size() * sizeof(TriangleBlock);
}

std::vector<uint32_t> KdTree::prims() const {
    return block_prims(blocks_, references_);
}

TreeShape KdTree::shape() const {
    TreeShape s;
    s.references = references_;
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
    if (!(root_area > 0)) return k_intersect_ * double(references_);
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
            {{"depth", double(s.max_depth)},
             {"average_leaf_depth", s.average_leaf_depth},
             {"inner_nodes", double(s.inner_nodes)},
             {"leaves", double(s.leaves)},
             {"empty_leaves", double(s.empty_leaves)},
             {"refs_per_triangle", double(s.references) / tris},
             {"bytes_per_triangle", double(memory_bytes()) / tris},
             {"sah_cost", sah_cost()},
             {"build_mtris_per_s", build_s > 0 ? double(scene_triangles_) / build_s * 1e-6 : 0.0}}};
}

bool KdTree::has_packets() const {
    return kHavePackets;
}

namespace {

/// A leaf's blocks against one ray, in [tmin, best.t]: folds the nearest hit
/// into `best` and returns the distance beyond which the walk skips cells
/// (the nearest hit so far; -inf ends an any-hit walk).
template <Query kQuery, bool kSimd, bool kCount>
RAYSIFT_LANE_INLINE float test_leaf(const TriangleBlock* blocks, KdNode leaf, const LaneRay& lray, float tmin,
                                    Hit& best, CounterSink<kCount> sink) {
    sink.triangle(leaf.ref_count());
    const TriangleBlock* b = blocks + leaf.first_ref() / TriangleBlock::kWidth;
    if (!intersect_block_run<kSimd, kQuery, true>(b, blocks_for(leaf.ref_count()), lray, tmin, best))
        return best.t;  // cells starting beyond the nearest hit cannot hold a nearer one
    if constexpr (kQuery == Query::any) return -INFINITY;
    return best.t;
}

}  // namespace

template <Query kQuery, bool kCount, bool kSimd>
Hit KdTree::trace_ray(const Ray& ray, CounterSink<kCount> sink, uint32_t start) const {
    Hit hit;
    if (!is_traceable(ray)) return hit;
    TraversalRay tr;
    if (!tr.setup(ray, bounds_)) return hit;
    const LaneRay lray(ray);
    hit.t = ray.tmax;  // the hit so far: its t is the current tmax
    traverse(nodes_.data(), tr, sink, [&](KdNode leaf, float, float) {
        return test_leaf<kQuery, kSimd>(blocks_.data(), leaf, lray, ray.tmin, hit, sink);
    }, start);
    if (!hit.is_hit()) hit = Hit::miss();
    return hit;
}

template <Query kQuery, bool kCount, bool kSimd>
void KdTree::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i) {
        CounterSink<kCount> sink;
        if constexpr (kCount) sink.c = counters + i;
        hits[i] = trace_ray<kQuery, kCount, kSimd>(rays[i], sink);
    }
}

template <Query kQuery>
void KdTree::trace_packets(std::span<const Ray> rays, std::span<Hit> hits) const {
    size_t i = 0;
    if constexpr (kHavePackets) {
        const PacketTree tree{nodes_.data(), blocks_.data(), bounds_};
        for (; i + kPacketWidth <= rays.size(); i += kPacketWidth) {
            if (trace_packet<kQuery>(tree, rays.data() + i, hits.data() + i)) continue;
            for (int k = 0; k < kPacketWidth; ++k) hits[i + k] = trace_ray<kQuery, false, true>(rays[i + k], {});
        }
    }
    for (; i < rays.size(); ++i) hits[i] = trace_ray<kQuery, false, true>(rays[i], {});
}

template <Query kQuery, bool kCount>
void KdTree::trace_frustum(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    if (nodes_.empty()) {
        std::fill(hits.begin(), hits.end(), Hit::miss());
        return;
    }
    for_each_octant_group(rays, hits, counters, [&](std::span<const Ray> group, std::span<Hit> out,
                                                    TraversalCounters* group_counters) {
        KdFrustum frustum;
        TraversalRay tr;
        for (const Ray& r : group)
            if (tr.setup(r, bounds_)) frustum.add(r, tr);
        if (frustum.count == 0) return;  // every ray misses the scene box
        const EntryPoint entry = find_entry_point(nodes_.data(), frustum);
        const auto sink = [&](size_t i) {
            CounterSink<kCount> s;
            if constexpr (kCount) {
                s.c = group_counters + i;
                s.node(entry.levels);  // the search's tests count for every ray of the group
            }
            return s;
        };
        size_t i = 0;
        if constexpr (kHavePackets && !kCount) {
            const PacketTree tree{nodes_.data(), blocks_.data(), bounds_};
            for (; i + kPacketWidth <= group.size(); i += kPacketWidth)
                if (!trace_packet<kQuery>(tree, group.data() + i, out.data() + i, entry.node)) break;
        }
        for (; i < group.size(); ++i)
            out[i] = simd_leaves_ ? trace_ray<kQuery, kCount, true>(group[i], sink(i), entry.node)
                                  : trace_ray<kQuery, kCount, false>(group[i], sink(i), entry.node);
    });
}

void KdTree::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                         TraversalCounters* counters) const {
    if (mode == TraceMode::frustum) {
        dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() { trace_frustum<kQ, kC>(rays, hits, counters); });
        return;
    }
    if (mode == TraceMode::packet && !counters) {
        query == Query::closest ? trace_packets<Query::closest>(rays, hits) : trace_packets<Query::any>(rays, hits);
        return;
    }
    dispatch_kernel(query, counters, [&]<Query kQ, bool kC>() {
        simd_leaves_ ? trace_rays<kQ, kC, true>(rays, hits, counters) : trace_rays<kQ, kC, false>(rays, hits, counters);
    });
}

}  // namespace raysift::kdtree
