// Collapsing a binary BVH into an N-wide one, and filling triangle blocks.
#include "raysift/accel/bvh/wide_bvh.h"

#include <algorithm>
#include <limits>
#include <stdexcept>

namespace raysift::bvh {
namespace {

template <int N>
class Collapser {
public:
    Collapser(const BinaryBvh& binary, const Scene& scene, WideBvh<N>& out)
        : binary_(binary), scene_(scene), out_(out) {}

    void run() {
        const Bvh2Node& root = binary_.nodes[0];
        if (root.is_leaf()) {  // a lone leaf still gets a root node, so traversal starts uniformly
            out_.nodes.emplace_back(empty_node());
            set_child(0, 0, root.bbox());
            out_.nodes[0].child[0] = emit_leaf(root, 1);
            out_.depth = 2;
            sah_ += root.bbox().area();
        } else {
            out_.nodes.emplace_back(empty_node());
            fill_node(0, 0, 1);
        }
        const float root_area = root.bbox().area();
        out_.sah_cost = root_area > 0 ? sah_ / root_area : 0.0;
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

    ChildRef emit_leaf(const Bvh2Node& leaf, uint32_t depth) {
        const uint32_t w = TriangleBlock::kWidth;
        const uint32_t blocks = (leaf.count + w - 1) / w;
        if (blocks > (1u << ChildRef::kCountBits))
            throw std::invalid_argument("wide BVH: a leaf holds at most 32 triangles");
        const auto first = static_cast<uint32_t>(out_.blocks.size());
        for (uint32_t b = 0; b < blocks; ++b) {
            TriangleBlock blk{};
            for (uint32_t lane = 0; lane < w; ++lane) {
                const uint32_t i = b * w + lane;
                if (i >= leaf.count) {
                    blk.prim[lane] = kInvalidPrim;
                    continue;
                }
                const uint32_t prim = binary_.prims[leaf.index + i];
                const Triangle t = scene_.triangle(prim);
                const Vec3* v[3] = {&t.v0, &t.v1, &t.v2};
                for (int k = 0; k < 3; ++k)
                    for (int a = 0; a < 3; ++a) blk.v[k][a][lane] = (*v[k])[a];
                blk.prim[lane] = prim;
            }
            out_.blocks.push_back(blk);
        }
        ++out_.leaves;
        out_.depth = std::max(out_.depth, depth);
        sah_ += double(leaf.bbox().area()) * leaf.count;
        return ChildRef::leaf(first, blocks);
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
                ref = emit_leaf(k, depth + 1);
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
};

}  // namespace

template <int N>
WideBvh<N> WideBvh<N>::collapse(const BinaryBvh& binary, const Scene& scene) {
    WideBvh<N> out;
    if (binary.empty()) return out;
    out.nodes.reserve(binary.nodes.size() / (N - 1) + 1);
    size_t blocks = 0;
    for (const Bvh2Node& n : binary.nodes)
        if (n.is_leaf()) blocks += (n.count + TriangleBlock::kWidth - 1) / TriangleBlock::kWidth;
    out.blocks.reserve(blocks);
    Collapser<N>(binary, scene, out).run();
    out.nodes.shrink_to_fit();
    return out;
}

template struct WideBvh<4>;
template struct WideBvh<8>;

}  // namespace raysift::bvh
