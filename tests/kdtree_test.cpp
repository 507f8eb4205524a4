// The kd-tree family: node layout, builders and traversal, checked against
// brute force on the cases a kd-tree gets wrong when it is careless (rays in
// split planes, zero direction components, triangles on split planes, rays
// starting inside the scene), plus the properties of the built trees.
#include "accel/kdtree/kdtree.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <random>
#include <utility>

#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "accel/kdtree/clip.h"
#include "accel/kdtree/sah_builder.h"
#include "accel/kdtree/simple_builder.h"
#include "accel/kdtree/traversal.h"
#include "accel/kdtree/treelet.h"
#include "raysift/core/parallel.h"
#include "test_support.h"

namespace raysift {
namespace {

using kdtree::KdNode;
using kdtree::KdTree;

const char* const kKinds[] = {"kdtree-sah", "kdtree-median", "kdtree-middle"};

std::vector<Ray> random_rays(size_t n, uint32_t seed, float extent) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-extent, extent), dir(-1, 1);
    std::vector<Ray> rays(n);
    for (auto& r : rays) r = {{pos(rng), pos(rng), pos(rng)}, 0.0f, {dir(rng), dir(rng), dir(rng)}};
    return rays;
}

/// Traces with every kd-tree and brute force, both queries, and expects full agreement.
void expect_agrees_with_brute_force(const Scene& scene, const std::vector<Ray>& rays,
                                    std::initializer_list<const char*> kinds = {"kdtree-sah", "kdtree-median",
                                                                                "kdtree-middle"}) {
    BruteForce reference(scene);
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> expected(rays.size());
        reference.trace(q, rays, expected);
        for (const char* kind : kinds) {
            auto tree = build_accel(kind, scene);
            std::vector<Hit> got(rays.size());
            tree->trace(q, rays, got);
            const Agreement ag = compare_hits(got, expected, q);
            EXPECT_EQ(ag.agree, ag.rays) << kind << (q == Query::closest ? " closest" : " any") << ": "
                                         << ag.only_a_hits << " only-tree hits, " << ag.only_b_hits
                                         << " only-reference hits, " << ag.t_differs << " t differs";
        }
    }
}

/// The split planes of the tree's top levels, as (axis, position).
std::vector<std::pair<int, float>> top_splits(const KdTree& tree, size_t limit) {
    std::vector<std::pair<int, float>> splits;
    for (const KdNode& n : tree.nodes()) {
        if (!n.is_leaf()) splits.push_back({n.axis(), n.split()});
        if (splits.size() == limit) break;
    }
    return splits;
}

TEST(KdTree, NodeIsEightBytesAndRoundTrips) {
    static_assert(sizeof(KdNode) == 8);
    const KdNode inner = KdNode::inner(2, -1.25f, 12345);
    EXPECT_FALSE(inner.is_leaf());
    EXPECT_EQ(inner.axis(), 2);
    EXPECT_EQ(inner.split(), -1.25f);
    EXPECT_EQ(inner.left_child(), 12345u);
    EXPECT_EQ(inner.empty_children(), 0u);
    const KdNode leaf = KdNode::leaf(KdNode::kMaxIndex, 77);
    EXPECT_TRUE(leaf.is_leaf());
    EXPECT_FALSE(leaf.is_empty_leaf());
    EXPECT_EQ(leaf.first_ref(), KdNode::kMaxIndex);
    EXPECT_EQ(leaf.ref_count(), 77u);
    // The empty-children bits sit between the axis and the child index and change neither.
    const KdNode empty = KdNode::leaf(5, 0);
    EXPECT_TRUE(empty.is_empty_leaf());
    const KdNode big = KdNode::inner(1, 3.5f, KdNode::kMaxNode);
    for (int bits = 0; bits < 4; ++bits) {
        const KdNode marked = big.with_empty_children(bits & 1 ? empty : leaf, bits & 2 ? empty : inner);
        EXPECT_EQ(marked.empty_children(), uint32_t(bits));
        EXPECT_FALSE(marked.is_leaf());
        EXPECT_EQ(marked.axis(), 1);
        EXPECT_EQ(marked.split(), 3.5f);
        EXPECT_EQ(marked.left_child(), KdNode::kMaxNode);
    }
}

/// The leaves a ray's interval reaches, front to back, every one of them
/// loaded and visited (the traversal without the empty-children bits), as
/// long as no hit is found: the reference for what traverse() may skip.
std::vector<uint32_t> every_leaf_on_the_ray(const KdNode* nodes, const kdtree::TraversalRay& r) {
    struct Entry {
        uint32_t node;
        float t_near, t_far;
    };
    std::vector<Entry> stack{{0, r.t_near, r.t_far}};
    std::vector<uint32_t> leaves;
    while (!stack.empty()) {
        Entry e = stack.back();
        stack.pop_back();
        while (!nodes[e.node].is_leaf()) {
            const KdNode n = nodes[e.node];
            const float t = (n.split() - r.org[n.axis()]) * r.inv_dir[n.axis()];
            const uint32_t near_side = (r.near_sides >> n.axis()) & 1u;
            const uint32_t near = n.left_child() + near_side, far = n.left_child() + 1 - near_side;
            if (t > e.t_far + r.eps) {
                e.node = near;
            } else if (t < e.t_near - r.eps) {
                e.node = far;
            } else {
                stack.push_back({far, t > e.t_near ? t : e.t_near, e.t_far});
                e = {near, e.t_near, t < e.t_far ? t : e.t_far};
            }
        }
        leaves.push_back(e.node);
    }
    return leaves;
}

TEST(KdTree, EmptyLeavesArePassedWithoutAVisit) {
    // The empty-children bits say exactly which children are empty leaves, and
    // traverse() visits the non-empty leaves of the full walk, in its order.
    const Scene scene = test::random_triangles(test::scaled(3000), 59, -1, 1, 0.1f);
    std::vector<Ray> rays = random_rays(test::scaled(2000), 61, 1.5f);
    for (const char* kind : kKinds) {
        for (const char* layout : {"depth-first", "treelets"}) {
            AccelConfig config;
            config.params["layout"] = layout;
            auto accel = build_accel(kind, scene, config);
            const auto& tree = dynamic_cast<const KdTree&>(*accel);
            const KdNode* nodes = tree.nodes().data();
            size_t marked = 0, skipped = 0;
            for (const KdNode& n : tree.nodes()) {
                if (n.is_leaf()) continue;
                for (uint32_t k = 0; k < 2; ++k)
                    ASSERT_EQ((n.empty_children() >> k) & 1u, nodes[n.left_child() + k].is_empty_leaf() ? 1u : 0u);
                marked += std::popcount(n.empty_children());
            }
            // The object-median tree has no empty leaves; the other two cut empty space off.
            const bool cuts_empty_space = std::string(kind) != "kdtree-median";
            EXPECT_EQ(marked > 0, cuts_empty_space) << kind << " " << layout;
            for (const Ray& ray : rays) {
                kdtree::TraversalRay tr;
                if (!tr.setup(ray, tree.bounds())) continue;
                std::vector<uint32_t> expected;
                for (uint32_t leaf : every_leaf_on_the_ray(nodes, tr))
                    if (!nodes[leaf].is_empty_leaf()) expected.push_back(nodes[leaf].first_ref());
                std::vector<uint32_t> got;
                kdtree::traverse(nodes, tr, CounterSink<false>{}, [&](KdNode leaf, float, float) {
                    got.push_back(leaf.first_ref());
                    EXPECT_FALSE(leaf.is_empty_leaf());
                    return INFINITY;
                });
                ASSERT_EQ(got, expected) << kind << " " << layout;
                skipped += every_leaf_on_the_ray(nodes, tr).size() - expected.size();
            }
            EXPECT_EQ(skipped > 0, cuts_empty_space) << kind << " " << layout;
        }
    }
}

/// The slab clip of TraversalRay::setup written one axis at a time, as the
/// traversal first had it: the vector form must give the same bits.
struct AxisByAxisClip {
    bool inside = false;
    float inv[3] = {}, t_near = 0, t_far = 0, eps = 0;
    uint32_t signs = 0;

    AxisByAxisClip(const Ray& ray, const BBox& box) {
        float tn = ray.tmin, tf = ray.tmax;
        for (int a = 0; a < 3; ++a) {
            inv[a] = 1.0f / ray.dir[a];
            signs |= (std::signbit(ray.dir[a]) ? 1u : 0u) << a;
            if (std::isinf(inv[a])) {
                if (ray.org[a] < box.lo[a] || ray.org[a] > box.hi[a]) return;
                continue;
            }
            float t0 = (box.lo[a] - ray.org[a]) * inv[a], t1 = (box.hi[a] - ray.org[a]) * inv[a];
            if (t0 > t1) std::swap(t0, t1);
            tn = std::max(tn, t0);
            tf = std::min(tf, t1);
        }
        eps = kdtree::kCullEpsilon * std::max(std::fabs(tn), std::fabs(tf));
        if (!(tn <= tf + eps)) return;
        inside = true;
        t_near = tn;
        t_far = std::max(tn, tf);
    }
};

TEST(KdTree, RaySetupClipsAsTheAxisByAxisSlabTest) {
    // Origins inside, outside and on the faces of the box; direction
    // components of +-0, subnormal, tiny and ordinary size; finite and
    // infinite tmax. Every field the walk reads must match bit for bit
    // (t_near only up to the sign of a zero, which the walk only compares).
    const BBox box{{-1, -2, -0.5f}, {3, 1, 0.5f}};
    std::mt19937 rng(71);
    std::uniform_real_distribution<float> u(-4, 4);
    const float specials[] = {0.0f, -0.0f, 1e-40f, -1e-40f, 1e-30f, -3e-20f, 0.5f, -2.0f};
    const float faces[] = {-1, 3, -2, 1, -0.5f, 0.5f};
    size_t inside = 0, parallel = 0;
    for (int i = 0; i < 20000; ++i) {
        Ray ray;
        for (int a = 0; a < 3; ++a) {
            ray.org[a] = (rng() % 4 == 0) ? faces[2 * a + rng() % 2] : u(rng);
            ray.dir[a] = (rng() % 3 == 0) ? specials[rng() % 8] : u(rng);
        }
        if (!is_traceable(ray)) continue;
        ray.tmin = (rng() % 2) ? 0.0f : u(rng) * 0.25f + 1.0f;
        ray.tmax = (rng() % 2) ? INFINITY : ray.tmin + std::fabs(u(rng));
        const AxisByAxisClip want(ray, box);
        kdtree::TraversalRay tr;
        ASSERT_EQ(tr.setup(ray, box), want.inside) << i;
        if (!want.inside) continue;
        ++inside;
        for (int a = 0; a < 3; ++a) {
            ASSERT_EQ(std::bit_cast<uint32_t>(tr.inv_dir[a]), std::bit_cast<uint32_t>(want.inv[a])) << i;
            ASSERT_EQ((tr.near_sides >> a) & 1u, (want.signs >> a) & 1u) << i;
            parallel += std::isinf(want.inv[a]) ? 1 : 0;
        }
        ASSERT_EQ(tr.t_near, want.t_near) << i;
        ASSERT_EQ(std::bit_cast<uint32_t>(tr.t_far) & 0x7fffffffu, std::bit_cast<uint32_t>(want.t_far) & 0x7fffffffu) << i;
        ASSERT_EQ(std::bit_cast<uint32_t>(tr.eps), std::bit_cast<uint32_t>(want.eps)) << i;
        // The near-side bits repeat in every four-bit group (KdNode::near_side's shift).
        for (int k = 1; k < 8; ++k) ASSERT_EQ((tr.near_sides >> (4 * k)) & 7u, tr.near_sides & 7u) << i;
    }
    EXPECT_GT(inside, 2000u);
    EXPECT_GT(parallel, 200u);
}

TEST(KdTree, RandomRaysAgreeWithBruteForce) {
    const Scene scene = test::random_triangles(test::scaled(3000), 7);
    const auto rays = random_rays(test::scaled(4000), 11, 1.5f);
    expect_agrees_with_brute_force(scene, rays);
}

TEST(KdTree, RaysStartingInsideTheSceneAgree) {
    const Scene scene = test::random_triangles(test::scaled(2000), 3, -1, 1, 0.1f);
    auto rays = random_rays(test::scaled(3000), 5, 0.9f);
    for (size_t i = 0; i < rays.size(); i += 3) rays[i].tmin = -0.5f;  // and ones reaching backwards
    for (size_t i = 1; i < rays.size(); i += 3) rays[i].tmax = 0.7f;
    expect_agrees_with_brute_force(scene, rays);
}

TEST(KdTree, AxisAlignedRaysWithZeroComponentsAgree) {
    const Scene scene = test::random_triangles(test::scaled(2000), 9);
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> pos(-1.2f, 1.2f);
    std::vector<Ray> rays;
    for (size_t i = 0; i < test::scaled(3000); ++i) {
        Vec3 d{0, 0, 0};
        d[int(i % 3)] = (i / 3) % 2 ? 1.0f : -1.0f;
        if (i % 5 == 0) d[int((i + 1) % 3)] = -0.0f;  // negative zero must behave like zero
        if (i % 7 == 0) d[int((i + 2) % 3)] = 0.5f;   // two non-zero components
        rays.push_back({{pos(rng), pos(rng), pos(rng)}, 0, d});
    }
    expect_agrees_with_brute_force(scene, rays);
}

TEST(KdTree, RayInSplitPlaneFindsHit) {
    // Rays lying exactly in the tree's own split planes, towards triangles on both sides.
    const Scene scene = test::random_triangles(test::scaled(1500), 21);
    for (const char* kind : kKinds) {
        auto accel = build_accel(kind, scene);
        const auto& tree = dynamic_cast<const KdTree&>(*accel);
        std::mt19937 rng(4);
        std::uniform_real_distribution<float> pos(-1.2f, 1.2f), dir(-1, 1);
        std::vector<Ray> rays;
        for (auto [axis, split] : top_splits(tree, 64)) {
            for (int i = 0; i < 40; ++i) {
                Ray r{{pos(rng), pos(rng), pos(rng)}, 0, {dir(rng), dir(rng), dir(rng)}};
                r.org[axis] = split;
                r.dir[axis] = i % 2 ? 0.0f : -0.0f;
                rays.push_back(r);
            }
        }
        ASSERT_FALSE(rays.empty());
        expect_agrees_with_brute_force(scene, rays, {kind});
    }
}

TEST(KdTree, CoplanarAndDuplicatedTrianglesOnSplitPlanes) {
    // A slab of triangles lying in x = 0, each twice, plus triangles lying in
    // y = 0.25 crossing it, and a cloud around: planar events at the planes
    // the SAH sweep is most tempted by.
    Scene scene = test::random_triangles(test::scaled(800), 13, -1, 1, 0.2f);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(-1, 1);
    for (int i = 0; i < 300; ++i) {
        const Vec3 c{0, u(rng), u(rng)};
        const Vec3 a = c + Vec3{0, 0.1f, 0}, b = c + Vec3{0, 0, 0.1f};
        scene.add_triangle(c, a, b);
        scene.add_triangle(c, a, b);
        scene.add_triangle({u(rng), 0.25f, u(rng)}, {u(rng), 0.25f, u(rng)}, {u(rng), 0.25f, u(rng)});
    }
    std::vector<Ray> rays = random_rays(test::scaled(3000), 8, 1.5f);
    std::uniform_real_distribution<float> dir(-1, 1);
    for (int i = 0; i < 1000; ++i) {  // rays in the planes themselves and through them
        Ray r{{u(rng), u(rng), u(rng)}, 0, {dir(rng), dir(rng), dir(rng)}};
        if (i % 2)
            r.org.x = 0, r.dir.x = 0;
        else
            r.org.y = 0.25f, r.dir.y = 0;
        rays.push_back(r);
    }
    expect_agrees_with_brute_force(scene, rays);
}

TEST(KdTree, RaysThroughSharedEdgesOfAGridAreNeverLost) {
    // A 32x32 grid of quads: rays aimed at the vertices and edge midpoints,
    // which split planes of the tree pass through.
    Scene scene;
    const int n = 32;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            const Vec3 p00{float(i), float(j), 0}, p10{float(i + 1), float(j), 0}, p01{float(i), float(j + 1), 0},
                p11{float(i + 1), float(j + 1), 0};
            scene.add_triangle(p00, p10, p11);
            scene.add_triangle(p00, p11, p01);
        }
    std::vector<Ray> rays;
    for (int i = 1; i < n; ++i)
        for (int j = 1; j < n; ++j)
            for (float h : {0.0f, 0.5f}) {
                const Vec3 target{float(i) + h, float(j), 0};
                rays.push_back({{float(i) + h, float(j), 5}, 0, {0, 0, -1}});
                rays.push_back({target + Vec3{0.3f, 0.2f, 3}, 0, Vec3{-0.3f, -0.2f, -3}});
            }
    for (const char* kind : kKinds) {
        auto tree = build_accel(kind, scene);
        std::vector<Hit> hits(rays.size());
        tree->intersect(rays, hits);
        size_t missed = 0;
        for (const Hit& h : hits) missed += !h.is_hit();
        EXPECT_EQ(missed, 0u) << kind;
        expect_agrees_with_brute_force(scene, rays, {kind});
    }
}

TEST(KdTree, SameTreeForOneAndTwoThreads) {
    const Scene scene = test::random_triangles(test::scaled(30000), 17, -1, 1, 0.05f);
    for (const char* kind : kKinds) {
        std::unique_ptr<Accel> one, two;
        with_threads(1, [&] { one = build_accel(kind, scene); });
        with_threads(2, [&] { two = build_accel(kind, scene); });
        const auto& a = dynamic_cast<const KdTree&>(*one);
        const auto& b = dynamic_cast<const KdTree&>(*two);
        ASSERT_EQ(a.nodes().size(), b.nodes().size()) << kind;
        EXPECT_EQ(0, std::memcmp(a.nodes().data(), b.nodes().data(), a.nodes().size() * sizeof(KdNode))) << kind;
        EXPECT_EQ(a.prims(), b.prims()) << kind;
    }
}

TEST(KdTree, StatsDescribeTheTree) {
    const Scene scene = test::random_triangles(test::scaled(5000), 19, -1, 1, 0.05f);
    for (const char* kind : kKinds) {
        auto accel = build_accel(kind, scene);
        const auto& tree = dynamic_cast<const KdTree&>(*accel);
        const kdtree::TreeShape s = tree.shape();
        EXPECT_EQ(s.leaves, s.inner_nodes + 1) << kind;
        EXPECT_EQ(s.inner_nodes + s.leaves, tree.nodes().size()) << kind;  // no unreachable nodes
        EXPECT_EQ(tree.padding_nodes(), 0u) << kind;
        EXPECT_LE(s.max_depth, kdtree::kMaxDepth) << kind;
        EXPECT_GE(double(s.references), double(scene.size())) << kind;  // every triangle is in some leaf
        EXPECT_GT(s.average_leaf_depth, 1.0) << kind;
        const AccelStats st = accel->stats();
        EXPECT_EQ(st.memory_bytes, accel->memory_bytes());
        bool has_sah = false;
        for (auto& [name, value] : st.figures) has_sah |= name == "sah_cost" && value > 0;
        EXPECT_TRUE(has_sah) << kind;
    }
}

TEST(KdTree, EveryTriangleIsReferenced) {
    const Scene scene = test::random_triangles(test::scaled(4000), 23, -1, 1, 0.1f);
    for (const char* kind : kKinds) {
        auto accel = build_accel(kind, scene);
        std::vector<bool> seen(scene.size());
        for (uint32_t p : dynamic_cast<const KdTree&>(*accel).prims()) seen[p] = true;
        EXPECT_EQ(std::count(seen.begin(), seen.end(), false), 0) << kind;
    }
}

TEST(KdTree, SahTreeIsCheaperThanMedianTreeOnAClusteredScene) {
    // A dense cluster in a large sparse room, the case the cost model is for.
    Scene scene = test::random_triangles(test::scaled(4000), 29, -0.05f, 0.05f, 0.01f);
    scene.append(test::random_triangles(200, 31, -10, 10, 2.0f));
    auto sah = build_accel("kdtree-sah", scene);
    auto median = build_accel("kdtree-median", scene);
    const double c_sah = dynamic_cast<const KdTree&>(*sah).sah_cost();
    const double c_median = dynamic_cast<const KdTree&>(*median).sah_cost();
    EXPECT_LT(c_sah, c_median);
}

TEST(KdTree, SahBuildOnlyCutsWhenItPays) {
    // One triangle: no split beats a leaf, so the tree is a single leaf.
    Scene scene;
    scene.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0.5f});
    kdtree::SahBuildConfig c;
    c.max_bad_refines = 0;
    c.empty_bonus = 0;
    const kdtree::KdLayout layout = kdtree::build_sah(scene, c);
    EXPECT_EQ(layout.nodes.size(), 1u);
    EXPECT_EQ(layout.refs.size(), 1u);
}

/// Whether the two layouts have the same nodes above depth `levels` (same
/// leaf status, same axis and plane in the inner nodes).
bool same_top_levels(const kdtree::KdLayout& a, const kdtree::KdLayout& b, int levels) {
    std::vector<std::pair<std::pair<uint32_t, uint32_t>, int>> stack{{{0, 0}, 0}};
    while (!stack.empty()) {
        const auto [ab, depth] = stack.back();
        stack.pop_back();
        if (depth >= levels) continue;
        const KdNode x = a.nodes[ab.first], y = b.nodes[ab.second];
        if (x.is_leaf() != y.is_leaf()) return false;
        if (x.is_leaf()) continue;
        if (x.axis() != y.axis() || x.split() != y.split()) return false;
        for (uint32_t k = 0; k < 2; ++k) stack.push_back({{x.left_child() + k, y.left_child() + k}, depth + 1});
    }
    return true;
}

TEST(KdTree, DeepTraversalCostChangesOnlyTheDeepLevels) {
    // Above deep_depth the sweep uses K_T alone, so the nodes there are those
    // of a tree built with one constant; below it the costlier step stops
    // the splitting sooner: fewer nodes, and the same hits.
    const Scene scene = test::random_triangles(test::scaled(3000), 73, -1, 1, 0.05f);
    kdtree::SahBuildConfig uniform;
    uniform.k_traversal_deep = uniform.k_traversal;
    kdtree::SahBuildConfig deep = uniform;
    deep.k_traversal_deep = 3 * uniform.k_traversal;
    deep.deep_depth = 6;
    const kdtree::KdLayout a = kdtree::build_sah(scene, uniform), b = kdtree::build_sah(scene, deep);
    EXPECT_TRUE(same_top_levels(a, b, deep.deep_depth));
    EXPECT_LT(b.nodes.size(), a.nodes.size());
    EXPECT_FALSE(same_top_levels(a, b, kdtree::kMaxDepth + 1));
    AccelConfig config;
    config.params["deep_depth"] = "6";
    auto accel = build_accel("kdtree-sah", scene, config);
    const std::vector<Ray> rays = random_rays(test::scaled(2000), 79, 1.5f);
    std::vector<Hit> expected(rays.size()), got(rays.size());
    BruteForce(scene).trace(Query::closest, rays, expected);
    accel->trace(Query::closest, rays, got);
    const Agreement ag = compare_hits(got, expected, Query::closest);
    EXPECT_EQ(ag.agree, ag.rays);
}

TEST(KdTree, ClippedBoundsContainTheTriangleInsideTheCell) {
    std::mt19937 rng(37);
    std::uniform_real_distribution<float> u(-1, 1), w(0, 1);
    const BBox cell{{-0.3f, -0.2f, -0.5f}, {0.4f, 0.6f, 0.1f}};
    for (int i = 0; i < 500; ++i) {
        const Triangle tri{{u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}};
        const auto clipped = kdtree::clip_triangle_to_box(tri, cell);
        for (int s = 0; s < 200; ++s) {
            float a = w(rng), b = w(rng);
            if (a + b > 1) a = 1 - a, b = 1 - b;
            const Vec3 p = tri.v0 + (tri.v1 - tri.v0) * a + (tri.v2 - tri.v0) * b;
            if (!cell.contains(p)) continue;
            ASSERT_TRUE(clipped.has_value()) << "a point of the triangle is in the cell";
            EXPECT_TRUE(clipped->contains(p));
        }
        if (clipped) {
            EXPECT_GE(clipped->lo.x, cell.lo.x);
            EXPECT_LE(clipped->hi.z, cell.hi.z);
        }
    }
}

TEST(KdTree, ClippingShrinksAStraddlingTriangle) {
    // A long thin diagonal triangle: its part in a corner cell is far smaller than its box.
    const Triangle tri{{0, 0, 0}, {1, 1, 0}, {1, 1.01f, 0}};
    const auto b = kdtree::clip_triangle_to_box(tri, BBox{{0, 0, 0}, {0.5f, 1, 1}});
    ASSERT_TRUE(b.has_value());
    EXPECT_LE(b->hi.y, 0.51f);
    EXPECT_FALSE(kdtree::clip_triangle_to_box(tri, BBox{{0.6f, 0, 0}, {1, 0.3f, 1}}).has_value());
}

TEST(KdTree, RejectsUnknownAndInvalidParameters) {
    const Scene scene = test::random_triangles(10, 1);
    AccelConfig typo;
    typo.params["max_detph"] = "10";
    EXPECT_THROW(build_accel("kdtree-sah", scene, typo), std::invalid_argument);
    EXPECT_THROW(build_accel("kdtree-median", scene, typo), std::invalid_argument);
    AccelConfig bad_bonus;
    bad_bonus.params["empty_bonus"] = "1.5";
    EXPECT_THROW(build_accel("kdtree-sah", scene, bad_bonus), std::invalid_argument);
    AccelConfig bad_depth;
    bad_depth.params["max_depth"] = "200";
    EXPECT_THROW(build_accel("kdtree-middle", scene, bad_depth), std::invalid_argument);
    AccelConfig bad_axis;
    bad_axis.params["axis"] = "diagonal";
    EXPECT_THROW(build_accel("kdtree-median", scene, bad_axis), std::invalid_argument);
    AccelConfig good;
    good.params["leaf_size"] = "2";
    good.params["axis"] = "round-robin";
    EXPECT_NO_THROW(build_accel("kdtree-median", scene, good));
}

TEST(KdTree, EmptySceneMissesEverything) {
    const Scene scene;
    const auto rays = random_rays(100, 3, 1);
    for (const char* kind : kKinds) {
        auto tree = build_accel(kind, scene);
        std::vector<Hit> hits(rays.size());
        tree->intersect(rays, hits);
        for (const Hit& h : hits) EXPECT_FALSE(h.is_hit());
    }
}

TEST(KdTree, CountersCountNodesAndTriangles) {
    const Scene scene = test::random_triangles(2000, 41);
    const auto rays = random_rays(500, 43, 1.5f);
    for (const char* kind : kKinds) {
        auto tree = build_accel(kind, scene);
        std::vector<Hit> fast(rays.size()), counted(rays.size());
        std::vector<TraversalCounters> counters(rays.size());
        tree->intersect(rays, fast);
        tree->trace(Query::closest, rays, counted, counters);
        uint64_t nodes = 0, tests = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            EXPECT_EQ(fast[i].prim, counted[i].prim);  // counting never changes the answer
            nodes += counters[i].nodes;
            tests += counters[i].triangles;
        }
        EXPECT_GT(nodes, rays.size());
        EXPECT_GT(tests, 0u);
        EXPECT_LT(tests, rays.size() * scene.size() / 4) << kind << " tests far fewer than brute force";
    }
}

TEST(KdTree, SimdLeavesReturnTheScalarLeavesHitsBitForBit) {
    // Small leaves and large ones (a high intersection cost makes leaves of
    // many blocks), rays from inside the scene; every field of every hit must agree.
    const Scene scene = test::random_triangles(test::scaled(3000), 47, -1, 1, 0.2f);
    const auto rays = random_rays(test::scaled(4000), 53, 1.2f);
    for (const char* cost : {"20", "400"}) {
        AccelConfig simd, scalar;
        simd.params["intersection_cost"] = scalar.params["intersection_cost"] = cost;
        scalar.params["kernel"] = "scalar";
        auto a = build_accel("kdtree-sah", scene, simd), b = build_accel("kdtree-sah", scene, scalar);
        for (Query q : {Query::closest, Query::any}) {
            std::vector<Hit> ha(rays.size()), hb(rays.size());
            a->trace(q, rays, ha);
            b->trace(q, rays, hb);
            for (size_t i = 0; i < rays.size(); ++i) {
                if (q == Query::any) {
                    EXPECT_EQ(ha[i].is_hit(), hb[i].is_hit()) << "ray " << i;
                    continue;
                }
                EXPECT_EQ(0, std::memcmp(&ha[i], &hb[i], sizeof(Hit))) << "cost " << cost << ", ray " << i;
            }
        }
    }
    AccelConfig bad;
    bad.params["kernel"] = "sse";
    EXPECT_THROW(build_accel("kdtree-sah", scene, bad), std::invalid_argument);
}

TEST(KdTree, ScalarLeafKernelAgreesWithBruteForce) {
    const Scene scene = test::random_triangles(test::scaled(2000), 59);
    const auto rays = random_rays(test::scaled(3000), 61, 1.5f);
    BruteForce reference(scene);
    AccelConfig scalar;
    scalar.params["kernel"] = "scalar";
    auto tree = build_accel("kdtree-sah", scene, scalar);
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> expected(rays.size()), got(rays.size());
        reference.trace(q, rays, expected);
        tree->trace(q, rays, got);
        const Agreement ag = compare_hits(expected, got, q);
        EXPECT_EQ(ag.agree, ag.rays);
    }
}

/// A pinhole camera's rays at (0, 0, -3) through [-1, 1]^2 at z = 0, row by row: packets of 8 mostly share signs.
std::vector<Ray> camera_rays(int width, int height) {
    std::vector<Ray> rays;
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) {
            const float px = -1 + 2 * (x + 0.5f) / float(width), py = -1 + 2 * (y + 0.5f) / float(height);
            rays.push_back({{0.1f, -0.05f, -3}, 0.0f, {px - 0.1f, py + 0.05f, 3}});
        }
    return rays;
}

TEST(KdTree, TreeletLayoutVisitsTheSameLeavesAndReturnsTheSameHits) {
    // Every hit bit for bit and every ray's node and triangle counts equal, in
    // all trace modes, with the nodes in depth-first order and in treelets.
    const Scene scene = test::random_triangles(test::scaled(4000), 67, -1, 1, 0.1f);
    std::vector<Ray> rays = random_rays(test::scaled(2000), 71, 1.5f);
    for (const Ray& r : camera_rays(64, 48)) rays.push_back(r);
    for (const char* kind : kKinds) {
        AccelConfig depth_first, treelets;
        depth_first.params["layout"] = "depth-first";
        treelets.params["layout"] = "treelets";
        auto a = build_accel(kind, scene, depth_first), b = build_accel(kind, scene, treelets);
        const auto& ta = dynamic_cast<const KdTree&>(*a);
        const auto& tb = dynamic_cast<const KdTree&>(*b);
        EXPECT_EQ(ta.prims(), tb.prims()) << kind;
        EXPECT_EQ(ta.nodes().size() + 1, tb.nodes().size()) << kind;
        EXPECT_EQ(ta.sah_cost(), tb.sah_cost()) << kind;
        for (Query q : {Query::closest, Query::any}) {
            std::vector<TraversalCounters> ca(rays.size()), cb(rays.size());
            std::vector<Hit> ha(rays.size()), hb(rays.size());
            a->trace(q, rays, ha, ca);
            b->trace(q, rays, hb, cb);
            for (size_t i = 0; i < rays.size(); ++i) {
                ASSERT_EQ(0, std::memcmp(&ha[i], &hb[i], sizeof(Hit))) << kind << ", ray " << i;
                ASSERT_EQ(ca[i].nodes, cb[i].nodes) << kind << ", ray " << i;
                ASSERT_EQ(ca[i].triangles, cb[i].triangles) << kind << ", ray " << i;
            }
            for (TraceMode mode : {TraceMode::packet, TraceMode::frustum}) {
                a->trace(q, rays, ha, {}, mode);
                b->trace(q, rays, hb, {}, mode);
                for (size_t i = 0; i < rays.size(); ++i)
                    ASSERT_EQ(0, std::memcmp(&ha[i], &hb[i], sizeof(Hit))) << kind << ", mode " << int(mode) << ", ray " << i;
            }
        }
    }
}

TEST(KdTree, TreeletLayoutPacksThreeLevelsIntoALine) {
    const Scene scene = test::random_triangles(test::scaled(4000), 73, -1, 1, 0.1f);
    AccelConfig treelets;
    treelets.params["layout"] = "treelets";
    for (const char* kind : kKinds) {
        auto accel = build_accel(kind, scene, treelets);
        const auto& tree = dynamic_cast<const KdTree&>(*accel);
        const auto& nodes = tree.nodes();
        EXPECT_EQ(tree.padding_nodes(), 1u) << kind;
        ASSERT_EQ(reinterpret_cast<uintptr_t>(nodes.data()) % 64, 0u) << kind;
        const auto line = [](uint32_t i) { return i / kdtree::kNodesPerLine; };
        size_t lines_opened = 0;
        for (uint32_t i = 0; i < nodes.size(); ++i) {
            if (nodes[i].is_leaf()) continue;
            const uint32_t c = nodes[i].left_child();
            ASSERT_EQ(c % 2, 0u) << kind << ": a sibling pair straddles a line";
            ASSERT_LT(c + 1, nodes.size()) << kind;
            if (c % kdtree::kNodesPerLine != 0) continue;
            // A pair that opens a line has its children's pairs in the same line.
            ++lines_opened;
            for (uint32_t k = 0; k < 2; ++k) {
                if (!nodes[c + k].is_leaf()) {
                    EXPECT_EQ(line(nodes[c + k].left_child()), line(c)) << kind;
                }
            }
        }
        EXPECT_GT(lines_opened, 0u) << kind;
    }
    AccelConfig bad;
    bad.params["layout"] = "van-emde-boas";
    EXPECT_THROW(build_accel("kdtree-sah", scene, bad), std::invalid_argument);
    // The layout of a single leaf is that leaf.
    const KdNode leaf = KdNode::leaf(0, 3);
    const auto one = kdtree::treelet_layout(std::span(&leaf, 1));
    ASSERT_EQ(one.size(), 1u);
    EXPECT_EQ(one[0].ref_count(), 3u);
}

}  // namespace
}  // namespace raysift
