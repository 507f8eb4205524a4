// The BVH family: tree invariants of each builder, determinism across thread
// counts, SAH ranking of the builders, robustness of the traversal on rays
// that graze boxes and meshes, agreement with brute force, stats and params.
#include "accel/bvh/bvh.h"

#include <gtest/gtest.h>
#include <tbb/parallel_invoke.h>
#include <tbb/task_group.h>

#include <array>
#include <cstring>
#include <random>
#include <set>

#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/bvh2.h"
#include "accel/bvh/morton_builder.h"
#include "accel/bvh/sweep_sah_builder.h"
#include "accel/bvh/wide_bvh.h"
#include "accel/bvh/wide_kernels.h"
#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/core/parallel.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::bvh;
using raysift::test::expect_agrees_with_brute_force;

static_assert(sizeof(Bvh2Node) == 32);
static_assert(sizeof(WideNode<8>) == 256 && alignof(WideNode<8>) == 64);
static_assert(sizeof(WideNode<4>) == 112 && alignof(WideNode<4>) == 16);
static_assert(sizeof(QuantNode<8>) == 128 && sizeof(QuantNode<4>) == 64 && alignof(QuantNode<8>) == 64);

namespace {

struct Inputs {
    std::vector<BBox> boxes;
    std::vector<Vec3> centers;
    BuildInput view() const { return {boxes, centers}; }
};
Inputs inputs_of(const Scene& s) {
    return {s.triangle_bounds(), s.triangle_centroids()};
}

BinaryBvh build_with(BuilderKind kind, const BuildInput& in, uint32_t max_leaf = 8) {
    switch (kind) {
        case BuilderKind::morton:
            return MortonBuilder::build(in, {max_leaf, 1, {}});
        case BuilderKind::binned:
            return BinnedSahBuilder::build(in, {32, max_leaf, 1, {}});
        case BuilderKind::sweep:
            return SweepSahBuilder::build(in, {max_leaf, 1, {}});
        case BuilderKind::sbvh:
            break;  // spatial splits need the triangles, not just boxes: tests/bvh_sbvh_test.cpp
    }
    return {};
}

bool contains(const BBox& outer, const BBox& inner) {
    return outer.contains(inner.lo) && outer.contains(inner.hi);
}

/// Every primitive in exactly one leaf, every box enclosing its children and its primitives.
void expect_valid_tree(const BinaryBvh& t, const BuildInput& in, uint32_t max_leaf) {
    ASSERT_FALSE(t.empty());
    std::vector<int> seen(in.size(), 0);
    std::vector<uint32_t> stack{0};
    while (!stack.empty()) {
        const Bvh2Node& n = t.nodes[stack.back()];
        stack.pop_back();
        if (n.is_leaf()) {
            EXPECT_LE(n.count, max_leaf);
            for (uint32_t i = n.index; i < n.index + n.count; ++i) {
                ++seen[t.prims[i]];
                EXPECT_TRUE(contains(n.bbox(), in.boxes[t.prims[i]]));
            }
        } else {
            ASSERT_LT(n.index + 1, t.nodes.size());
            EXPECT_TRUE(contains(n.bbox(), t.nodes[n.index].bbox()));
            EXPECT_TRUE(contains(n.bbox(), t.nodes[n.index + 1].bbox()));
            stack.push_back(n.index);
            stack.push_back(n.index + 1);
        }
    }
    for (size_t i = 0; i < seen.size(); ++i) ASSERT_EQ(seen[i], 1) << "primitive " << i;
}

std::vector<Ray> random_rays(size_t n, uint32_t seed, float tmax = std::numeric_limits<float>::infinity()) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f), dir(-1, 1);
    std::vector<Ray> rays(n);
    for (auto& r : rays) r = {{pos(rng), pos(rng), pos(rng)}, 0, {dir(rng), dir(rng), dir(rng)}, tmax};
    return rays;
}

/// A closed square of (2k)^2 triangles in the plane z = 0, corners (+-1, +-1).
Scene grid_mesh(int k) {
    Scene s;
    const float h = 1.0f / float(k);
    for (int i = -k; i < k; ++i)
        for (int j = -k; j < k; ++j) {
            const Vec3 a{i * h, j * h, 0}, b{(i + 1) * h, j * h, 0}, c{(i + 1) * h, (j + 1) * h, 0},
                d{i * h, (j + 1) * h, 0};
            s.add_triangle(a, b, c);
            s.add_triangle(a, c, d);
        }
    return s;
}

const char* kBvhNames[] = {"bvh2", "bvh4", "bvh8"};

/// The node layouts of a structure: the wide trees have two, bvh2 one.
std::vector<const char*> layouts_of(const char* name) {
    if (std::string(name) == "bvh2") return {"full"};
    return {"full", "quantised"};
}

AccelConfig config_of(Quality q, const char* kernel = "simd", const char* nodes = "full") {
    AccelConfig c;
    c.quality = q;
    c.params["kernel"] = kernel;
    if (std::string(nodes) != "full") c.params["nodes"] = nodes;
    return c;
}

/// Random triangles moved far from the origin: the grids' origins round.
Scene shifted(const Scene& s, Vec3 by) {
    Scene out;
    for (size_t i = 0; i < s.size(); ++i) {
        const Triangle t = s.triangle(i);
        out.add_triangle(t.v0 + by, t.v1 + by, t.v2 + by);
    }
    return out;
}

}  // namespace

TEST(BvhBuilders, EveryBuilderMakesAValidTree) {
    const Scene scene = test::random_triangles(test::scaled(3000), 7);
    const Inputs in = inputs_of(scene);
    for (BuilderKind k : {BuilderKind::morton, BuilderKind::binned, BuilderKind::sweep})
        for (uint32_t max_leaf : {1u, 4u, 8u}) {
            SCOPED_TRACE(std::string(to_string(k)) + " max_leaf " + std::to_string(max_leaf));
            expect_valid_tree(build_with(k, in.view(), max_leaf), in.view(), max_leaf);
        }
}

TEST(BvhBuilders, SameTreeForOneAndTwoThreads) {
    const Scene scene = test::random_triangles(test::scaled(150000), 11);
    const Inputs in = inputs_of(scene);
    for (BuilderKind k : {BuilderKind::morton, BuilderKind::binned, BuilderKind::sweep}) {
        BinaryBvh one, two;
        with_threads(1, [&] { one = build_with(k, in.view()); });
        with_threads(2, [&] { two = build_with(k, in.view()); });
        ASSERT_EQ(one.nodes.size(), two.nodes.size()) << to_string(k);
        EXPECT_EQ(0, std::memcmp(one.nodes.data(), two.nodes.data(), one.nodes.size() * sizeof(Bvh2Node)))
            << to_string(k);
        EXPECT_EQ(one.prims, two.prims) << to_string(k);
    }
}

TEST(BvhBuilders, SahCostRanksSweepThenBinnedThenMorton) {
    const Scene scene = test::random_triangles(test::scaled(20000), 3, -1, 1, 0.05f);
    const Inputs in = inputs_of(scene);
    const double morton = build_with(BuilderKind::morton, in.view()).sah_cost();
    const double binned = build_with(BuilderKind::binned, in.view()).sah_cost();
    const double sweep = build_with(BuilderKind::sweep, in.view()).sah_cost();
    EXPECT_LT(binned, morton);
    EXPECT_LE(sweep, binned * 1.01);  // binning approximates the sweep closely
    EXPECT_GT(sweep, 1.0);            // at least one traversal step per ray that reaches the root
}

TEST(BvhBuilders, CoincidentCentresStillSplitToMaxLeaf) {
    Scene scene;
    for (int i = 0; i < 100; ++i) scene.add_triangle({-1, -1, float(i)}, {1, -1, float(-i)}, {0, 2, 0});
    const Inputs in = inputs_of(scene);  // every centroid is (0, 0, 0)
    for (BuilderKind k : {BuilderKind::morton, BuilderKind::binned, BuilderKind::sweep})
        expect_valid_tree(build_with(k, in.view(), 4), in.view(), 4);
}

TEST(BvhBuilders, DepthStaysBoundedOnExponentialSpacing) {
    Scene scene;  // each triangle twice as far as the last: a SAH builder peels one off per level
    for (int i = 0; i < 120; ++i) {
        const float x = std::ldexp(1.0f, i - 60);
        scene.add_triangle({x, 0, 0}, {x * 1.1f, 0, 0}, {x, x * 0.1f, 0});
    }
    const Inputs in = inputs_of(scene);
    const BinaryBvh t = build_with(BuilderKind::binned, in.view(), 1);
    expect_valid_tree(t, in.view(), 1);
    EXPECT_LE(t.depth(), 48u + 8u);
}

TEST(WideBvh, CollapsedTreeHoldsEveryTriangleOnce) {
    // A fixed size (building is cheap): the node-count ratio below holds for
    // trees deep enough to collapse fully, not for every small sample.
    const Scene scene = test::random_triangles(5000, 5);
    const Inputs in = inputs_of(scene);
    const BinaryBvh binary = build_with(BuilderKind::binned, in.view());
    for (Collapse kind : {Collapse::greedy, Collapse::sah}) {
        SCOPED_TRACE(kind == Collapse::sah ? "sah" : "greedy");
        const auto wide = WideBvh<8>::collapse(binary, scene, kind);
        std::multiset<uint32_t> prims;
        for (const TriangleBlock& b : wide.blocks)
            for (uint32_t p : b.prim)
                if (p != kInvalidPrim) prims.insert(p);
        ASSERT_EQ(prims.size(), scene.size());
        for (uint32_t i = 0; i < scene.size(); ++i) EXPECT_EQ(prims.count(i), 1u);
        if (kind == Collapse::greedy) {
            EXPECT_EQ(wide.leaves, binary.leaf_count());
        } else {
            EXPECT_LE(wide.leaves, binary.leaf_count());  // small subtrees merge into one leaf
        }
        EXPECT_LT(wide.nodes.size(), (binary.nodes.size() - binary.leaf_count()) / 3);  // ~7 binary nodes per 8-wide node
        EXPECT_LT(wide.sah_cost, binary.sah_cost());  // fewer, wider nodes cost less to traverse
    }
}

TEST(WideBvh, OcclusionOrderOnlyPermutesEachNodesSlots) {
    // anyhit_order=occlusion reorders a node's children, nothing else: the
    // same nodes, each with the same set of (box, child) slots, valid slots
    // first, and the same blocks. On triangles of mixed sizes it changes
    // the order of some nodes (else it would test nothing).
    Scene scene = test::random_triangles(4000, 41);
    const Scene big = test::random_triangles(200, 42, -1, 1, 8.0f);
    for (uint32_t i = 0; i < big.size(); ++i) {
        const Triangle t = big.triangle(i);
        scene.add_triangle(t.v0, t.v1, t.v2);
    }
    const Inputs in = inputs_of(scene);
    const BinaryBvh binary = build_with(BuilderKind::binned, in.view());
    const WideBvh<8> plan = WideBvh<8>::collapse(binary, scene, Collapse::sah, SlotOrder::plan);
    const WideBvh<8> occl = WideBvh<8>::collapse(binary, scene, Collapse::sah, SlotOrder::occlusion);
    ASSERT_EQ(plan.nodes.size(), occl.nodes.size());
    ASSERT_EQ(plan.blocks.size(), occl.blocks.size());
    EXPECT_EQ(0, std::memcmp(plan.blocks.data(), occl.blocks.data(), plan.blocks.size() * sizeof(TriangleBlock)));
    size_t reordered = 0;
    for (size_t i = 0; i < plan.nodes.size(); ++i) {
        auto slots = [](const WideNode<8>& n) {
            std::vector<std::array<uint32_t, 7>> out;
            bool empty_seen = false;
            for (int j = 0; j < 8; ++j) {
                if (n.child[j].bits == ChildRef::kEmpty) {
                    empty_seen = true;
                    continue;
                }
                EXPECT_FALSE(empty_seen) << "a used slot after an empty one";
                std::array<uint32_t, 7> s{n.child[j].bits};
                for (int row = 0; row < 6; ++row) std::memcpy(&s[1 + row], &n.bounds[row][j], 4);
                out.push_back(s);
            }
            return out;
        };
        const auto a = slots(plan.nodes[i]), b = slots(occl.nodes[i]);
        reordered += a != b;
        ASSERT_EQ(std::multiset(a.begin(), a.end()), std::multiset(b.begin(), b.end())) << "node " << i;
    }
    EXPECT_GT(reordered, plan.nodes.size() / 10);
}

TEST(WideBvh, CollapseIsTheSameForOneAndTwoThreads) {
    // Leaves are filled in parallel chunks: enough leaves for several chunks.
    const Scene scene = test::random_triangles(test::scaled(40000), 13);
    const Inputs in = inputs_of(scene);
    const BinaryBvh binary = build_with(BuilderKind::binned, in.view());
    for (Collapse kind : {Collapse::greedy, Collapse::sah}) {
        SCOPED_TRACE(kind == Collapse::sah ? "sah" : "greedy");
        WideBvh<8> one, two;
        with_threads(1, [&] { one = WideBvh<8>::collapse(binary, scene, kind); });
        with_threads(2, [&] { two = WideBvh<8>::collapse(binary, scene, kind); });
        ASSERT_EQ(one.nodes.size(), two.nodes.size());
        ASSERT_EQ(one.blocks.size(), two.blocks.size());
        for (size_t i = 0; i < one.nodes.size(); ++i) {  // field by field: a node's padding is never written
            ASSERT_EQ(0, std::memcmp(one.nodes[i].bounds, two.nodes[i].bounds, sizeof(one.nodes[i].bounds))) << i;
            ASSERT_EQ(0, std::memcmp(one.nodes[i].child, two.nodes[i].child, sizeof(one.nodes[i].child))) << i;
        }
        EXPECT_EQ(0, std::memcmp(one.blocks.data(), two.blocks.data(), one.blocks.size() * sizeof(TriangleBlock)));
        EXPECT_EQ(one.sah_cost, two.sah_cost);
        with_threads(1, [&] { ASSERT_TRUE(one.quantise()); });
        with_threads(2, [&] { ASSERT_TRUE(two.quantise()); });
        ASSERT_EQ(one.qnodes.size(), two.qnodes.size());
        for (size_t i = 0; i < one.qnodes.size(); ++i) {
            const QuantNode<8>&a = one.qnodes[i], &b = two.qnodes[i];
            ASSERT_EQ(0, std::memcmp(a.origin, b.origin, sizeof(a.origin))) << i;
            ASSERT_EQ(0, std::memcmp(a.exponent, b.exponent, sizeof(a.exponent))) << i;
            ASSERT_EQ(0, std::memcmp(a.q, b.q, sizeof(a.q))) << i;
            ASSERT_EQ(0, std::memcmp(a.child, b.child, sizeof(a.child))) << i;
            ASSERT_EQ(a.valid, b.valid) << i;
        }
    }
}

namespace {

template <int N>
BBox child_box(const WideNode<N>& n, int j) {
    BBox b;
    for (int a = 0; a < 3; ++a) b.lo[a] = n.bounds[2 * a][j], b.hi[a] = n.bounds[2 * a + 1][j];
    return b;
}

template <int N>
BBox node_box(const WideNode<N>& n) {
    BBox b;
    for (int j = 0; j < N; ++j)
        if (n.child[j].bits != ChildRef::kEmpty) b.extend(child_box(n, j));
    return b;
}

/// The scene triangles of a leaf, in block order.
template <int N>
std::vector<uint32_t> leaf_prims(const WideBvh<N>& t, ChildRef leaf) {
    std::vector<uint32_t> out;
    for (uint32_t k = 0; k < leaf.block_count(); ++k)
        for (uint32_t p : t.blocks[leaf.first_block() + k].prim)
            if (p != kInvalidPrim) out.push_back(p);
    return out;
}

/// A collapsed tree's structure: every node reached once from the root, each
/// child's box within its node's (the node's box the union of its children),
/// an inner child's box the union of its own children, every leaf at most
/// `max_leaf` distinct triangles whose boxes lie in the leaf's (`whole`:
/// the tree was built over whole triangles, not pre-split pieces), each
/// block used by one leaf. Returns how often each scene triangle is referenced.
template <int N>
std::vector<int> expect_valid_wide_tree(const WideBvh<N>& t, const Scene& scene, uint32_t max_leaf, bool whole) {
    std::vector<int> refs(scene.size());
    std::vector<int> node_seen(t.nodes.size()), block_seen(t.blocks.size());
    const std::vector<BBox> tri_boxes = scene.triangle_bounds();
    std::vector<uint32_t> stack{0};
    while (!stack.empty()) {
        const WideNode<N>& n = t.nodes[stack.back()];
        EXPECT_EQ(node_seen[stack.back()]++, 0) << "node " << stack.back();
        stack.pop_back();
        int used = 0;
        for (int j = 0; j < N; ++j) {
            const ChildRef c = n.child[j];
            if (c.bits == ChildRef::kEmpty) continue;
            ++used;
            const BBox box = child_box(n, j);
            if (!c.is_leaf()) {
                EXPECT_TRUE(contains(box, node_box(t.nodes[c.node()])));
                stack.push_back(c.node());
                continue;
            }
            const std::vector<uint32_t> prims = leaf_prims(t, c);
            EXPECT_GE(prims.size(), 1u);
            EXPECT_LE(prims.size(), max_leaf);
            EXPECT_EQ(c.block_count(), blocks_for(uint32_t(prims.size())));  // no empty block
            EXPECT_EQ(std::set<uint32_t>(prims.begin(), prims.end()).size(), prims.size()) << "a triangle twice in a leaf";
            for (uint32_t p : prims) {
                ++refs[p];
                if (whole) {
                    EXPECT_TRUE(contains(box, tri_boxes[p])) << "triangle " << p;
                }
            }
            for (uint32_t k = 0; k < c.block_count(); ++k) EXPECT_EQ(block_seen[c.first_block() + k]++, 0);
        }
        EXPECT_GE(used, 1);
    }
    for (size_t i = 0; i < t.nodes.size(); ++i) EXPECT_EQ(node_seen[i], 1) << "node " << i << " unreachable";
    return refs;
}

/// The tree's cost under the SAH collapse's own model, computed from the
/// wide tree itself: area * node cost per wide node, area * leaf cost per leaf.
template <int N>
double collapse_model_cost(const WideBvh<N>& t, const CollapseCosts& costs) {
    double sum = 0;
    for (const WideNode<N>& n : t.nodes) {
        sum += double(node_box(n).area()) * costs.node;
        for (int j = 0; j < N; ++j)
            if (n.child[j].bits != ChildRef::kEmpty && n.child[j].is_leaf())
                sum += double(child_box(n, j).area()) *
                       costs.leaf(uint32_t(leaf_prims(t, n.child[j]).size()));
    }
    return sum / double(node_box(t.nodes[0]).area());
}

template <int N>
void check_sah_collapse(const Scene& scene, const BinaryBvh& binary, const std::string& where) {
    SCOPED_TRACE(where + ", N = " + std::to_string(N));
    const WideBvh<N> greedy = WideBvh<N>::collapse(binary, scene, Collapse::greedy);
    const WideBvh<N> sah = WideBvh<N>::collapse(binary, scene, Collapse::sah);
    for (int count : expect_valid_wide_tree(sah, scene, CollapseCosts::kMaxMergedLeaf, true)) ASSERT_EQ(count, 1);
    const CollapseCosts costs = CollapseCosts::measured<N>();
    const double greedy_cost = collapse_model_cost(greedy, costs), sah_cost = collapse_model_cost(sah, costs);
    // The greedy tree is one of those the programme searches; the margin is the float sums' rounding.
    EXPECT_LE(sah_cost, greedy_cost * (1 + 1e-5));
    EXPECT_LE(sah.nodes.size(), greedy.nodes.size());
}

}  // namespace

TEST(WideBvh, BuildsTheSameTreeInsideACancelledTaskGroup) {
    // An application's task group, or a sibling task of raysift's own that
    // threw, cancels the group a build runs in: its parallel steps must still
    // all run, or the collapse reads plan entries and blocks never written.
    const Scene scene = test::random_triangles(test::scaled(20000), 29);
    const Inputs in = inputs_of(scene);
    const BinaryBvh expected_binary = build_with(BuilderKind::binned, in.view());
    const WideBvh<8> expected = WideBvh<8>::collapse(expected_binary, scene, Collapse::sah);
    BinaryBvh binary;
    WideBvh<8> wide;
    tbb::task_group_context group;
    tbb::parallel_invoke(
        [&] {
            group.cancel_group_execution();
            binary = build_with(BuilderKind::binned, in.view());
            wide = WideBvh<8>::collapse(binary, scene, Collapse::sah);
        },
        [] {}, group);
    ASSERT_EQ(binary.nodes.size(), expected_binary.nodes.size());
    EXPECT_EQ(0,
              std::memcmp(binary.nodes.data(), expected_binary.nodes.data(), binary.nodes.size() * sizeof(Bvh2Node)));
    EXPECT_EQ(binary.prims, expected_binary.prims);
    ASSERT_EQ(wide.nodes.size(), expected.nodes.size());
    for (size_t i = 0; i < wide.nodes.size(); ++i)
        ASSERT_EQ(0, std::memcmp(wide.nodes[i].child, expected.nodes[i].child, sizeof(wide.nodes[i].child))) << i;
    ASSERT_EQ(wide.blocks.size(), expected.blocks.size());
    EXPECT_EQ(0, std::memcmp(wide.blocks.data(), expected.blocks.data(), wide.blocks.size() * sizeof(TriangleBlock)));
}

TEST(WideBvh, SahCollapseIsValidAndCheaperThanGreedyUnderItsCosts) {
    struct Case {
        Scene scene;
        const char* name;
    };
    const Case cases[] = {{test::random_triangles(test::scaled(6000), 21), "small triangles"},
                          {test::random_triangles(test::scaled(3000), 22, -1, 1, 1.5f), "large overlapping"},
                          {test::random_triangles(test::scaled(3000), 23, -10, 10, 0.05f), "sparse"},
                          {test::random_triangles(5, 24), "five triangles"}};
    for (const Case& c : cases) {
        const Inputs in = inputs_of(c.scene);
        for (BuilderKind kind : {BuilderKind::binned, BuilderKind::morton, BuilderKind::sweep}) {
            const BinaryBvh binary = build_with(kind, in.view());
            const std::string where = std::string(c.name) + ", " + to_string(kind);
            check_sah_collapse<4>(c.scene, binary, where);
            check_sah_collapse<8>(c.scene, binary, where);
        }
        const BinaryBvh single = build_with(BuilderKind::binned, in.view(), 1);  // many leaves to merge
        check_sah_collapse<8>(c.scene, single, std::string(c.name) + ", max_leaf 1");
    }
}

TEST(WideBvh, SahCollapseTestsPresplitPiecesOnceInAMergedLeaf) {
    // Long thin triangles: pre-splitting cuts them, and small subtrees holding
    // two pieces of one triangle merge into one leaf, which must test it once.
    std::mt19937 rng(31);
    std::uniform_real_distribution<float> pos(-1, 1), off(-0.02f, 0.02f);
    Scene scene;
    for (int i = 0; i < 2000; ++i) {
        const Vec3 a{pos(rng), pos(rng), pos(rng)}, b{pos(rng), pos(rng), pos(rng)};
        scene.add_triangle(a, b, b + Vec3{off(rng), off(rng), off(rng)});
    }
    BvhOptions options;
    options.presplit = 1.0f;
    options.max_leaf = 8;
    const BinaryBvh binary = build_binary(scene, options);
    size_t references[2] = {0, 0};
    for (Collapse kind : {Collapse::greedy, Collapse::sah}) {
        const WideBvh<8> wide = WideBvh<8>::collapse(binary, scene, kind);
        const uint32_t max_leaf = kind == Collapse::sah ? CollapseCosts::kMaxMergedLeaf : options.max_leaf;
        for (int count : expect_valid_wide_tree(wide, scene, max_leaf, false)) {
            EXPECT_GE(count, 1);
            references[int(kind)] += size_t(count);
        }
    }
    // Merged leaves did meet pieces of one triangle (and kept one).
    EXPECT_LT(references[int(Collapse::sah)], references[int(Collapse::greedy)]);
}

namespace {

/// Every used slot's quantised planes enclose the child's box and are the
/// tightest on the grid (one step less would cut into the box); unused slots
/// are exactly the unused children.
template <int N>
void expect_tight_enclosing_planes(const WideBvh<N>& full, const WideBvh<N>& quant, const std::string& where) {
    ASSERT_EQ(full.nodes.size(), quant.qnodes.size()) << where;
    for (size_t i = 0; i < full.nodes.size(); ++i) {
        const WideNode<N>& f = full.nodes[i];
        const QuantNode<N>& q = quant.qnodes[i];
        for (int j = 0; j < N; ++j) {
            ASSERT_EQ(f.child[j].bits, q.child[j].bits) << where;
            ASSERT_EQ(bool(q.valid >> j & 1), f.child[j].bits != ChildRef::kEmpty) << where;
            if (!(q.valid >> j & 1)) continue;
            for (int row = 0; row < 6; ++row) {
                const bool hi = row % 2;
                const float box = f.bounds[row][j], plane = q.plane(row, j);
                ASSERT_TRUE(hi ? plane >= box : plane <= box) << where << " node " << i << " row " << row;
                QuantNode<N> tighter = q;
                const int k = q.q[row][j] + (hi ? -1 : 1);
                if (k < 0 || k > 255) continue;
                tighter.q[row][j] = uint8_t(k);
                const float next = tighter.plane(row, j);
                EXPECT_TRUE(hi ? next < box : next > box) << where << " node " << i << " row " << row;
            }
        }
    }
}

template <int N>
void check_quantised_planes(const Scene& scene, const std::string& where) {
    const Inputs in = inputs_of(scene);
    const BinaryBvh binary = build_with(BuilderKind::binned, in.view(), 4);
    const WideBvh<N> full = WideBvh<N>::collapse(binary, scene);
    WideBvh<N> quant = full;
    ASSERT_TRUE(quant.quantise()) << where;
    EXPECT_TRUE(quant.nodes.empty()) << where;
    expect_tight_enclosing_planes(full, quant, where);
}

}  // namespace

TEST(WideBvh, QuantisedPlanesEncloseEveryChildAndAreTightest) {
    const Scene random = test::random_triangles(test::scaled(3000), 61);
    const Scene far_off = shifted(random, {3.0e6f, -7.5e5f, 1.0e4f});  // the origin's ulp is far above the boxes' sizes
    const Scene flat = grid_mesh(24);                                  // zero extent in z: the smallest step
    for (const auto& [scene, name] : {std::pair{&random, "random"}, {&far_off, "far off"}, {&flat, "flat"}}) {
        check_quantised_planes<4>(*scene, std::string("bvh4 ") + name);
        check_quantised_planes<8>(*scene, std::string("bvh8 ") + name);
    }
}

TEST(WideBvh, QuantisedNodeTestHitsEveryChildTheFullTestHits) {
    // The SIMD quantised test (fused distances, widened by their rounding
    // bound) and the scalar one (slab test on the planes) each hit every child
    // the full node's test hits, and enter it no later.
    for (const auto& [scene, name] :
         {std::pair{test::random_triangles(test::scaled(3000), 67), "random"},
          {shifted(test::random_triangles(test::scaled(3000), 69), {2e5f, -3e5f, 7e4f}), "far off"}}) {
        const Inputs in = inputs_of(scene);
        const WideBvh<8> full = WideBvh<8>::collapse(build_with(BuilderKind::binned, in.view(), 4), scene);
        WideBvh<8> quant = full;
        ASSERT_TRUE(quant.quantise());
        std::vector<Ray> rays = random_rays(test::scaled(400), 68);
        const Vec3 c = scene.bounds().center();
        for (Ray& r : rays) r.org = r.org + c;
        rays[0].dir = {0, 0, -1};                                                         // 1/dir = +-inf on two axes
        rays[0].org = {full.nodes[0].bounds[0][0], full.nodes[0].bounds[2][0], c.z + 5};  // on a box's planes
        rays[1].org = {full.nodes[0].bounds[1][1], full.nodes[0].bounds[3][1], full.nodes[0].bounds[5][1]};  // a corner
        size_t grown = 0;
        for (const Ray& ray : rays) {
            detail::NodeRay<8, true> simd_ray(ray);
            simd_ray.fused = false;  // the full node's exact slab test (Ize), not its wider fused form
            const detail::NodeRay<8, false> scalar_ray(ray);
            for (size_t i = 0; i < full.nodes.size(); ++i) {
                alignas(32) float tf[8], tq[8], ts[8];
                const uint32_t f = detail::intersect_node<8, true>(full.nodes[i], simd_ray, ray.tmax, tf);
                const uint32_t q = detail::intersect_node<8, true>(quant.qnodes[i], simd_ray, ray.tmax, tq);
                const uint32_t qs = detail::intersect_node<8, false>(quant.qnodes[i], scalar_ray, ray.tmax, ts);
                ASSERT_EQ(f & ~q, 0u) << name << " node " << i << ": the SIMD test loses a child";
                ASSERT_EQ(f & ~qs, 0u) << name << " node " << i << ": the scalar test loses a child";
                for (uint32_t m = f; m; m &= m - 1) {
                    const int j = std::countr_zero(m);
                    EXPECT_LE(tq[j], tf[j]) << name << " node " << i;  // a larger box is entered no later
                    EXPECT_LE(ts[j], tf[j]) << name << " node " << i;
                }
                grown += std::popcount(q & ~f);
            }
        }
        EXPECT_GT(grown, 0u) << name;  // the test can tell the two apart
    }
}

namespace {

/// The slab test in double precision: whether the ray meets the box [lo, hi]
/// within [tmin, tmax], and where it enters it.
bool meets_in_double(const Ray& r, const Vec3& lo, const Vec3& hi, double* entry = nullptr) {
    double tn = r.tmin, tf = r.tmax;
    for (int a = 0; a < 3; ++a) {
        const double t0 = (double(lo[a]) - r.org[a]) / r.dir[a], t1 = (double(hi[a]) - r.org[a]) / r.dir[a];
        tn = std::max(tn, std::min(t0, t1));
        tf = std::min(tf, std::max(t0, t1));
    }
    if (entry) *entry = tn;
    return tn <= tf;
}

}  // namespace

TEST(WideBvh, FusedNodeTestKeepsEveryBoxTheRayCrosses) {
    // Boxes through a point of the ray (grazing: the point on a face, an edge
    // or a corner), small boxes far from the origin (2^-100 to 2^100 in
    // size), nearly axis-parallel directions, windows [tmin, tmax] that end
    // inside the boxes: every box the double-precision slab test hits, the
    // fused node test (and the exact one) hits.
    std::mt19937 rng(71);
    std::uniform_real_distribution<float> unit(-1, 1), size(0, 1);
    size_t hits = 0;
    for (size_t k = 0; k < test::scaled(20000); ++k) {
        const float scale = std::ldexp(1.0f, int(size(rng) * 200) - 100);
        Ray r{{unit(rng) * scale * 1e3f, unit(rng) * scale * 1e3f, unit(rng) * scale * 1e3f}, 0,
              {unit(rng), unit(rng), unit(rng)}};
        if (k % 3 == 0) r.dir[k % 9 / 3] = std::ldexp(unit(rng), -int(size(rng) * 100));  // nearly parallel
        if (k % 4 == 1) r.tmin = size(rng) * scale;                                        // a window that
        if (k % 5 == 2) r.tmax = r.tmin + size(rng) * 2 * scale;                            // cuts the boxes
        if (!is_traceable(r)) continue;
        WideNode<8> node{};
        for (int j = 0; j < 8; ++j) {
            const Vec3 p = r.org + r.dir * (size(rng) * 2 * scale);
            Vec3 lo, hi;
            for (int a = 0; a < 3; ++a) {
                const float w = size(rng) * scale * 1e-2f;
                const int side = int(size(rng) * 3);  // the point on the lower face, the upper one, or inside
                lo[a] = side == 0 ? p[a] : p[a] - w;
                hi[a] = side == 1 ? p[a] : p[a] + w;
                if (j >= 4) lo[a] += w * 0.5f * unit(rng), hi[a] = std::max(lo[a], hi[a]);  // near misses too
            }
            for (int a = 0; a < 3; ++a) node.bounds[2 * a][j] = lo[a], node.bounds[2 * a + 1][j] = hi[a];
        }
        detail::NodeRay<8, true> fused(r), exact(r);
        exact.fused = false;
        alignas(32) float tn[8], te[8];
        const uint32_t f = detail::intersect_node<8, true>(node, fused, r.tmax, tn);
        const uint32_t e = detail::intersect_node<8, true>(node, exact, r.tmax, te);
        for (int j = 0; j < 8; ++j) {
            const Vec3 lo{node.bounds[0][j], node.bounds[2][j], node.bounds[4][j]};
            const Vec3 hi{node.bounds[1][j], node.bounds[3][j], node.bounds[5][j]};
            double entry;
            if (!meets_in_double(r, lo, hi, &entry)) continue;
            ++hits;
            ASSERT_TRUE(f >> j & 1) << "ray " << k << " box " << j << ": the fused test loses it";
            ASSERT_TRUE(e >> j & 1) << "ray " << k << " box " << j << ": the exact test loses it";
            // The fused form never enters a box later than the ray does (a
            // child is ordered and dropped behind a hit by this distance).
            if (fused.fused) {
                ASSERT_LE(double(tn[j]), entry) << "ray " << k << " box " << j;
            }
        }
    }
    EXPECT_GT(hits, size_t(test::scaled(20000)));
}

TEST(WideBvh, BoxesSpanningTheFloatRangeKeepFullNodes) {
    Scene huge;
    huge.add_triangle({-3e38f, 0, 0}, {-3e38f, 1, 0}, {-3e38f, 0, 1});
    huge.add_triangle({3e38f, 0, 0}, {3e38f, 1, 0}, {3e38f, 0, 1});
    for (int i = 0; i < 40; ++i) huge.add_triangle({float(i), 0, 0}, {float(i), 1, 0}, {float(i), 0, 1});
    AccelConfig c;
    c.params["nodes"] = "quantised";
    for (const char* name : {"bvh4", "bvh8"}) {
        const auto accel = build_accel(name, huge, c);
        std::map<std::string, double> f;
        for (const auto& [k, v] : accel->stats().figures) f[k] = v;
        EXPECT_EQ(f["quantised_nodes"], 0.0) << name;  // 6e38 / 255 needs a step beyond 2^120
        const std::vector<Ray> rays = {{{-1, 0.25f, 0.25f}, 0, {1, 0, 0}, INFINITY},
                                       {{100, 0.25f, 0.25f}, 0, {1, 0, 0}, INFINITY}};
        std::vector<Hit> hits(rays.size());
        accel->intersect(rays, hits);
        EXPECT_EQ(hits[0].prim, 2u) << name;
        EXPECT_EQ(hits[1].prim, 1u) << name;
    }
}

TEST(BvhBuilders, MortonTreeKeepsThePrimitivesInCodeOrder) {
    // The linear BVH splits ranges of the sorted codes: its primitive list is
    // the Morton order of the centres (ids breaking ties), and its leaves are runs of it.
    const Scene scene = test::random_triangles(test::scaled(20000), 17);
    const Inputs in = inputs_of(scene);
    const BinaryBvh t = build_with(BuilderKind::morton, in.view());
    expect_valid_tree(t, in.view(), 8);
    BBox cbox;
    for (const Vec3& c : in.centers) cbox.extend(c);
    const Vec3 d = cbox.diagonal(), scale{1 / d.x, 1 / d.y, 1 / d.z};  // as the builder quantises
    auto code = [&](uint32_t prim) { return morton_code((in.centers[prim] - cbox.lo) * scale); };
    for (size_t i = 1; i < t.prims.size(); ++i) {
        const uint32_t a = code(t.prims[i - 1]), b = code(t.prims[i]);
        ASSERT_TRUE(a < b || (a == b && t.prims[i - 1] < t.prims[i])) << "position " << i;
    }
}

TEST(Bvh, AgreesWithBruteForceForEveryQualityAndKernel) {
    const Scene scene = test::random_triangles(test::scaled(2000), 21);
    const std::vector<Ray> rays = random_rays(test::scaled(3000), 22);
    for (const char* name : kBvhNames)
        for (Quality q : {Quality::low, Quality::medium, Quality::high})
            for (const char* kernel : {"simd", "scalar"})
                for (const char* nodes : layouts_of(name)) {
                    auto accel = build_accel(name, scene, config_of(q, kernel, nodes));
                    expect_agrees_with_brute_force(*accel, scene, rays,
                                                   std::string(name) + " " + to_string(q) + " " + kernel + " " + nodes);
                }
}

TEST(Bvh, AgreesWithBruteForceOnShortRaysAndSmallLeaves) {
    const Scene scene = test::random_triangles(test::scaled(1500), 31, -1, 1, 0.5f);
    const std::vector<Ray> rays = random_rays(test::scaled(3000), 32, 0.7f);
    for (const char* name : kBvhNames)
        for (const char* leaf : {"1", "3", "17"}) {
            AccelConfig c;
            c.params["max_leaf"] = leaf;
            expect_agrees_with_brute_force(*build_accel(name, scene, c), scene, rays,
                                           std::string(name) + " max_leaf " + leaf);
        }
}

TEST(Bvh, RaysThroughMeshVerticesAndEdgesNeverFallThrough) {
    const Scene mesh = grid_mesh(8);
    std::vector<Ray> rays;
    for (int i = -8; i <= 8; ++i)  // every vertex, and the middle of every edge, from above, straight and slanted
        for (int j = -8; j <= 8; ++j)
            for (float di : {0.0f, 0.5f})
                for (Vec3 d : {Vec3{0, 0, -1}, Vec3{0.3f, -0.2f, -1}}) {
                    const Vec3 target{(i + di) / 8.0f, j / 8.0f, 0};
                    if (std::fabs(target.x) >= 1 || std::fabs(target.y) >= 1) continue;
                    rays.push_back({target - d * 2.0f, 0, d, 10});
                }
    for (const char* name : kBvhNames)
        for (const char* kernel : {"simd", "scalar"})
            for (const char* nodes : layouts_of(name)) {
                auto accel = build_accel(name, mesh, config_of(Quality::medium, kernel, nodes));
                std::vector<Hit> hits(rays.size());
                accel->intersect(rays, hits);
                for (size_t r = 0; r < rays.size(); ++r)
                    EXPECT_TRUE(hits[r].is_hit()) << name << " " << kernel << " " << nodes << " ray " << r;
            }
}

TEST(Bvh, AxisParallelRayInABoxFacePlaneFindsItsHit) {
    // A wall at x = 1 over y, z in [0, 1]; rays along +x with y (or z) exactly on
    // the wall's box faces: dir.y = 0 and org.y = lo.y makes 0 * inf in the slab test.
    Scene wall;
    wall.add_triangle({1, 0, 0}, {1, 1, 0}, {1, 1, 1});
    wall.add_triangle({1, 0, 0}, {1, 1, 1}, {1, 0, 1});
    for (int i = 0; i < 50; ++i) wall.add_triangle({5, 5, 5.0f + i}, {6, 5, 5.0f + i}, {5, 6, 5.0f + i});  // clutter
    const std::vector<Ray> rays = {{{0, 0, 0.5f}, 0, {1, 0, 0}, 10},          {{0, 1, 0.5f}, 0, {1, 0, 0}, 10},
                                   {{0, 0.5f, 0}, 0, {1, 0, 0}, 10},          {{0, 0.5f, 1}, 0, {1, 0, 0}, 10},
                                   {{2, 0.5f, 1}, 0, {-1, -0.0f, -0.0f}, 10}, {{0, 0, 0}, 0, {1, 0, 0}, 10}};
    for (const char* name : kBvhNames)
        for (const char* kernel : {"simd", "scalar"})
            for (const char* nodes : layouts_of(name)) {
                auto accel = build_accel(name, wall, config_of(Quality::medium, kernel, nodes));
                std::vector<Hit> hits(rays.size());
                accel->intersect(rays, hits);
                for (size_t r = 0; r < rays.size(); ++r) {
                    EXPECT_TRUE(hits[r].is_hit()) << name << " " << kernel << " " << nodes << " ray " << r;
                    EXPECT_FLOAT_EQ(hits[r].t, 1.0f) << name << " " << kernel << " " << nodes << " ray " << r;
                }
            }
}

TEST(Bvh, UntraceableRaysMissAndCountersDoNotChangeHits) {
    const Scene scene = test::random_triangles(test::scaled(1000), 41);
    std::vector<Ray> rays = random_rays(test::scaled(1000), 42);
    rays[0].dir = {0, 0, 0};
    rays[1].org.x = std::numeric_limits<float>::quiet_NaN();
    rays[2].tmin = 5, rays[2].tmax = 1;
    for (const char* name : kBvhNames) {
        auto accel = build_accel(name, scene);
        ASSERT_TRUE(accel->counts_traversal());
        std::vector<Hit> plain(rays.size()), counted(rays.size());
        std::vector<TraversalCounters> counters(rays.size());
        accel->trace(Query::closest, rays, plain);
        accel->trace(Query::closest, rays, counted, counters);
        for (int i = 0; i < 3; ++i) EXPECT_FALSE(plain[i].is_hit()) << name;
        for (size_t i = 0; i < rays.size(); ++i) {
            EXPECT_EQ(std::memcmp(&plain[i], &counted[i], sizeof(Hit)), 0) << name << " ray " << i;
            if (plain[i].is_hit()) {
                EXPECT_GT(counters[i].nodes, 0u);
                EXPECT_GT(counters[i].triangles, 0u);
            }
        }
    }
}

TEST(Bvh, EmptyAndSingleTriangleScenes) {
    Scene empty, one;
    one.add_triangle({0, 0, 1}, {1, 0, 1}, {0, 1, 1});
    const std::vector<Ray> rays = {{{0.2f, 0.2f, 0}, 0, {0, 0, 1}, 5}};
    for (const char* name : kBvhNames) {
        std::vector<Hit> hits(1);
        build_accel(name, empty)->intersect(rays, hits);
        EXPECT_FALSE(hits[0].is_hit()) << name;
        build_accel(name, one)->intersect(rays, hits);
        EXPECT_TRUE(hits[0].is_hit()) << name;
        EXPECT_EQ(hits[0].prim, 0u) << name;
    }
}

TEST(Bvh, StatsDescribeTheTree) {
    const Scene scene = test::random_triangles(test::scaled(4000), 51);
    for (const char* name : kBvhNames) {
        auto accel = build_accel(name, scene);
        const AccelStats s = accel->stats();
        std::map<std::string, double> f(s.figures.begin(), s.figures.end());
        for (const char* key : {"inner_nodes", "leaves", "depth", "refs_per_leaf", "refs_per_triangle",
                                "bytes_per_triangle", "build_mtris_per_s", "sah_cost"})
            ASSERT_TRUE(f.count(key)) << name << " lacks " << key;
        EXPECT_GT(s.memory_bytes, scene.size() * 36) << name;  // at least the triangles themselves
        EXPECT_NEAR(f["bytes_per_triangle"], double(s.memory_bytes) / double(scene.size()), 1e-6) << name;
        EXPECT_GE(f["refs_per_leaf"], 1.0) << name;
        EXPECT_LE(f["refs_per_leaf"], 8.0) << name;
        EXPECT_NEAR(f["leaves"] * f["refs_per_leaf"], f["refs_per_triangle"] * double(scene.size()), 1e-3) << name;
        // The default build cuts the largest triangles up first: at most 5 % more references.
        EXPECT_GE(f["refs_per_triangle"], 1.0) << name;
        EXPECT_LE(f["refs_per_triangle"], 1.05 + 1e-9) << name;
        AccelConfig unsplit;
        unsplit.params = {{"presplit", "0"}};
        std::map<std::string, double> g;
        for (const auto& [key, value] : build_accel(name, scene, unsplit)->stats().figures) g[key] = value;
        EXPECT_EQ(g["refs_per_triangle"], 1.0) << name;  // each triangle in one leaf
        EXPECT_GT(f["sah_cost"], 1.0) << name;
        EXPECT_GE(f["depth"], std::log2(f["leaves"]) / std::log2(std::string(name) == "bvh2" ? 2 : 8)) << name;
    }
}

TEST(Bvh, RejectsUnknownParametersAndBadValues) {
    const Scene scene = test::random_triangles(10, 1);
    for (const char* name : kBvhNames) {
        for (auto [key, value] : {std::pair{"max_leef", "4"},
                                  {"max_leaf", "0"},
                                  {"max_leaf", "2.5"},
                                  {"max_leaf", "x"},
                                  {"bins", "1"},
                                  {"builder", "octree"},
                                  {"kernel", "avx9"},
                                  {"nodes", "packed"}}) {
            AccelConfig c;
            c.params[key] = value;
            EXPECT_THROW(build_accel(name, scene, c), std::invalid_argument) << name << " " << key << "=" << value;
        }
    }
}

