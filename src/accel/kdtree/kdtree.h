// KdTree: a kd-tree over a scene's triangles, in the 8-byte node layout of
// kdtree/node.h, traversed front to back (kdtree/traversal.h). The builders
// (kdtree/simple_builder.h: median and middle splits; kdtree/sah_builder.h:
// Wald & Havran's O(N log N) SAH) produce a KdLayout; the tree copies the
// leaves' triangles in leaf order into blocks of four (geometry/triangle_lanes.h),
// so a leaf's triangles are one contiguous run of memory tested in SIMD.
//
// Registered as kdtree-sah, kdtree-median and kdtree-middle.
#pragma once

#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "geometry/triangle_lanes.h"
#include "accel/kdtree/node.h"

namespace raysift::kdtree {

/// The shape of a built tree, for stats and tests.
struct TreeShape {
    size_t inner_nodes = 0;
    size_t leaves = 0;
    size_t empty_leaves = 0;
    int max_depth = 0;
    double average_leaf_depth = 0;  ///< over non-empty leaves
    size_t references = 0;
};

/// How the nodes lie in memory: the builders' depth-first order (the default),
/// or cache-line treelets (kdtree/treelet.h, the `layout=treelets` parameter,
/// which traced no faster; docs/kdtree.md). The same tree and hits either way.
enum class NodeOrder { depth_first, treelets };

class KdTree final : public Accel {
public:
    /// `kind` names the builder in stats; k_traversal and k_intersect are the
    /// constants the SAH cost figure is reported with; `simd_leaves` picks the
    /// SIMD or the scalar leaf test of single rays.
    KdTree(const Scene& scene, KdLayout layout, std::string kind, float k_traversal, float k_intersect,
           bool simd_leaves = true, NodeOrder order = NodeOrder::depth_first);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    bool has_packets() const override;
    bool has_frustum() const override { return true; }

    const NodeArray& nodes() const { return nodes_; }
    /// Nodes no traversal reaches (the treelet layout's one padding node).
    size_t padding_nodes() const { return nodes_.size() - shape().inner_nodes - shape().leaves; }
    /// The scene triangle of each reference, leaf by leaf.
    std::vector<uint32_t> prims() const;
    const BBox& bounds() const { return bounds_; }
    TreeShape shape() const;
    /// Expected cost of a random ray through the scene box: K_T per inner node
    /// and K_I per reference, each weighted by its cell's area over the root's.
    double sah_cost() const;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount, bool kSimd>
    Hit trace_ray(const Ray& ray, CounterSink<kCount> sink, uint32_t start = 0) const;
    template <Query kQuery, bool kCount, bool kSimd>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;
    template <Query kQuery>
    void trace_packets(std::span<const Ray> rays, std::span<Hit> hits) const;
    /// TraceMode::frustum: each octant's rays start at their entry point (kdtree/frustum.h), in packets or singly.
    template <Query kQuery, bool kCount>
    void trace_frustum(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    BBox bounds_;
    NodeArray nodes_;                ///< a leaf's first reference is its first block times 4
    std::vector<TriangleBlock> blocks_;  ///< the leaves' triangles, each leaf from a block boundary
    size_t references_ = 0;
    bool simd_leaves_ = true;
    std::string kind_;
    float k_traversal_, k_intersect_;
    size_t scene_triangles_;
};

}  // namespace raysift::kdtree

namespace raysift {
/// Registers kdtree-sah, kdtree-median and kdtree-middle.
void register_kdtree(std::vector<AccelInfo>& registry);
}  // namespace raysift
