// Collapsing a top level's binary BVH into quantised wide nodes
// (top_level.h): Wald, Benthin and Boulos's collapse (IRT 2008), each node
// opening its inner child of largest area until it has N children, and the
// children's boxes put on an 8-bit grid over the node's box, rounded outward
// (Ylitie, Karras and Laine, HPG 2017), and, given the records' occluding
// areas, ordered for occlusion rays (Ize and Hansen, "RTSAH Traversal Order
// for Occlusion Rays", EGSR 2011).
#include "accel/instance/top_level.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace raysift::instance {
namespace {

constexpr float kSteps = 255.0f;
constexpr int kLeastExponent = -126, kGreatestExponent = 127;

/// The grid of one axis: origin = lo, and the least step 2^e whose last
/// grid point reaches hi as the traversal computes it.
void grid_axis(float lo, float hi, float& origin, int8_t& exponent) {
    origin = lo;
    const float wanted = (hi - lo) / kSteps;
    int e = wanted > 0 ? std::clamp(int(std::ceil(std::log2(wanted))), kLeastExponent, kGreatestExponent)
                       : kLeastExponent;
    while (e > kLeastExponent && dequantise(lo, int8_t(e - 1), 255) >= hi) --e;
    while (e < kGreatestExponent && dequantise(lo, int8_t(e), 255) < hi) ++e;
    exponent = int8_t(e);
}

/// The greatest step whose plane is at or below lo (step 0 is the origin, at or below any child's lo).
uint8_t step_below(float origin, int8_t e, float lo) {
    int q = int(std::clamp(std::floor((lo - origin) / bvh::power_of_two(e)), 0.0f, kSteps));
    while (q > 0 && dequantise(origin, e, uint8_t(q)) > lo) --q;
    return uint8_t(q);
}

/// The least step whose plane is at or above hi (step 255 reaches the node's hi).
uint8_t step_above(float origin, int8_t e, float hi) {
    int q = int(std::clamp(std::ceil((hi - origin) / bvh::power_of_two(e)), 0.0f, kSteps));
    while (q < 255 && dequantise(origin, e, uint8_t(q)) < hi) ++q;
    return uint8_t(q);
}

/// A placement's cost in node tests (carrying the ray into it and its
/// structure's walk), against 1 for a top node: what the occlusion order
/// weighs a leaf's chance against.
constexpr double kPlacementCost = 4.0;

class TopCollapser {
public:
    TopCollapser(const bvh::BinaryBvh& tree, std::span<const float> occluding, std::vector<TopNode>& out)
        : tree_(tree), out_(out) {
        if (!occluding.empty()) rate_for_occlusion(occluding);
    }

    void run() {
        const bvh::Bvh2Node& root = tree_.nodes[0];
        out_.push_back(empty_node());
        if (root.is_leaf()) {
            const uint32_t kids[1] = {0};
            fill_node(0, kids, 1);
            return;
        }
        fill_from(0, 0);
    }

private:
    static TopNode empty_node() {
        TopNode n{};
        for (uint32_t& c : n.child) c = TopRef::kEmpty;
        for (int a = 0; a < 3; ++a)
            for (int j = 0; j < kTopWidth; ++j) n.q[2 * a][j] = 255;  // an unused slot is also masked out
        return n;
    }

    /// Fills wide node `index` standing for binary inner node `bin`: its inner
    /// children get consecutive nodes, then their subtrees are filled.
    void fill_from(uint32_t index, uint32_t bin) {
        uint32_t kids[kTopWidth];
        const int count = tree_.open_largest_children(bin, kTopWidth, kids);
        if (!key_.empty())  // best last: any-hit walks take the last hit slot first
            std::stable_sort(kids, kids + count, [&](uint32_t a, uint32_t b) { return key_[a] > key_[b]; });
        fill_node(index, kids, count);
        for (int j = 0; j < count; ++j)
            if (!tree_.nodes[kids[j]].is_leaf()) fill_from(out_[index].child[j], kids[j]);
    }

    /// Writes the grid, the children's steps and refs of node `index` (new nodes for inner children).
    void fill_node(uint32_t index, const uint32_t* kids, int count) {
        BBox all;
        for (int j = 0; j < count; ++j) all.extend(tree_.nodes[kids[j]].bbox());
        TopNode& node = out_[index];
        node.valid = uint8_t((1u << count) - 1);
        for (int a = 0; a < 3; ++a) grid_axis(all.lo[a], all.hi[a], node.origin[a], node.exponent[a]);
        for (int j = 0; j < count; ++j)
            for (int a = 0; a < 3; ++a) {
                node.q[2 * a][j] = step_below(node.origin[a], node.exponent[a], tree_.nodes[kids[j]].lo[a]);
                node.q[2 * a + 1][j] = step_above(node.origin[a], node.exponent[a], tree_.nodes[kids[j]].hi[a]);
            }
        for (int j = 0; j < count; ++j) {  // appending nodes may move `node`: indexed from here on
            const bvh::Bvh2Node& k = tree_.nodes[kids[j]];
            uint32_t ref = uint32_t(out_.size());
            if (k.is_leaf()) {
                if (k.index + k.count > TopRef::kMaxRecords)
                    throw std::length_error("instancing: more placements in one group than a top level indexes");
                ref = TopRef::leaf(k.index, k.count);
            } else {
                out_.push_back(empty_node());
            }
            out_[index].child[j] = ref;
        }
    }

    /// Each binary node's key for the occlusion order, cost over chance of
    /// occlusion, bottom-up as bvh::WideBvh's order combines them: a leaf's
    /// chance 1 - prod (1 - w_i / area) over its records' occluding areas
    /// w_i, a subtree's 1 - prod (1 - a_c P_c) over its children's area
    /// shares a_c, costs kPlacementCost a record and 1 + sum a_c C_c.
    void rate_for_occlusion(std::span<const float> occluding) {
        const size_t m = tree_.nodes.size();
        std::vector<double> chance(m), cost(m);
        key_.resize(m);
        // Children come after their parent, so a reverse sweep sees them first.
        for (size_t i = m; i-- > 0;) {
            const bvh::Bvh2Node& n = tree_.nodes[i];
            const double area = std::max(double(n.bbox().area()), 1e-30);
            double miss = 1.0;
            if (n.is_leaf()) {
                for (uint32_t k = n.index; k < n.index + n.count; ++k)
                    miss *= 1.0 - std::min(1.0, double(occluding[k]) / area);
                cost[i] = kPlacementCost * n.count;
            } else {
                cost[i] = 1.0;
                for (uint32_t c = n.index; c < n.index + 2; ++c) {
                    const double share = std::min(1.0, double(tree_.nodes[c].bbox().area()) / area);
                    miss *= 1.0 - share * chance[c];
                    cost[i] += share * cost[c];
                }
            }
            chance[i] = 1.0 - miss;
            key_[i] = chance[i] > 0 ? cost[i] / chance[i] : std::numeric_limits<double>::infinity();
        }
    }

    const bvh::BinaryBvh& tree_;
    std::vector<TopNode>& out_;
    std::vector<double> key_;  ///< per binary node; empty: the collapse's own order
};

}  // namespace

std::vector<TopNode> collapse_top(const bvh::BinaryBvh& tree, std::span<const float> occluding) {
    std::vector<TopNode> nodes;
    if (tree.empty()) return nodes;
    // A binary tree of m nodes has (m - 1) / 2 inner nodes; a wide node opens up to N - 1 of them.
    nodes.reserve(tree.nodes.size() / 2 / (kTopWidth - 1) + 2);
    TopCollapser(tree, occluding, nodes).run();
    return nodes;
}

std::vector<bvh::WideNode<kTopWidth>> widen_top(const std::vector<TopNode>& nodes) {
    constexpr float kInf = std::numeric_limits<float>::infinity();
    std::vector<bvh::WideNode<kTopWidth>> wide(nodes.size());
    for (size_t i = 0; i < nodes.size(); ++i)
        for (int j = 0; j < kTopWidth; ++j) {
            const TopNode& n = nodes[i];
            wide[i].child[j].bits = n.child[j];
            for (int row = 0; row < 6; ++row)
                wide[i].bounds[row][j] = n.valid >> j & 1 ? dequantise(n.origin[row / 2], n.exponent[row / 2], n.q[row][j])
                                                          : (row % 2 ? -kInf : kInf);
        }
    return wide;
}

}  // namespace raysift::instance
