// Linear BVH (Karras 2012): radix-sort by Morton code, split each range at the
// highest bit where its first and last codes differ, refit the boxes bottom
// up, then emit the tree depth-first, turning small subtrees into leaves
// where the SAH says so.
//
// The hierarchy needs no node slots: every inner node of a tree over the n
// sorted primitives splits the range between two neighbours, and each of the
// n - 1 split positions belongs to exactly one inner node, so the position
// is the node's index (Karras' numbering). Parallel subtrees therefore write
// disjoint entries, and the tree is the same for any thread count.
#include "accel/bvh/morton_builder.h"

#include <algorithm>
#include <bit>
#include <stdexcept>
#include <vector>

#include "build_memory.h"
#include "core/parallel_invoke.h"
#include "raysift/core/parallel.h"
#include "top_down_builder.h"

namespace raysift::bvh {
namespace {

/// Spreads the low 10 bits of x to every third bit.
uint32_t spread_bits(uint32_t x) {
    x &= 0x3FFu;
    x = (x | (x << 16)) & 0x030000FFu;
    x = (x | (x << 8)) & 0x0300F00Fu;
    x = (x | (x << 4)) & 0x030C30C3u;
    x = (x | (x << 2)) & 0x09249249u;
    return x;
}

/// Ranges larger than this are handled as parallel tasks.
constexpr size_t kParallelRange = 4096;

/// Sorts keys (code << 32 | id, ids ascending on entry) by their 30 code
/// bits: a stable least-significant-digit radix sort, three passes of 10
/// bits, so equal codes keep their id order and the result is the total
/// order of the keys. Each pass counts per fixed chunk, takes the prefix
/// sums in chunk order and scatters per chunk: the same result for any
/// thread count.
void radix_sort_codes(std::vector<uint64_t>& keys) {
    constexpr int kDigitBits = 10, kBuckets = 1 << kDigitBits;
    const size_t n = keys.size(), chunks = (n + detail::kRefChunk - 1) / detail::kRefChunk;
    std::vector<uint64_t> other(n);
    std::vector<uint32_t> offsets(chunks * kBuckets);
    for (int shift = 32; shift < 62; shift += kDigitBits) {
        auto digit = [shift](uint64_t k) { return uint32_t(k >> shift) & (kBuckets - 1); };
        parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
            for (size_t c = lo; c < hi; ++c) {
                uint32_t* count = &offsets[c * kBuckets];
                std::fill(count, count + kBuckets, 0u);
                for (size_t i = c * detail::kRefChunk, e = std::min(n, (c + 1) * detail::kRefChunk); i < e; ++i)
                    ++count[digit(keys[i])];
            }
        });
        uint32_t sum = 0;  // bucket-major, then chunk order: the stable position of each chunk's run
        for (int b = 0; b < kBuckets; ++b)
            for (size_t c = 0; c < chunks; ++c) {
                const uint32_t count = offsets[c * kBuckets + b];
                offsets[c * kBuckets + b] = sum;
                sum += count;
            }
        parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
            for (size_t c = lo; c < hi; ++c) {
                uint32_t* next = &offsets[c * kBuckets];
                for (size_t i = c * detail::kRefChunk, e = std::min(n, (c + 1) * detail::kRefChunk); i < e; ++i)
                    other[next[digit(keys[i])]++] = keys[i];
            }
        });
        keys.swap(other);
    }
}

class LinearBvh {
public:
    LinearBvh(const BuildInput& input, const MortonBuilder::Config& config) : input_(input), config_(config) {}

    BinaryBvh build() {
        BinaryBvh out;
        const size_t n = input_.size();
        if (n == 0) return out;
        sort_by_code();
        if (n > 1) {
            inner_box_ = detail::BuildArray<BBox>(n - 1);
            build_range(0, n);
        }
        emit(out);
        return out;
    }

private:
    /// Codes of the centres in their bounding box, sorted; ids break ties, so the order is total.
    void sort_by_code() {
        const size_t n = input_.size();
        BBox cbox;
        for (const Vec3& c : input_.centers) cbox.extend(c);
        const Vec3 d = cbox.diagonal();
        const Vec3 scale{d.x > 0 ? 1 / d.x : 0, d.y > 0 ? 1 / d.y : 0, d.z > 0 ? 1 / d.z : 0};
        std::vector<uint64_t> keys(n);
        parallel_for(n, detail::kRefChunk, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i)
                keys[i] = (uint64_t(morton_code((input_.centers[i] - cbox.lo) * scale)) << 32) | i;
        });
        radix_sort_codes(keys);
        codes_.resize(n);
        ids_.resize(n);
        parallel_for(n, detail::kRefChunk, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) codes_[i] = uint32_t(keys[i] >> 32), ids_[i] = uint32_t(keys[i]);
        });
    }

    /// The split of [begin, end) (n >= 2): the first position whose code has
    /// the highest differing bit set; the middle where all codes are equal.
    size_t split_of(size_t begin, size_t end) const {
        const uint32_t first = codes_[begin], last = codes_[end - 1];
        if (first == last) return begin + (end - begin) / 2;
        const uint32_t bit = 1u << (31 - std::countl_zero(first ^ last));
        size_t lo = begin, hi = end - 1;  // codes_[lo] lacks the bit, codes_[hi] has it
        while (lo + 1 < hi) {
            const size_t m = (lo + hi) / 2;
            ((codes_[m] & bit) ? hi : lo) = m;
        }
        return hi;
    }

    /// Builds the inner node of [begin, end) (index: its split - 1) and its subtree; returns its box.
    BBox build_range(size_t begin, size_t end) {
        const size_t mid = split_of(begin, end);
        BBox left, right;
        auto build_left = [&] { left = subtree_box(begin, mid); };
        auto build_right = [&] { right = subtree_box(mid, end); };
        if (end - begin > kParallelRange) {
            parallel_invoke(build_left, build_right);
        } else {
            build_left();
            build_right();
        }
        inner_box_[mid - 1] = merge(left, right);
        return inner_box_[mid - 1];
    }

    BBox subtree_box(size_t begin, size_t end) {
        return end - begin == 1 ? input_.boxes[ids_[begin]] : build_range(begin, end);
    }

    /// The box of the range [begin, end), which is a subtree of the hierarchy.
    BBox box_of(size_t begin, size_t end) const {
        if (end - begin == 1) return input_.boxes[ids_[begin]];
        return inner_box_[split_of(begin, end) - 1];
    }

    /// Whether the subtree over [begin, end) is better as one leaf: always
    /// when its codes are equal and it is small enough, else when splitting
    /// it into two leaves would not lower the SAH (the rule of the binned builder).
    bool make_leaf(size_t begin, size_t end, const BBox& box) const {
        const size_t n = end - begin;
        if (n == 1) return true;
        if (n > config_.max_leaf) return false;
        if (codes_[begin] == codes_[end - 1]) return true;
        const size_t mid = split_of(begin, end);
        const float leaf_cost = config_.costs.intersection * detail::leaf_blocks(n, config_.leaf_block);
        const float children = box_of(begin, mid).area() * detail::leaf_blocks(mid - begin, config_.leaf_block) +
                               box_of(mid, end).area() * detail::leaf_blocks(end - mid, config_.leaf_block);
        const float split_cost = config_.costs.traversal + config_.costs.intersection * children / box.area();
        return !(split_cost < leaf_cost);
    }

    /// Writes the tree depth-first, each sibling pair adjacent (the layout of every builder).
    void emit(BinaryBvh& out) const {
        const size_t n = input_.size();
        out.prims.assign(ids_.begin(), ids_.end());
        detail::reserve_output(out.nodes, 2 * n - 1);
        struct Item {
            uint32_t node, begin, end;
        };
        std::vector<Item> stack{{0, 0, uint32_t(n)}};
        out.nodes.emplace_back();
        while (!stack.empty()) {
            const Item it = stack.back();
            stack.pop_back();
            const BBox box = box_of(it.begin, it.end);
            out.nodes[it.node].set_bbox(box);
            if (make_leaf(it.begin, it.end, box)) {
                out.nodes[it.node].index = it.begin;
                out.nodes[it.node].count = it.end - it.begin;
                continue;
            }
            const auto first = static_cast<uint32_t>(out.nodes.size());
            const auto mid = static_cast<uint32_t>(split_of(it.begin, it.end));
            out.nodes[it.node].index = first;
            out.nodes[it.node].count = 0;
            out.nodes.emplace_back();
            out.nodes.emplace_back();
            // Right first onto the stack, so the left subtree follows its pair directly.
            stack.push_back({first + 1, mid, it.end});
            stack.push_back({first, it.begin, mid});
        }
    }

    const BuildInput& input_;
    MortonBuilder::Config config_;
    std::vector<uint32_t> codes_, ids_;   ///< sorted codes and the primitive of each
    detail::BuildArray<BBox> inner_box_;  ///< box of the inner node with split position i + 1
};

}  // namespace

uint32_t morton_code(const Vec3& unit) {
    auto q = [](float f) { return static_cast<uint32_t>(std::clamp(f * 1024.0f, 0.0f, 1023.0f)); };
    return (spread_bits(q(unit.x)) << 2) | (spread_bits(q(unit.y)) << 1) | spread_bits(q(unit.z));
}

BinaryBvh MortonBuilder::build(const BuildInput& input, const Config& config) {
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("Morton builder: max_leaf and leaf_block must be at least 1");
    return LinearBvh(input, config).build();
}

}  // namespace raysift::bvh
