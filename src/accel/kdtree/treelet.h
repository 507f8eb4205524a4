// The cache-line treelet layout of the kd-tree's nodes: the cache-aligned
// subtrees of Havran's thesis ("Heuristic Ray Shooting Algorithms", 2000;
// a van Emde Boas-like layout cut at one cache line), fitted to the 8-byte
// node of node.h. A 64-byte line holds 8 nodes, four sibling pairs: a pair,
// then breadth first its children's pairs and a grandchild pair. A ray that
// descends from a pair that opens a line touches one line for three levels
// where the depth-first order may touch three. (Measured no faster than the
// depth-first order, so it is the `layout=treelets` option; docs/kdtree.md.)
//
// The root sits at node 0 and node 1 is an unreachable empty leaf, so every
// sibling pair starts on a 16-byte boundary and no pair straddles a line.
// Only indices change: every node keeps its split or its leaf, so traversal
// visits the same leaves in the same order and returns the same hits.
#pragma once

#include <span>

#include "accel/kdtree/node.h"

namespace raysift::kdtree {

/// Nodes per 64-byte line.
inline constexpr uint32_t kNodesPerLine = 8;

/// The tree of `nodes` (root at 0, children of a node side by side) in the
/// treelet layout; `nodes` may be in any order.
NodeArray treelet_layout(std::span<const KdNode> nodes);

}  // namespace raysift::kdtree
