// BinaryBvh: a binary bounding volume hierarchy with 32-byte nodes, the
// output of every raysift BVH builder and the input of the wide layouts.
//
// A node is its box (lo, hi) plus two words: an inner node's children are the
// adjacent pair nodes[index], nodes[index + 1]; a leaf (count > 0) holds the
// primitives prims[index .. index + count). Node 0 is the root. Builders lay
// the nodes out in depth-first order with each sibling pair together, so a
// traversal that descends reads memory mostly forwards.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "raysift/core/bbox.h"

namespace raysift::bvh {

struct Bvh2Node {
    Vec3 lo;
    uint32_t index = 0;  ///< first child (inner) or first primitive slot (leaf)
    Vec3 hi;
    uint32_t count = 0;  ///< 0 for an inner node, else the number of primitives

    bool is_leaf() const { return count != 0; }
    BBox bbox() const { return {lo, hi}; }
    void set_bbox(const BBox& b) { lo = b.lo, hi = b.hi; }
};
static_assert(sizeof(Bvh2Node) == 32, "a binary node is half a cache line");

/// The costs of the surface area heuristic. The defaults are the usual
/// convention for ranking trees (traversal 1, intersection 1).
struct SahCosts {
    float traversal = 1.0f;
    float intersection = 1.0f;
};

struct BinaryBvh {
    std::vector<Bvh2Node> nodes;  ///< nodes[0] is the root; empty for an empty input
    std::vector<uint32_t> prims;  ///< primitive ids, referenced by leaf ranges

    bool empty() const { return nodes.empty(); }
    /// Greatest number of nodes on a path from the root to a leaf (a lone leaf has depth 1).
    uint32_t depth() const;
    size_t leaf_count() const;
    /// SAH cost: sum over inner nodes of traversal * area + over leaves of
    /// intersection * count * area, divided by the root's area.
    double sah_cost(const SahCosts& costs = {}) const;
    /// The children of a wide node over inner node `bin`, as the collapse of
    /// Wald, Benthin and Boulos (IRT 2008) picks them: from bin's two
    /// children, the inner child of largest area opened until there are
    /// `width`. Writes them to kids (room for `width`) and returns how many.
    int open_largest_children(uint32_t bin, int width, uint32_t* kids) const;
};

/// The primitive-agnostic input of a builder: one box and one centre per
/// primitive (the centre need not be the box centre, e.g. a triangle centroid).
struct BuildInput {
    std::span<const BBox> boxes;
    std::span<const Vec3> centers;
    size_t size() const { return boxes.size(); }
};

}  // namespace raysift::bvh
