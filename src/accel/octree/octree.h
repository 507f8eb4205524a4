// Octree: a cube-like box split at its centre into eight children wherever
// it holds more than max_leaf triangles (so the tree is deep where triangles
// are dense and shallow where they are sparse), traversed by the parametric
// algorithm of Revelles, Ureña and Lastra, "An Efficient Parametric
// Algorithm for Octree Traversal", WSCG 2000: the ray's slab parameters of
// a node give those of its children by halving (no point location), and the
// children it crosses are visited front to back by a small state machine.
//
// Build: depth-first (deterministic), triangles inserted by the SAT test of
// geometry/triangle_box_overlap.h with a margin. A node is split while it
// holds more than max_leaf triangles, above max_depth, and only when the
// split pays and fits: by the surface area heuristic (MacDonald and Booth,
// "Heuristics for ray tracing using space subdivision", 1990) a child has a
// quarter of its parent's area, so the split must leave fewer than four
// references per triangle of the node; and the references its children
// receive must fit the subtree's share of a reference budget (Config::
// reference_budget), shared among children in proportion to their
// references. So the tree holds at most reference_budget x n references
// and the build takes O(reference_budget x n x max_depth) on any input.
// Traversal: O(nodes crossed + triangles in the leaves), stopping at the
// first leaf that holds the closest hit.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "raysift/accel/accel.h"

namespace raysift::octree {

/// An octree node: an inner node's eight children are consecutive, in the
/// order of the bits x = 4, y = 2, z = 1 (bit set: upper half on that axis).
struct OctreeNode {
    static constexpr uint32_t kInner = 0xFFFFFFFFu;
    uint32_t first = 0;  ///< inner: index of the first child; leaf: first reference
    uint32_t count = 0;  ///< leaf: number of references; kInner for an inner node

    bool is_leaf() const { return count != kInner; }
};
static_assert(sizeof(OctreeNode) == 8, "octree nodes are two words");

class Octree final : public Accel {
public:
    struct Config {
        /// A node with more triangles than this is split: small leaves, as each
        /// costs only one 8-byte node (docs/grids.md).
        int max_leaf = 8;
        /// Deepest level: 2^-16 of the scene's extent is below any shared scene's detail.
        int max_depth = 16;
        /// References the tree may hold, per triangle. A split spends the
        /// budget by the copies it makes, and its children share what is left
        /// in proportion to their references (as the spatial-split BVH shares
        /// its split budget), so references multiply at most this much along
        /// any path. On the shared scenes the tree holds 5 to 8 references per
        /// triangle and 32 changes their triangle tests by 1.5 % at most (16:
        /// 8 % on Crytek Sponza); coplanar stacks and hundreds of triangles
        /// meeting at a point stop here instead of at 2 million (docs/octree.md).
        double reference_budget = 32;
        bool mailbox = true;
        /// Cell triangles through the lane kernel (kernel=simd) or the scalar test (kernel=scalar).
        bool simd = true;
    };

    Octree(const Scene& scene, const Config& config);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    const std::vector<OctreeNode>& nodes() const { return nodes_; }
    const std::vector<uint32_t>& refs() const { return refs_; }
    const BBox& bounds() const { return bounds_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount, class Box>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;
    void build(uint32_t node, const BBox& box, std::vector<uint32_t> ids, int depth, double allowance);
    /// The triangles `ids` of the node `box` that overlap each of its children (with the margin).
    std::array<std::vector<uint32_t>, 8> distribute(const BBox& box, std::span<const uint32_t> ids) const;

    Config config_;
    BBox bounds_;
    float abs_margin_ = 0;
    int depth_ = 0;
    size_t budget_leaves_ = 0;  ///< leaves made because a split would overrun the reference budget
    std::vector<Triangle> triangles_;
    std::vector<OctreeNode> nodes_;
    std::vector<uint32_t> refs_;
};

/// Registers "octree".
void register_octree(std::vector<AccelInfo>& registry);

}  // namespace raysift::octree
