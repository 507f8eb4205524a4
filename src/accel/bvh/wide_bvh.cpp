// Collapsing a binary BVH into an N-wide one (greedily, or by the dynamic
// programme of Ylitie, Karras and Laine, HPG 2017: see wide_bvh.h), and
// filling triangle blocks: one sequential pass lays out the wide nodes and
// numbers each leaf's blocks, then the blocks are filled in parallel (the
// gather of the triangles' vertices is most of the work); optionally each
// node's children ordered for occlusion rays (Ize and Hansen, EGSR 2011).
// Quantising the nodes: per node and axis, the smallest power-of-two step
// that spans the children in 255 steps, the origin a multiple of it, every
// plane rounded outward onto it.
#include "accel/bvh/wide_bvh.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "build_memory.h"
#include "core/parallel_invoke.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh {
namespace {

/// The scene triangles of binary subtree `bin` in subtree order (left
/// first), each once (pre-split pieces of one triangle meet in a merged
/// leaf); out has room for 32, which no leaf exceeds. Returns how many.
uint32_t gather_leaf(const BinaryBvh& binary, uint32_t bin, uint32_t* out) {
    uint32_t count = 0;
    uint32_t stack[CollapseCosts::kMaxMergedLeaf * 2];  // a subtree of k leaves, at most 8 refs: depth < 8
    int sp = 0;
    stack[sp++] = bin;
    while (sp > 0) {
        const Bvh2Node& n = binary.nodes[stack[--sp]];
        if (!n.is_leaf()) {
            stack[sp++] = n.index + 1;
            stack[sp++] = n.index;
            continue;
        }
        for (uint32_t i = 0; i < n.count; ++i) {
            const uint32_t prim = binary.prims[n.index + i];
            if (std::find(out, out + count, prim) == out + count) out[count++] = prim;
        }
    }
    return count;
}

/// The dynamic programme of Ylitie, Karras and Laine (HPG 2017, sec. 4.1)
/// over the binary tree, bottom-up: cost[i - 1] is the cheapest way to
/// represent a node's subtree with at most i roots, each a leaf (a binary
/// leaf, or a subtree of at most kMaxMergedLeaf triangles), or a wide node
/// (node cost plus the best distribution of N roots over its two children),
/// or i roots shared between the two children. The choices are kept so the
/// layout pass reads off each wide node's children.
template <int N>
class SahPlan {
public:
    SahPlan(const BinaryBvh& binary, const CollapseCosts& costs) : binary_(binary), entries_(binary.nodes.size()) {
        solve_subtree(0, 0, costs);
    }

    /// Whether binary node `bin` becomes a leaf, and of how many triangles.
    bool leaf(uint32_t bin) const { return entries_[bin].leaf; }
    uint32_t triangles(uint32_t bin) const { return entries_[bin].triangles; }

    /// The children of the wide node over binary inner node `bin`, left to right.
    int children(uint32_t bin, uint32_t* kids) const {
        const uint32_t left = binary_.nodes[bin].index;
        const int k = entries_[bin].node_split;
        int count = 0;
        collect(left, k, kids, count);
        collect(left + 1, N - k, kids, count);
        return count;
    }

private:
    struct Entry {
        float cost[N];
        uint8_t split[N];  ///< for i roots: 0 the node itself, else the roots given to the left child
        uint8_t node_split = 0;  ///< as a wide node: the left child's share of the N slots
        bool leaf = false;      ///< as one root: a leaf (else a wide node)
        uint8_t refs = 0;       ///< references in the subtree (255: that many or more)
        uint8_t triangles = 0;  ///< a leaf's distinct triangles (a binary leaf: its count)
    };

    /// Solves the subtree of `bin`, children before their parent; the
    /// subtrees of the top levels in parallel (an entry depends on its
    /// children's alone, so the plan is the same for any thread count).
    void solve_subtree(uint32_t bin, int depth, const CollapseCosts& costs) {
        const Bvh2Node& n = binary_.nodes[bin];
        if (!n.is_leaf()) {
            auto left = [&] { solve_subtree(n.index, depth + 1, costs); };
            auto right = [&] { solve_subtree(n.index + 1, depth + 1, costs); };
            if (depth < kParallelDepth) {
                parallel_invoke(left, right);
            } else {
                left();
                right();
            }
        }
        solve(bin, costs);
    }
    static constexpr int kParallelDepth = 8;  ///< up to 256 tasks

    void solve(uint32_t bin, const CollapseCosts& costs) {
        const Bvh2Node& n = binary_.nodes[bin];
        Entry& e = entries_[bin];
        const float area = n.bbox().area();
        if (n.is_leaf()) {
            e.leaf = true;
            e.refs = e.triangles = uint8_t(std::min(n.count, 255u));  // over 32 is refused by the layout pass
            for (int i = 0; i < N; ++i) e.cost[i] = area * costs.leaf(n.count), e.split[i] = 0;
            return;
        }
        const Entry &l = entries_[n.index], &r = entries_[n.index + 1];
        e.refs = uint8_t(std::min(l.refs + r.refs, 255));
        float split_cost[N + 1];
        uint8_t split_at[N + 1];
        for (int i = 2; i <= N; ++i) {  // boxes near FLT_MAX have infinite costs: any split is valid
            split_cost[i] = l.cost[0] + r.cost[i - 2], split_at[i] = 1;
            for (int k = 2; k < i; ++k) {
                const float c = l.cost[k - 1] + r.cost[i - k - 1];
                if (c < split_cost[i]) split_cost[i] = c, split_at[i] = uint8_t(k);
            }
        }
        e.node_split = split_at[N];
        const float as_node = area * costs.node + split_cost[N];
        e.cost[0] = as_node, e.split[0] = 0;
        if (e.refs <= CollapseCosts::kMaxMergedLeaf) {
            uint32_t prims[CollapseCosts::kMaxMergedLeaf];
            e.triangles = uint8_t(gather_leaf(binary_, bin, prims));
            const float as_leaf = area * costs.leaf(e.triangles);
            e.leaf = as_leaf <= as_node;
            if (e.leaf) e.cost[0] = as_leaf;
        }
        for (int i = 2; i <= N; ++i) {
            const bool split = split_cost[i] < e.cost[0];
            e.cost[i - 1] = split ? split_cost[i] : e.cost[0];
            e.split[i - 1] = split ? split_at[i] : 0;
        }
    }

    /// The roots of bin's subtree when it has `slots` of them.
    void collect(uint32_t bin, int slots, uint32_t* kids, int& count) const {
        const int k = entries_[bin].split[slots - 1];
        if (k == 0) {
            kids[count++] = bin;
            return;
        }
        const uint32_t left = binary_.nodes[bin].index;
        collect(left, k, kids, count);
        collect(left + 1, slots - k, kids, count);
    }

    const BinaryBvh& binary_;
    std::vector<Entry> entries_;
};

template <int N>
class Collapser {
public:
    Collapser(const BinaryBvh& binary, const Scene& scene, const SahPlan<N>* plan, SlotOrder order, WideBvh<N>& out)
        : binary_(binary), scene_(scene), plan_(plan), occlusion_order_(order == SlotOrder::occlusion), out_(out) {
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
        if (occlusion_order_) order_for_occlusion();
    }

private:
    struct LeafBlocks {
        uint32_t bin;     ///< the binary subtree (a binary leaf, or a merged subtree)
        uint32_t first;   ///< its first block
        uint32_t blocks;  ///< and how many
    };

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

    /// Whether binary node `bin` is a leaf of the wide tree, and its triangles.
    bool is_leaf(uint32_t bin) const { return plan_ ? plan_->leaf(bin) : binary_.nodes[bin].is_leaf(); }
    uint32_t leaf_triangles(uint32_t bin) const {
        return plan_ && !binary_.nodes[bin].is_leaf() ? plan_->triangles(bin) : binary_.nodes[bin].count;
    }

    /// Reserves the blocks of the leaf over binary subtree `bin` (filled later, in parallel, by fill_blocks).
    ChildRef emit_leaf(uint32_t bin, uint32_t depth) {
        const uint32_t triangles = leaf_triangles(bin);
        const uint32_t blocks = blocks_for(triangles);
        if (blocks > (1u << ChildRef::kCountBits))
            throw std::invalid_argument("wide BVH: a leaf holds at most 32 triangles");
        const uint32_t first = block_count_;
        block_count_ += blocks;
        leaves_.push_back({bin, first, blocks});
        ++out_.leaves;
        out_.depth = std::max(out_.depth, depth);
        sah_ += double(binary_.nodes[bin].bbox().area()) * triangles;
        return ChildRef::leaf(first, blocks);
    }

    /// Writes the triangles of every leaf into its blocks: fixed chunks of
    /// leaves, each leaf's blocks its own, so any thread count writes the same.
    void fill_blocks() {
        detail::reserve_output(out_.blocks, block_count_);
        out_.blocks.resize(block_count_);
        if (occlusion_order_) leaf_occlusion_.resize(block_count_);
        parallel_for(leaves_.size(), 1024, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) fill_leaf(leaves_[i], &out_.blocks[leaves_[i].first]);
        });
    }

    /// With the occlusion order, also the leaf's chance of stopping a ray that enters its box.
    void fill_leaf(const LeafBlocks& leaf, TriangleBlock* blk) {
        constexpr uint32_t w = TriangleBlock::kWidth;
        uint32_t prims[w << ChildRef::kCountBits];
        const uint32_t count = gather_leaf(binary_, leaf.bin, prims);
        for (uint32_t k = 0; k < leaf.blocks; ++k) blk[k] = TriangleBlock::empty();
        // With the occlusion order, the chance that a line through the leaf's box meets a triangle.
        const double box_area = std::max(double(binary_.nodes[leaf.bin].bbox().area()), 1e-30);
        double miss = 1.0;
        for (uint32_t i = 0; i < count; ++i) {
            const Triangle tri = scene_.triangle(prims[i]);
            blk[i / w].set(int(i % w), tri, prims[i]);
            if (occlusion_order_) miss *= line_misses(tri, box_area);
        }
        if (occlusion_order_) leaf_occlusion_[leaf.first] = float(1.0 - miss);
    }

    /// SlotOrder::occlusion: orders each wide node's children for occlusion
    /// rays, which visit the last hit slot first (Ize and Hansen, "RTSAH
    /// Traversal Order for Occlusion Rays", EGSR 2011): of two children a
    /// ray enters, visiting the one of smaller cost / chance of occlusion
    /// first costs least. Bottom-up (a node's inner children come after
    /// it): a subtree's chance P = 1 - prod (1 - a_c P_c) and cost
    /// C = 1 + sum a_c C_c over its children, a_c the child's share of its
    /// box's area; a leaf's cost is its blocks. Closest-hit walks order by
    /// distance, so their hits are unchanged (docs/bvh.md, "Traversal").
    void order_for_occlusion() {
        const size_t m = out_.nodes.size();
        std::vector<float> chance(m), cost(m);
        for (size_t i = m; i-- > 0;) {
            WideNode<N>& node = out_.nodes[i];
            int count = 0;
            float area[N], p[N], c[N];
            BBox box;
            for (; count < N && node.child[count].bits != ChildRef::kEmpty; ++count) {
                const int j = count;
                const BBox b{{node.bounds[0][j], node.bounds[2][j], node.bounds[4][j]},
                             {node.bounds[1][j], node.bounds[3][j], node.bounds[5][j]}};
                box.extend(b);
                area[j] = b.area();
                const ChildRef ref = node.child[j];
                p[j] = ref.is_leaf() ? leaf_occlusion_[ref.first_block()] : chance[ref.node()];
                c[j] = ref.is_leaf() ? float(ref.block_count()) : cost[ref.node()];
            }
            const double total = std::max(double(box.area()), 1e-30);
            double miss = 1.0, sum = 1.0;
            float key[N];
            int order[N];
            for (int j = 0; j < count; ++j) {
                const double share = std::min(1.0, double(area[j]) / total);
                miss *= 1.0 - share * p[j];
                sum += share * c[j];
                key[j] = p[j] > 0 ? c[j] / p[j] : std::numeric_limits<float>::infinity();
                order[j] = j;
            }
            chance[i] = float(1.0 - miss);
            cost[i] = float(sum);
            std::stable_sort(order, order + count, [&](int a, int b) { return key[a] > key[b]; });  // best last
            const WideNode<N> old = node;
            for (int j = 0; j < count; ++j) {
                node.child[j] = old.child[order[j]];
                for (int row = 0; row < 6; ++row) node.bounds[row][j] = old.bounds[row][order[j]];
            }
        }
    }

    /// The children of the wide node over binary inner node `bin`.
    int children(uint32_t bin, uint32_t* kids) const {
        return plan_ ? plan_->children(bin, kids) : binary_.open_largest_children(bin, N, kids);
    }

    /// Fills wide node `index` standing for binary inner node `bin`: its inner
    /// children get consecutive slots first, then their subtrees are filled.
    void fill_node(uint32_t index, uint32_t bin, uint32_t depth) {
        sah_ += binary_.nodes[bin].bbox().area();
        uint32_t kids[N];
        const int count = children(bin, kids);
        for (int j = 0; j < count; ++j) {
            set_child(index, j, binary_.nodes[kids[j]].bbox());
            ChildRef ref;
            if (is_leaf(kids[j])) {
                ref = emit_leaf(kids[j], depth + 1);
            } else {
                ref = ChildRef::inner(static_cast<uint32_t>(out_.nodes.size()));
                out_.nodes.emplace_back(empty_node());
            }
            out_.nodes[index].child[j] = ref;
        }
        for (int j = 0; j < count; ++j)
            if (!out_.nodes[index].child[j].is_leaf()) fill_node(out_.nodes[index].child[j].node(), kids[j], depth + 1);
        out_.depth = std::max(out_.depth, depth);
    }

    const BinaryBvh& binary_;
    const Scene& scene_;
    const SahPlan<N>* plan_;  ///< null: the greedy collapse
    const bool occlusion_order_;
    WideBvh<N>& out_;
    double sah_ = 0;
    std::vector<LeafBlocks> leaves_;
    uint32_t block_count_ = 0;
    std::vector<float> leaf_occlusion_;  ///< per leaf, at its first block
};

}  // namespace

/// One ray's dependent chain of tests on this machine's kernels, in L1/L2
/// (docs/bvh.md, "Layouts"): a node test about 10 ns for either width, one
/// block 9.3 ns, two blocks as one 8-lane test 11.4 ns; in units of a node.
template <int N>
CollapseCosts CollapseCosts::measured() {
    CollapseCosts c;
    c.node = 1.0f;
    c.block = 0.9f;
    c.block_pair = simd::kHave8 ? 1.15f : 2 * c.block;
    return c;
}
template CollapseCosts CollapseCosts::measured<4>();
template CollapseCosts CollapseCosts::measured<8>();

template <int N>
WideBvh<N> WideBvh<N>::collapse(const BinaryBvh& binary, const Scene& scene, Collapse kind, SlotOrder order) {
    WideBvh<N> out;
    if (binary.empty()) return out;
    // A binary tree of m nodes has (m - 1) / 2 inner nodes; a wide node opens
    // N - 1 of them where the tree is deep enough, fewer near leaves.
    detail::reserve_output(out.nodes, binary.nodes.size() / (N - 2) + 1);
    if (kind == Collapse::sah && !binary.nodes[0].is_leaf()) {
        const SahPlan<N> plan(binary, CollapseCosts::measured<N>());
        Collapser<N>(binary, scene, &plan, order, out).run();
    } else {
        Collapser<N>(binary, scene, nullptr, order, out).run();
    }
    out.set_prefetch();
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
    set_prefetch();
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
