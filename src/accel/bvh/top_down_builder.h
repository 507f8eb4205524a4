// The skeleton shared by raysift's top-down BVH builders (binned SAH, sweep
// SAH): primitive references, deterministic parallel recursion and the final
// depth-first node order. A builder supplies only its split rule.
//
// Determinism for any thread count: a subtree owns its primitive range, so
// parallel subtrees never share a write, and each node takes the slots of
// its two children from one atomic counter. Where a node lands in the slot
// array depends on the workers; the tree does not, since a final pass packs
// the nodes depth-first. The slots in use stay one dense prefix of the array
// (2n - 1 long, the most any tree over n primitives needs), so a build
// touches only the memory of the nodes it makes.
//
// Memory: the reference and slot arrays are left uninitialised and backed by
// 2 MB pages where the system allows (as Embree's allocator does), because
// on a virtual machine the first touch of 4 KB pages costs as much as a
// binning pass.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <span>
#include <vector>

#include "build_memory.h"
#include "accel/bvh/binary_bvh.h"
#include "core/parallel_invoke.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh::detail {

/// A primitive as a builder sees it: box, centre and id (40 bytes, partitioned in place).
struct PrimRef {
    BBox box;
    Vec3 center;
    uint32_t id;
};

/// What a split rule returns: the left part is refs[0, mid); mid == 0 makes a leaf.
struct Split {
    size_t mid = 0;
    BBox left, right;      ///< boxes of the two parts
    BBox left_c, right_c;  ///< boxes of their centres
};

/// The boxes of refs[0, mid) and refs[mid, n), for split rules that do not know them.
inline Split measure_split(std::span<const PrimRef> refs, size_t mid) {
    Split s;
    s.mid = mid;
    for (size_t i = 0; i < refs.size(); ++i) {
        if (i < mid) {
            s.left.extend(refs[i].box), s.left_c.extend(refs[i].center);
        } else {
            s.right.extend(refs[i].box), s.right_c.extend(refs[i].center);
        }
    }
    return s;
}

/// Splits at the median centre along the widest centre axis: depth log2(n)
/// whatever the input, the fallback that bounds every tree's depth.
inline Split median_split(std::span<PrimRef> refs, const BBox& cbox) {
    const int axis = cbox.largest_axis();
    const size_t mid = refs.size() / 2;
    std::nth_element(refs.begin(), refs.begin() + mid, refs.end(), [axis](const PrimRef& a, const PrimRef& b) {
        return a.center[axis] < b.center[axis] || (a.center[axis] == b.center[axis] && a.id < b.id);
    });
    return measure_split(refs, mid);
}

/// Beyond this depth every builder splits at the median, so traversal stacks stay small.
inline constexpr int kMedianDepth = 48;
/// Subtrees larger than this are built as parallel tasks.
inline constexpr size_t kParallelSubtree = 2048;
/// References per chunk of the parallel passes over all of them.
inline constexpr size_t kRefChunk = 1 << 14;

/// Leaf cost in units of intersection cost: primitives are tested `block` at a time.
inline float leaf_blocks(size_t n, uint32_t block) {
    return float((n + block - 1) / block);
}

/// The box and centre box of all n references, with ref(i) writing reference
/// i: per fixed chunk, merged in chunk order (min/max is exact, so any order
/// would give the same boxes), in the same pass that writes the references.
template <class WriteRef>
void write_and_bound_refs(size_t n, const WriteRef& ref, BBox& box, BBox& cbox) {
    const size_t chunks = (n + kRefChunk - 1) / kRefChunk;
    std::vector<BBox> boxes(chunks), cboxes(chunks);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c)
            for (size_t i = c * kRefChunk, e = std::min(n, (c + 1) * kRefChunk); i < e; ++i) {
                const PrimRef& r = ref(i);
                boxes[c].extend(r.box), cboxes[c].extend(r.center);
            }
    });
    for (size_t c = 0; c < chunks; ++c) box.extend(boxes[c]), cbox.extend(cboxes[c]);
}

template <class SplitRule>
class TopDownBuilder {
public:
    TopDownBuilder(const BuildInput& input, SplitRule& rule) : rule_(rule), refs_(input.size()) {
        auto ref = [&](size_t i) -> const PrimRef& {
            return refs_[i] = {input.boxes[i], input.centers[i], static_cast<uint32_t>(i)};
        };
        write_and_bound_refs(input.size(), ref, box_, cbox_);
    }
    /// Over references made by the caller (a leaf then names their ids),
    /// with the box and the centre box of them all.
    TopDownBuilder(BuildArray<PrimRef>&& refs, const BBox& box, const BBox& cbox, SplitRule& rule)
        : rule_(rule), refs_(std::move(refs)), box_(box), cbox_(cbox) {}
    BinaryBvh build() {
        BinaryBvh out;
        const size_t n = refs_.size();
        if (n == 0) return out;
        slots_ = BuildArray<Bvh2Node>(2 * n - 1);  // only the slots the tree uses are ever written
        build_node(0, 0, n, box_, cbox_, 0);
        reserve_output(out.prims, n);
        out.prims.resize(n);
        parallel_for(n, kRefChunk, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) out.prims[i] = refs_[i].id;
        });
        pack(out);
        return out;
    }

private:
    void build_node(size_t slot, size_t begin, size_t end, const BBox& box, const BBox& cbox, int depth) {
        Bvh2Node& node = *new (&slots_[slot]) Bvh2Node;
        node.set_bbox(box);
        const size_t n = end - begin;
        std::span<PrimRef> refs(refs_.data() + begin, n);
        Split s;
        if (n > 1) s = depth >= kMedianDepth ? median_split(refs, cbox) : rule_.split(refs, box, cbox);
        if (s.mid == 0 || s.mid >= n) {
            node.index = static_cast<uint32_t>(begin);
            node.count = static_cast<uint32_t>(n);
            leaves_.fetch_add(1, std::memory_order_relaxed);
            return;
        }
        const size_t children = next_slot_.fetch_add(2, std::memory_order_relaxed);
        node.index = static_cast<uint32_t>(children);
        node.count = 0;
        auto left = [&] { build_node(children, begin, begin + s.mid, s.left, s.left_c, depth + 1); };
        auto right = [&] { build_node(children + 1, begin + s.mid, end, s.right, s.right_c, depth + 1); };
        if (n > kParallelSubtree) {
            parallel_invoke(left, right);
        } else {
            left();
            right();
        }
    }

    /// Copies the reachable slots depth-first, each sibling pair adjacent.
    void pack(BinaryBvh& out) const {
        out.nodes.clear();
        reserve_output(out.nodes, 2 * leaves_.load() - 1);  // a binary tree with L leaves has 2L - 1 nodes
        out.nodes.push_back(slots_[0]);
        struct Item {
            uint32_t old_index, new_index;
        };
        std::vector<Item> stack{{0, 0}};
        while (!stack.empty()) {
            Item it = stack.back();
            stack.pop_back();
            const Bvh2Node& old = slots_[it.old_index];
            if (old.is_leaf()) continue;
            const auto first = static_cast<uint32_t>(out.nodes.size());
            out.nodes.push_back(slots_[old.index]);
            out.nodes.push_back(slots_[old.index + 1]);
            out.nodes[it.new_index].index = first;
            // Right first onto the stack, so the left subtree follows its pair directly.
            stack.push_back({old.index + 1, first + 1});
            stack.push_back({old.index, first});
        }
    }

    SplitRule& rule_;
    BuildArray<PrimRef> refs_;
    BBox box_, cbox_;  ///< of all references
    BuildArray<Bvh2Node> slots_;
    std::atomic<size_t> leaves_{0};
    std::atomic<size_t> next_slot_{1};  ///< the first free slot (0 is the root's)
};

}  // namespace raysift::bvh::detail
