// The treelet layout of the kd-tree's nodes (see treelet.h).
#include "accel/kdtree/treelet.h"

#include <algorithm>

namespace raysift::kdtree {
namespace {

/// A sibling pair still to place: the children of `parent` (index in the
/// input), whose copy at `placed_parent` in the output gets their new index.
struct PendingPair {
    uint32_t parent;
    uint32_t placed_parent;
};

}  // namespace

NodeArray treelet_layout(std::span<const KdNode> nodes) {
    NodeArray out;
    if (nodes.empty()) return out;
    out.reserve(nodes.size() + 1);
    out.push_back(nodes[0]);
    if (nodes[0].is_leaf()) return out;
    out.push_back(KdNode::leaf(0, 0));  // padding: pairs start at even indices
    // `line` holds, breadth first, the pairs the current line may still take;
    // those it cannot take start treelets of their own, depth first (`later`).
    std::vector<PendingPair> line, later{{0, 0}};
    size_t line_next = 0;
    while (line_next < line.size() || !later.empty()) {
        if (out.size() % kNodesPerLine == 0) {
            // A new line: what the last one could not take waits, the first of it on top.
            later.insert(later.end(), line.rbegin(), line.rend() - ptrdiff_t(line_next));
            line.clear();
            line_next = 0;
        }
        PendingPair p;
        if (line_next < line.size()) {
            p = line[line_next++];
        } else {
            p = later.back();
            later.pop_back();
        }
        const KdNode parent = nodes[p.parent];
        const uint32_t first = uint32_t(out.size());
        if (first + 2 > KdNode::kMaxNode) throw std::length_error("kd-tree: too many nodes");
        out[p.placed_parent] = KdNode::inner(parent.axis(), parent.split(), first);
        for (uint32_t k = 0; k < 2; ++k) {
            const uint32_t child = parent.left_child() + k;
            out.push_back(nodes[child]);  // an inner node's child index is set when its children are placed
            if (!nodes[child].is_leaf()) line.push_back({child, first + k});
        }
    }
    return out;
}

}  // namespace raysift::kdtree
