// Reinsertion of subtrees to lower a binary BVH's SAH cost (Bittner, Hapala,
// Havran 2013; Meister, Bittner 2018). The tree is worked on with explicit
// parent and child links, so a node keeps its index while subtrees move; the
// result is packed back depth-first with each sibling pair adjacent.
//
// The SAH cost only changes through inner nodes: a leaf keeps its box and
// primitives wherever it hangs. Cutting node n out removes its parent p and
// shrinks p's ancestors; putting n back as the sibling of x adds a node of
// area A(x u n) and grows x's ancestors a by A(a u n) - A(a). The search for
// the best x keeps, per visited node, the growth its ancestors would take
// (the "induced" cost); a subtree can cost no less than that plus A(n).
#include "accel/bvh/reinsertion.h"

#include <algorithm>
#include <functional>
#include <vector>

namespace raysift::bvh {
namespace {

constexpr uint32_t kNone = 0xFFFFFFFFu;

struct LinkedNode {
    BBox box;
    uint32_t parent = kNone;
    uint32_t child[2] = {kNone, kNone};
    uint32_t first = 0, count = 0;  ///< a leaf's primitive range in the original prims
    bool is_leaf() const { return count != 0; }
};

/// A place in the search: a node and the cost its ancestors would take on.
struct SearchEntry {
    float induced;
    uint32_t node;
    /// Min-heap order; the node index breaks ties, so the search is deterministic.
    bool operator>(const SearchEntry& o) const {
        return induced > o.induced || (induced == o.induced && node > o.node);
    }
};

class LinkedTree {
public:
    explicit LinkedTree(const BinaryBvh& bvh) : nodes_(bvh.nodes.size()) {
        for (uint32_t i = 0; i < bvh.nodes.size(); ++i) {
            const Bvh2Node& b = bvh.nodes[i];
            LinkedNode& n = nodes_[i];
            n.box = b.bbox();
            if (b.is_leaf()) {
                n.first = b.index, n.count = b.count;
                continue;
            }
            n.child[0] = b.index, n.child[1] = b.index + 1;
            nodes_[b.index].parent = nodes_[b.index + 1].parent = i;
        }
    }

    /// SAH cost as BinaryBvh::sah_cost defines it.
    double sah_cost(const SahCosts& costs) const {
        double sum = 0;
        for (const LinkedNode& n : nodes_)
            sum += double(n.box.area()) * (n.is_leaf() ? costs.intersection * n.count : costs.traversal);
        const double root = nodes_[root_].box.area();
        return root > 0 ? sum / root : 0.0;
    }

    uint32_t depth() const {
        uint32_t best = 0;
        std::vector<std::pair<uint32_t, uint32_t>> stack{{root_, 1}};
        while (!stack.empty()) {
            const auto [i, d] = stack.back();
            stack.pop_back();
            best = std::max(best, d);
            if (!nodes_[i].is_leaf())
                stack.push_back({nodes_[i].child[0], d + 1}), stack.push_back({nodes_[i].child[1], d + 1});
        }
        return best;
    }

    /// The `share` of the non-root nodes with the largest boxes, largest first (index breaks ties).
    std::vector<uint32_t> candidates(double share) const {
        std::vector<uint32_t> all;
        all.reserve(nodes_.size());
        for (uint32_t i = 0; i < nodes_.size(); ++i)
            if (i != root_) all.push_back(i);
        const size_t k = std::min(all.size(), std::max<size_t>(1, size_t(share * double(nodes_.size()))));
        auto larger = [&](uint32_t a, uint32_t b) {
            const float aa = nodes_[a].box.area(), ab = nodes_[b].box.area();
            return aa > ab || (aa == ab && a < b);
        };
        std::partial_sort(all.begin(), all.begin() + k, all.end(), larger);
        all.resize(k);
        return all;
    }

    /// Cuts node n out and puts it back where the SAH grows least; true if it moved.
    bool reinsert(uint32_t n) {
        if (n == root_) return false;
        const uint32_t p = nodes_[n].parent;
        const int slot = nodes_[p].child[0] == n ? 0 : 1;
        const uint32_t sibling = nodes_[p].child[1 - slot];
        replace_child(nodes_[p].parent, p, sibling);
        refit_from(nodes_[sibling].parent);
        const BBox& box = nodes_[n].box;
        const float back = insertion_cost(box, sibling);
        const auto [best, best_cost] = search(box, sibling, back);
        const bool moved = best != sibling && best_cost < back;
        attach(n, p, moved ? best : sibling, moved ? 1 : slot);
        return moved;
    }

    /// Packs the tree depth-first with sibling pairs adjacent; leaves' primitives follow in leaf order.
    BinaryBvh to_binary(const BinaryBvh& original) const {
        BinaryBvh out;
        out.nodes.reserve(nodes_.size());
        out.prims.reserve(original.prims.size());
        out.nodes.push_back(node_of(root_));
        std::vector<std::pair<uint32_t, uint32_t>> stack{{root_, 0}};  // (linked index, packed index)
        while (!stack.empty()) {
            const auto [i, packed] = stack.back();
            stack.pop_back();
            const LinkedNode& n = nodes_[i];
            if (n.is_leaf()) {
                out.nodes[packed].index = uint32_t(out.prims.size());
                out.prims.insert(out.prims.end(), original.prims.begin() + n.first,
                                 original.prims.begin() + n.first + n.count);
                continue;
            }
            const auto first = uint32_t(out.nodes.size());
            out.nodes.push_back(node_of(n.child[0]));
            out.nodes.push_back(node_of(n.child[1]));
            out.nodes[packed].index = first;
            stack.push_back({n.child[1], first + 1});
            stack.push_back({n.child[0], first});
        }
        return out;
    }

private:
    Bvh2Node node_of(uint32_t i) const {
        Bvh2Node b;
        b.set_bbox(nodes_[i].box);
        b.index = 0;
        b.count = nodes_[i].count;
        return b;
    }

    /// Makes `to` take `from`'s place under `parent` (the root if parent is kNone).
    void replace_child(uint32_t parent, uint32_t from, uint32_t to) {
        nodes_[to].parent = parent;
        if (parent == kNone) {
            root_ = to;
            return;
        }
        LinkedNode& p = nodes_[parent];
        p.child[p.child[0] == from ? 0 : 1] = to;
    }

    /// Recomputes boxes upwards from node a until one does not change.
    void refit_from(uint32_t a) {
        for (; a != kNone; a = nodes_[a].parent) {
            const BBox b = merge(nodes_[nodes_[a].child[0]].box, nodes_[nodes_[a].child[1]].box);
            if (b == nodes_[a].box) break;
            nodes_[a].box = b;
        }
    }

    /// Hangs n under the free node p, as the sibling of x (n in child slot `slot`).
    void attach(uint32_t n, uint32_t p, uint32_t x, int slot) {
        replace_child(nodes_[x].parent, x, p);
        LinkedNode& parent = nodes_[p];
        parent.child[slot] = n, parent.child[1 - slot] = x;
        parent.count = 0;
        parent.box = merge(nodes_[x].box, nodes_[n].box);
        nodes_[x].parent = nodes_[n].parent = p;
        refit_from(parent.parent);
    }

    /// The cost of hanging a node with `box` next to x: the new parent plus its ancestors' growth.
    float insertion_cost(const BBox& box, uint32_t x) const {
        float cost = merge(nodes_[x].box, box).area();
        for (uint32_t a = nodes_[x].parent; a != kNone; a = nodes_[a].parent)
            cost += merge(nodes_[a].box, box).area() - nodes_[a].box.area();
        return cost;
    }

    /// Branch and bound for the cheapest sibling; starts from (fallback, its cost).
    std::pair<uint32_t, float> search(const BBox& box, uint32_t fallback, float fallback_cost) {
        const float own = box.area();
        uint32_t best = fallback;
        float best_cost = fallback_cost;
        heap_.clear();
        heap_.push_back({0.0f, root_});
        while (!heap_.empty()) {
            std::pop_heap(heap_.begin(), heap_.end(), std::greater<>());
            const SearchEntry e = heap_.back();
            heap_.pop_back();
            if (!(e.induced + own < best_cost)) break;
            const LinkedNode& x = nodes_[e.node];
            const float total = e.induced + merge(x.box, box).area();
            if (total < best_cost) best = e.node, best_cost = total;
            if (x.is_leaf()) continue;
            const float induced = total - x.box.area();
            if (!(induced + own < best_cost)) continue;
            for (uint32_t c : x.child) {
                heap_.push_back({induced, c});
                std::push_heap(heap_.begin(), heap_.end(), std::greater<>());
            }
        }
        return {best, best_cost};
    }

    std::vector<LinkedNode> nodes_;
    uint32_t root_ = 0;
    std::vector<SearchEntry> heap_;
};

}  // namespace

ReinsertionOptimizer::Report ReinsertionOptimizer::optimize(BinaryBvh& bvh, const Config& config) {
    Report report;
    report.sah_before = report.sah_after = bvh.sah_cost(config.costs);
    if (bvh.nodes.size() < 5) return report;  // nothing can move in a tree of two leaves
    LinkedTree tree(bvh);
    double sah = tree.sah_cost(config.costs);
    bool changed = false;
    for (uint32_t round = 0; round < config.max_rounds; ++round) {
        const LinkedTree before = tree;
        size_t moves = 0;
        for (uint32_t n : tree.candidates(config.candidate_share)) moves += tree.reinsert(n);
        const double next = tree.sah_cost(config.costs);
        // Keep only a real improvement (not float noise) that leaves the tree shallow enough.
        if (!(next < sah * (1 - 1e-9)) || tree.depth() > config.max_depth) {
            tree = before;
            break;
        }
        const double gain = (sah - next) / sah;
        sah = next, changed = true;
        ++report.rounds, report.moves += moves;
        if (gain < config.min_gain) break;
    }
    if (changed) {
        bvh = tree.to_binary(bvh);
        report.sah_after = bvh.sah_cost(config.costs);
    }
    return report;
}

}  // namespace raysift::bvh
