// The cache-line treelet layout of the kd-tree's nodes: Havran's
// "cache-aligned subtree" layout (Havran, "Heuristic Ray Shooting
// Algorithms", 2000, section 7.4; also van Emde Boas-like layouts of
// Gil & Itai, 1999), fitted to the 8-byte node of node.h. A 64-byte line
// holds 8 nodes, four sibling pairs: a pair and, breadth first, the pairs of
// its children and grandchildren that fit. A ray that descends three levels
// then touches one line where the depth-first layout touches up to three.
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
