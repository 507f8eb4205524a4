// Collapsing a binary BVH into an N-wide one, and filling triangle blocks:
// one sequential pass lays out the wide nodes and numbers each leaf's
// blocks, then the blocks are filled in parallel (the gather of the
// triangles' vertices is most of the work).
#include "accel/bvh/wide_bvh.h"

#include <algorithm>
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
        int count = 2;
        kids[0] = binary_.nodes[bin].index;
        kids[1] = kids[0] + 1;
        while (count < N) {  // open the largest inner child
            int best = -1;
            float best_area = -1;
            for (int j = 0; j < count; ++j) {
                const Bvh2Node& k = binary_.nodes[kids[j]];
                if (!k.is_leaf() && k.bbox().area() > best_area) best = j, best_area = k.bbox().area();
            }
            if (best < 0) break;
            const uint32_t first = binary_.nodes[kids[best]].index;
            kids[best] = first;
            kids[count++] = first + 1;
        }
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

template struct WideBvh<4>;
template struct WideBvh<8>;

}  // namespace raysift::bvh
