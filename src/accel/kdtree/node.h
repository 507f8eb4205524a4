// KdNode and KdLayout: the compact kd-tree of Wald's thesis ("Realtime Ray
// Tracing and Interactive Global Illumination", 2004, section 7.1) and of
// pbrt: 8 bytes per node and no bounding boxes in nodes.
//
// An inner node holds its split position (a float) and one 32-bit word with
// the index of its two children, which sit side by side (left at c, right at
// c + 1), two bits that say which of them is an empty leaf (so the traversal
// need not load it) and the split axis in the low two bits. A leaf holds its
// reference count in the first word and the offset of its references in the
// second, with 3 in the low two bits. Nodes are laid out depth first, sibling
// pairs together, so a subtree is one contiguous run of memory.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <new>
#include <stdexcept>
#include <vector>

#include "raysift/core/bbox.h"

namespace raysift::kdtree {

class KdNode {
public:
    static constexpr uint32_t kLeafTag = 3;
    /// Reference offsets have 30 bits.
    static constexpr uint32_t kMaxIndex = (1u << 30) - 1;
    /// Child indices have 28 bits.
    static constexpr uint32_t kMaxNode = (1u << 28) - 1;

    static KdNode inner(int axis, float split, uint32_t left_child) {
        return {std::bit_cast<uint32_t>(split), (left_child << 4) | uint32_t(axis)};
    }
    static KdNode leaf(uint32_t first_ref, uint32_t count) { return {count, (first_ref << 2) | kLeafTag}; }

    bool is_leaf() const { return (word_ & 3u) == kLeafTag; }
    bool is_empty_leaf() const { return is_leaf() && data_ == 0; }
    int axis() const { return int(word_ & 3u); }
    float split() const { return std::bit_cast<float>(data_); }
    uint32_t left_child() const { return word_ >> 4; }
    /// Of an inner node: bit `axis()` of a mask whose 4-bit groups all repeat
    /// the same three bits (one shift: the count is the word's low five bits).
    uint32_t near_side(uint32_t nibble_mask) const { return (nibble_mask >> (word_ & 31u)) & 1u; }
    /// Of an inner node: bit k set when child k (0 left, 1 right) is an empty leaf.
    uint32_t empty_children() const { return (word_ >> 2) & 3u; }
    /// This inner node with its empty-children bits set from its children.
    KdNode with_empty_children(const KdNode& left, const KdNode& right) const {
        const uint32_t bits = (left.is_empty_leaf() ? 1u : 0u) | (right.is_empty_leaf() ? 2u : 0u);
        return {data_, (word_ & ~(3u << 2)) | (bits << 2)};
    }
    uint32_t first_ref() const { return word_ >> 2; }
    uint32_t ref_count() const { return data_; }

    KdNode() = default;

private:
    KdNode(uint32_t data, uint32_t word) : data_(data), word_(word) {}
    uint32_t data_ = 0;  ///< split position bits (inner) or reference count (leaf)
    uint32_t word_ = kLeafTag;
};
static_assert(sizeof(KdNode) == 8, "a kd-tree node is 8 bytes");

/// Allocates on 64-byte boundaries, so a node array's cache lines hold 8 whole nodes.
template <class T>
struct LineAllocator {
    using value_type = T;
    static constexpr std::align_val_t kAlign{64};
    LineAllocator() = default;
    template <class U>
    LineAllocator(const LineAllocator<U>&) {}
    T* allocate(size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), kAlign)); }
    void deallocate(T* p, size_t) { ::operator delete(p, kAlign); }
    friend bool operator==(const LineAllocator&, const LineAllocator&) { return true; }
};
using NodeArray = std::vector<KdNode, LineAllocator<KdNode>>;

/// The flat tree a builder produces: nodes (root at 0) and the leaves'
/// triangle references in one array.
struct KdLayout {
    std::vector<KdNode> nodes{KdNode::leaf(0, 0)};
    std::vector<uint32_t> refs;
    BBox bounds;  ///< the root cell: the bounds of every finite triangle

    /// Writes a leaf with these references into `slot`.
    void set_leaf(uint32_t slot, const uint32_t* first, size_t count) {
        if (refs.size() + count > KdNode::kMaxIndex) throw std::length_error("kd-tree: too many references");
        nodes[slot] = KdNode::leaf(uint32_t(refs.size()), uint32_t(count));
        refs.insert(refs.end(), first, first + count);
    }
    /// Makes `slot` an inner node and returns the index of its (new) left child.
    uint32_t set_inner(uint32_t slot, int axis, float split) {
        const uint32_t c = uint32_t(nodes.size());
        if (c + 2 > KdNode::kMaxNode) throw std::length_error("kd-tree: too many nodes");
        nodes[slot] = KdNode::inner(axis, split, c);
        nodes.resize(c + 2);
        return c;
    }
    /// Places a subtree built on its own (root at its node 0) into `slot`,
    /// appending the rest of its nodes and its references: the same layout a
    /// sequential depth-first build would have written.
    void place(uint32_t slot, const KdLayout& sub) {
        const uint32_t node_base = uint32_t(nodes.size()) - 1;  // sub's node k >= 1 goes to node_base + k
        const uint32_t ref_base = uint32_t(refs.size());
        if (nodes.size() + sub.nodes.size() > KdNode::kMaxNode) throw std::length_error("kd-tree: too many nodes");
        if (refs.size() + sub.refs.size() > KdNode::kMaxIndex) throw std::length_error("kd-tree: too many references");
        auto relocate = [&](KdNode n) {
            return n.is_leaf() ? KdNode::leaf(n.first_ref() + ref_base, n.ref_count())
                               : KdNode::inner(n.axis(), n.split(), n.left_child() + node_base);
        };
        nodes[slot] = relocate(sub.nodes[0]);
        nodes.reserve(nodes.size() + sub.nodes.size() - 1);
        for (size_t k = 1; k < sub.nodes.size(); ++k) nodes.push_back(relocate(sub.nodes[k]));
        refs.insert(refs.end(), sub.refs.begin(), sub.refs.end());
    }
};

}  // namespace raysift::kdtree
