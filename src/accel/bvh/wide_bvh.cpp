// Collapsing a binary BVH into an N-wide one, and filling triangle blocks:
// one sequential pass lays out the wide nodes and numbers each leaf's
// blocks, then the blocks are filled in parallel (the gather of the
// triangles' vertices is most of the work). Quantising the nodes: per node
// and axis, the smallest power-of-two step that spans the children in 255
// steps, the origin a multiple of it, every plane rounded outward onto it.
#include "accel/bvh/wide_bvh.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "build_memory.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh {
namespace {

template <int N>
class Collapser {
public:
    Collapser(const BinaryBvh& binary, const Scene& scene, WideBvh<N>& out)
        : binary_(binary), scene_(scene), out_(out) {
        leaves_.reserve(binary.nodes.size() / 2 + 1);  // a binary tree of m nodes has (m + 1) / 2 leaves
    }

    void run() {
        const Bvh2Node& root = binary_.nodes[0];
        if (root.is_leaf()) {  // a lone leaf still gets a root node, so traversal starts uniformly
            out_.nodes.emplace_back(empty_node());
            set_child(0, 0, root.bbox());
            out_.nodes[0].child[0] = emit_leaf(0, 1);
            out_.depth = 2;
            sah_ += root.bbox().area();
        } else {
            out_.nodes.emplace_back(empty_node());
            fill_node(0, 0, 1);
        }
        const float root_area = root.bbox().area();
        out_.sah_cost = root_area > 0 ? sah_ / root_area : 0.0;
        fill_blocks();
    }

private:
    static WideNode<N> empty_node() {
        WideNode<N> n;
        for (int a = 0; a < 3; ++a)
            for (int j = 0; j < N; ++j) {
                n.bounds[2 * a][j] = std::numeric_limits<float>::infinity();
                n.bounds[2 * a + 1][j] = -std::numeric_limits<float>::infinity();
            }
        return n;
    }

    void set_child(uint32_t node, int j, const BBox& b) {
        for (int a = 0; a < 3; ++a) {
            out_.nodes[node].bounds[2 * a][j] = b.lo[a];
            out_.nodes[node].bounds[2 * a + 1][j] = b.hi[a];
        }
    }

    /// Reserves the leaf's blocks (filled later, in parallel, by fill_blocks).
    ChildRef emit_leaf(uint32_t bin, uint32_t depth) {
        const Bvh2Node& leaf = binary_.nodes[bin];
        const uint32_t blocks = blocks_for(leaf.count);
        if (blocks > (1u << ChildRef::kCountBits))
            throw std::invalid_argument("wide BVH: a leaf holds at most 32 triangles");
        const uint32_t first = block_count_;
        block_count_ += blocks;
        leaves_.push_back({bin, first});
        ++out_.leaves;
        out_.depth = std::max(out_.depth, depth);
        sah_ += double(leaf.bbox().area()) * leaf.count;
        return ChildRef::leaf(first, blocks);
    }

    /// Writes the triangles of every leaf into its blocks: fixed chunks of
    /// leaves, each leaf's blocks its own, so any thread count writes the same.
    void fill_blocks() {
        detail::reserve_output(out_.blocks, block_count_);
        out_.blocks.resize(block_count_);
        parallel_for(leaves_.size(), 1024, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) fill_leaf(binary_.nodes[leaves_[i].bin], &out_.blocks[leaves_[i].first]);
        });
    }

    void fill_leaf(const Bvh2Node& leaf, TriangleBlock* blk) const {
        constexpr uint32_t w = TriangleBlock::kWidth;
        for (uint32_t k = 0; k < blocks_for(leaf.count); ++k) blk[k] = TriangleBlock::empty();
        for (uint32_t i = 0; i < leaf.count; ++i) {
            const uint32_t prim = binary_.prims[leaf.index + i];
            blk[i / w].set(int(i % w), scene_.triangle(prim), prim);
        }
    }

    /// Fills wide node `index` standing for binary inner node `bin`: its inner
    /// children get consecutive slots first, then their subtrees are filled.
    void fill_node(uint32_t index, uint32_t bin, uint32_t depth) {
        sah_ += binary_.nodes[bin].bbox().area();
        uint32_t kids[N];
        const int count = binary_.open_largest_children(bin, N, kids);
        for (int j = 0; j < count; ++j) {
            const Bvh2Node& k = binary_.nodes[kids[j]];
            set_child(index, j, k.bbox());
            ChildRef ref;
            if (k.is_leaf()) {
                ref = emit_leaf(kids[j], depth + 1);
            } else {
                ref = ChildRef::inner(static_cast<uint32_t>(out_.nodes.size()));
                out_.nodes.emplace_back(empty_node());
            }
            out_.nodes[index].child[j] = ref;
        }
        for (int j = 0; j < count; ++j)
            if (!binary_.nodes[kids[j]].is_leaf()) fill_node(out_.nodes[index].child[j].node(), kids[j], depth + 1);
        out_.depth = std::max(out_.depth, depth);
    }

    const BinaryBvh& binary_;
    const Scene& scene_;
    WideBvh<N>& out_;
    double sah_ = 0;
    struct LeafBlocks {
        uint32_t bin;    ///< the binary leaf
        uint32_t first;  ///< its first block
    };
    std::vector<LeafBlocks> leaves_;
    uint32_t block_count_ = 0;
};

}  // namespace

template <int N>
WideBvh<N> WideBvh<N>::collapse(const BinaryBvh& binary, const Scene& scene) {
    WideBvh<N> out;
    if (binary.empty()) return out;
    // A binary tree of m nodes has (m - 1) / 2 inner nodes; a wide node opens
    // N - 1 of them where the tree is deep enough, fewer near leaves.
    detail::reserve_output(out.nodes, binary.nodes.size() / (N - 2) + 1);
    Collapser<N>(binary, scene, out).run();
    return out;
}

namespace {

/// One axis of a node on the grid of step 2^e whose origin is the multiple
/// of the step at or below the children's lowest plane: each plane rounded
/// outward to a multiple of the step (exact in double: the step is a power
/// of two). False when some plane needs more than 255 steps, or the
/// origin is 2^24 steps or more from zero (then origin + q * step would
/// round).
template <int N>
bool quantise_axis(const WideNode<N>& n, uint8_t valid, int a, int e, QuantNode<N>& out) {
    const double step = std::ldexp(1.0, e);
    double lowest = INFINITY;
    for (int j = 0; j < N; ++j)
        if (valid >> j & 1) lowest = std::min(lowest, double(n.bounds[2 * a][j]));
    if (lowest == INFINITY) lowest = 0;  // no child (never for a collapsed node)
    const double k = std::floor(lowest / step);
    if (!(std::fabs(k) + 255 < 0x1p24)) return false;
    for (int j = 0; j < N; ++j) {
        if (!(valid >> j & 1)) continue;
        const double lo = std::floor(double(n.bounds[2 * a][j]) / step) - k;
        const double hi = std::ceil(double(n.bounds[2 * a + 1][j]) / step) - k;
        if (!(lo >= 0 && hi <= 255)) return false;  // also false for NaN
        out.q[2 * a][j] = uint8_t(lo);
        out.q[2 * a + 1][j] = uint8_t(hi);
    }
    out.origin[a] = float(k * step);  // exact: |k| < 2^24
    out.exponent[a] = int8_t(e);
    return true;
}

/// Node `n` quantised; false when some axis needs a step beyond kMaxExponent.
template <int N>
bool quantise_node(const WideNode<N>& n, QuantNode<N>& out) {
    out.valid = 0;
    for (int j = 0; j < N; ++j) {
        out.child[j] = n.child[j];
        if (n.child[j].bits != ChildRef::kEmpty) out.valid |= uint8_t(1u << j);
        for (int row = 0; row < 6; ++row) out.q[row][j] = 0;
    }
    for (int a = 0; a < 3; ++a) {
        double lo = INFINITY, hi = -INFINITY;
        for (int j = 0; j < N; ++j)
            if (out.valid >> j & 1)
                lo = std::min(lo, double(n.bounds[2 * a][j])), hi = std::max(hi, double(n.bounds[2 * a + 1][j]));
        const double extent = hi - lo;
        int e = extent > 0 ? int(std::ceil(std::log2(extent / 255.0))) : QuantNode<N>::kMinExponent;
        e = std::max(e, int(QuantNode<N>::kMinExponent));
        // The first step is almost always enough; the origin's rounding down may need the next.
        for (;; ++e) {
            if (e > QuantNode<N>::kMaxExponent) return false;
            if (quantise_axis(n, out.valid, a, e, out)) break;
        }
    }
    return true;
}

}  // namespace

template <int N>
bool WideBvh<N>::quantise() {
    if (nodes.empty()) return true;
    std::vector<QuantNode<N>> q(nodes.size());
    std::atomic<bool> ok = true;
    parallel_for(nodes.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i)
            if (!quantise_node(nodes[i], q[i])) ok = false;
    });
    if (!ok) return false;
    qnodes = std::move(q);
    nodes.clear();
    nodes.shrink_to_fit();
    return true;
}

template <int N>
void WideBvh<N>::expand(const QuantNode<N>& q, WideNode<N>& out) {
    constexpr float inf = std::numeric_limits<float>::infinity();
    for (int j = 0; j < N; ++j) {
        out.child[j] = q.child[j];
        const bool used = q.valid >> j & 1;
        for (int row = 0; row < 6; ++row) out.bounds[row][j] = used ? q.plane(row, j) : (row % 2 ? -inf : inf);
    }
}

template struct WideBvh<4>;
template struct WideBvh<8>;

}  // namespace raysift::bvh
