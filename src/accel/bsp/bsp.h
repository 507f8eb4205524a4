// bsp: a general binary space partitioning tree over triangles, after Ize,
// Wald and Parker, "Ray Tracing with the BSP Tree" (IEEE RT 2008). Split
// planes have any position and orientation; the candidates of a node are
// the planes of a few of its triangles, their edge planes (through an edge,
// perpendicular to the triangle) and axis-aligned planes through their
// vertices, plus binned planes of every candidate orientation at the larger
// nodes. The SAH weighs each side by the exact surface area of its convex
// cell (Polytope). A triangle is clipped to the cells it enters, so deeper
// planes see only the part of it in the cell.
//
// Nodes are 24 bytes: the plane as four floats (an axis-aligned plane keeps
// just its offset and is traversed as a kd-tree node), the child pair's
// index, and the kind. Traversal is front to back with an explicit stack.
//
// Robustness: the plane distance of a ray is computed in double with a
// bound on its rounding error; a cell is visited over its interval widened
// by that bound, and a triangle enters every child whose closed half-space
// its (clipped) polygon touches, with a margin above the rounding of the
// clipping. So a hit point of a triangle is always inside the interval of a
// leaf that holds the triangle, and no hit is lost.
//
// --param keys: traversal_cost=F, intersection_cost=F (SAH costs),
// max_depth=N (1..60), max_leaf=N (forced split above this size, 1..64),
// orientations=on|off (off: axis-aligned candidates only, a kd-tree built
// with the same SAH), max_refs=F (references per triangle at most, 1..16),
// kernel=simd|scalar.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/bbox.h"
#include "geometry/triangle_lanes.h"

namespace raysift::bsp {

inline constexpr int kMaxDepth = 60;

struct BspNode {
    float plane[4];  ///< n.x n.y n.z d: below (n.p < d) is the first child; an axis plane keeps d only
    uint32_t index;  ///< inner: the first of the two adjacent children; leaf: first triangle slot
    uint32_t info;   ///< bits 0-1: plane kind (0-2: axis x/y/z, 3: general); bit 2: leaf; bits 3-31: count

    static constexpr uint32_t kGeneral = 3, kLeafBit = 4;
    bool is_leaf() const { return info & kLeafBit; }
    uint32_t kind() const { return info & 3u; }
    uint32_t count() const { return info >> 3; }
};
static_assert(sizeof(BspNode) == 24);

struct BspOptions {
    float traversal_cost = 1.0f;
    float intersection_cost = 0.33f;  // the kd-tree's ratio: a traversal step costs three triangle tests
    int max_depth = 40;
    uint32_t max_leaf = 16;
    bool orientations = true;  ///< off: axis-aligned candidates only
    bool simd = true;
    /// References may grow to this many per triangle: each subtree gets its share of the budget,
    /// and a split that would exceed it makes a leaf.
    float max_refs_per_triangle = 4.0f;
};

/// The built tree before its leaves are laid out as triangle blocks.
struct BspLayout {
    BBox bounds;
    std::vector<BspNode> nodes;   ///< nodes[0] is the root
    std::vector<uint32_t> refs;   ///< leaf i's triangles are refs[index .. index + count)
    size_t general_nodes = 0;     ///< inner nodes with an arbitrary plane
    double sah_cost = 0;          ///< with the exact cell areas, relative to the root cell
};

BspLayout build_bsp(const Scene& scene, const BspOptions& options);

class BspTree final : public Accel {
public:
    BspTree(const Scene& scene, const BspOptions& options);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;
    const std::vector<BspNode>& nodes() const { return nodes_; }
    /// The scene ids of the triangles the leaves hold, once per reference.
    std::vector<uint32_t> prims() const;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount, bool kSimd>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;
    template <Query kQuery, bool kCount, bool kSimd>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    BBox bounds_;
    std::vector<BspNode> nodes_;
    std::vector<TriangleBlock> blocks_;
    size_t references_ = 0, general_nodes_ = 0, scene_triangles_ = 0;
    double sah_cost_ = 0;
    double coord_scale_ = 0;  ///< largest |x| + |y| + |z| of the scene box's corners
    bool simd_ = true;
};

}  // namespace raysift::bsp

namespace raysift {

/// Adds bsp to the registry.
void register_bsp(std::vector<AccelInfo>& registry);

}  // namespace raysift
