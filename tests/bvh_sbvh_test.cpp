// Spatial splits (SBVH), pre-split references and the reinsertion optimiser: the trees they make
// are valid (boxes nest, every triangle is covered by the leaves that hold
// it), the replication budget holds, the trees are the same for one and two
// threads, reinsertion never raises the SAH, and the `high` preset they make
// up agrees with brute force on random, camera and adversarial rays.
#include "accel/bvh/bvh.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "adversarial_scenes.h"
#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/morton_builder.h"
#include "accel/bvh/presplit.h"
#include "accel/bvh/reinsertion.h"
#include "accel/bvh/spatial_split_builder.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "raysift/render/camera.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::bvh;
using raysift::test::expect_agrees_with_brute_force;

namespace {

std::vector<Triangle> triangles_of(const Scene& s) {
    std::vector<Triangle> t(s.size());
    for (size_t i = 0; i < s.size(); ++i) t[i] = s.triangle(i);
    return t;
}

/// Long thin triangles in random directions: their boxes overlap a lot, the case spatial splits exist for.
Scene slivers(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1, 1), off(-0.02f, 0.02f);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 a{pos(rng), pos(rng), pos(rng)}, b{pos(rng), pos(rng), pos(rng)};
        s.add_triangle(a, b, b + Vec3{off(rng), off(rng), off(rng)});
    }
    return s;
}

bool contains(const BBox& outer, const BBox& inner) {
    return outer.contains(inner.lo) && outer.contains(inner.hi);
}

BBox grown(const BBox& b, float eps) {
    return {b.lo - Vec3(eps), b.hi + Vec3(eps)};
}

/// Boxes nest, no leaf is larger than max_leaf, and each triangle is covered
/// by the leaves holding it: its vertices exactly (they are floats), sampled
/// points on it to within float rounding. Returns the number of references.
size_t expect_valid_tree(const BinaryBvh& t, std::span<const Triangle> tris, uint32_t max_leaf) {
    EXPECT_FALSE(t.empty());
    std::vector<std::vector<BBox>> leaf_boxes_of(tris.size());
    std::vector<uint32_t> stack{0};
    size_t refs = 0;
    while (!stack.empty()) {
        const Bvh2Node& n = t.nodes[stack.back()];
        stack.pop_back();
        if (n.is_leaf()) {
            EXPECT_LE(n.count, max_leaf);
            for (uint32_t i = n.index; i < n.index + n.count; ++i) leaf_boxes_of[t.prims[i]].push_back(n.bbox());
            refs += n.count;
            continue;
        }
        EXPECT_TRUE(contains(n.bbox(), t.nodes[n.index].bbox()));
        EXPECT_TRUE(contains(n.bbox(), t.nodes[n.index + 1].bbox()));
        stack.push_back(n.index), stack.push_back(n.index + 1);
    }
    const float eps = 1e-6f * length(t.nodes[0].bbox().diagonal());
    std::mt19937 rng(5);
    for (size_t p = 0; p < tris.size(); ++p) {
        const auto& boxes = leaf_boxes_of[p];
        EXPECT_FALSE(boxes.empty()) << "triangle " << p << " is in no leaf";
        auto covered = [&](const Vec3& x, float tolerance) {
            for (const BBox& b : boxes)
                if (grown(b, tolerance).contains(x)) return true;
            return false;
        };
        const Triangle& tri = tris[p];
        for (const Vec3& v : {tri.v0, tri.v1, tri.v2}) EXPECT_TRUE(covered(v, 0)) << "triangle " << p;
        for (int k = 0; k < 8; ++k) {
            const Vec3 x = test::point_on(tri, rng);
            EXPECT_TRUE(covered(x, eps)) << "triangle " << p << " sample " << k;
        }
    }
    return refs;
}

SpatialSplitBuilder::Config sbvh_config(float budget, uint32_t max_leaf = 8) {
    SpatialSplitBuilder::Config c;
    c.split_budget = budget;
    c.max_leaf = max_leaf;
    return c;
}

std::vector<Ray> random_rays(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f), dir(-1, 1);
    std::vector<Ray> rays(n);
    for (auto& r : rays) r = {{pos(rng), pos(rng), pos(rng)}, 0, {dir(rng), dir(rng), dir(rng)}};
    return rays;
}

AccelConfig high(std::map<std::string, std::string> params = {}) {
    AccelConfig c;
    c.quality = Quality::high;
    c.params = std::move(params);
    return c;
}

const char* kBvhNames[] = {"bvh2", "bvh4", "bvh8"};

}  // namespace

TEST(SpatialSplits, TreeIsValidAndCoversEveryTriangle) {
    const Scene scene = slivers(test::scaled(3000), 1);
    const auto tris = triangles_of(scene);
    for (uint32_t max_leaf : {1u, 4u, 8u}) {
        SCOPED_TRACE("max_leaf " + std::to_string(max_leaf));
        const size_t refs =
            expect_valid_tree(SpatialSplitBuilder::build(tris, sbvh_config(0.3f, max_leaf)), tris, max_leaf);
        EXPECT_GT(refs, tris.size());  // slivers do get split
    }
}

TEST(SpatialSplits, ReplicationStaysWithinTheBudget) {
    const Scene scene = slivers(test::scaled(4000), 2);
    const auto tris = triangles_of(scene);
    for (float budget : {0.0f, 0.05f, 0.3f, 1.0f}) {
        SCOPED_TRACE("budget " + std::to_string(budget));
        const BinaryBvh t = SpatialSplitBuilder::build(tris, sbvh_config(budget));
        const size_t refs = expect_valid_tree(t, tris, 8);
        EXPECT_EQ(refs, t.prims.size());
        EXPECT_LE(double(refs), std::floor(double(tris.size()) * (1.0 + budget)) + 0.5);
        if (budget == 0.0f) {
            EXPECT_EQ(refs, tris.size());
        }
    }
}

TEST(SpatialSplits, LowerSahThanObjectSplitsOnOverlappingTriangles) {
    const Scene scene = slivers(test::scaled(4000), 3);
    const auto tris = triangles_of(scene);
    const std::vector<BBox> boxes = scene.triangle_bounds();
    const std::vector<Vec3> centers = scene.triangle_centroids();
    const double binned = BinnedSahBuilder::build({boxes, centers}, {32, 8, 1, {}}).sah_cost();
    const double split = SpatialSplitBuilder::build(tris, sbvh_config(0.3f)).sah_cost();
    EXPECT_LT(split, binned);
}

TEST(SpatialSplits, HandlesDegenerateAndCoincidentTriangles) {
    Scene scene;  // every centroid at the origin, plus zero-area triangles and a plane of them
    for (int i = 0; i < 60; ++i) scene.add_triangle({-1, -1, float(i)}, {1, -1, float(-i)}, {0, 2, 0});
    for (int i = 0; i < 40; ++i) scene.add_triangle({float(i), 0, 0}, {float(i), 0, 0}, {float(i) + 1, 0, 0});
    for (int i = 0; i < 40; ++i)
        scene.add_triangle({-5, float(i) * 0.1f, 3}, {5, float(i) * 0.1f, 3}, {0, 0.05f + float(i) * 0.1f, 3});
    const auto tris = triangles_of(scene);
    expect_valid_tree(SpatialSplitBuilder::build(tris, sbvh_config(0.5f, 4)), tris, 4);
}

TEST(SpatialSplits, SameTreeForOneAndTwoThreads) {
    // Large enough at full scale for parallel subtrees and parallel binning (over 65536 references).
    const Scene scene = test::random_triangles(test::scaled(70000), 11, -1, 1, 0.05f);
    const auto tris = triangles_of(scene);
    BinaryBvh one, two;
    with_threads(1, [&] { one = SpatialSplitBuilder::build(tris, sbvh_config(0.3f)); });
    with_threads(2, [&] { two = SpatialSplitBuilder::build(tris, sbvh_config(0.3f)); });
    ASSERT_EQ(one.nodes.size(), two.nodes.size());
    EXPECT_EQ(0, std::memcmp(one.nodes.data(), two.nodes.data(), one.nodes.size() * sizeof(Bvh2Node)));
    EXPECT_EQ(one.prims, two.prims);
    EXPECT_GT(one.prims.size(), tris.size());
}

TEST(Reinsertion, NeverRaisesTheSahAndKeepsTheTreeValid) {
    for (const Scene& scene :
         {slivers(test::scaled(3000), 4), test::random_triangles(test::scaled(3000), 5, -1, 1, 0.05f)}) {
        const auto tris = triangles_of(scene);
        const std::vector<BBox> boxes = scene.triangle_bounds();
        const std::vector<Vec3> centers = scene.triangle_centroids();
        const BuildInput in{boxes, centers};
        std::vector<BinaryBvh> trees = {MortonBuilder::build(in, {4, 1, {}}),
                                        BinnedSahBuilder::build(in, {32, 4, 1, {}}),
                                        SpatialSplitBuilder::build(tris, sbvh_config(0.3f, 4))};
        for (size_t k = 0; k < trees.size(); ++k) {
            SCOPED_TRACE("tree " + std::to_string(k));
            BinaryBvh& t = trees[k];
            const double before = t.sah_cost();
            const size_t refs = t.prims.size();
            const auto report = ReinsertionOptimizer::optimize(t);
            EXPECT_DOUBLE_EQ(report.sah_before, before);
            EXPECT_LE(t.sah_cost(), before);
            EXPECT_DOUBLE_EQ(report.sah_after, t.sah_cost());
            EXPECT_EQ(expect_valid_tree(t, tris, 4), refs);
        }
    }
}

TEST(Reinsertion, ImprovesAMortonTree) {
    const Scene scene = test::random_triangles(test::scaled(3000), 5, -1, 1, 0.05f);
    const std::vector<BBox> boxes = scene.triangle_bounds();
    const std::vector<Vec3> centers = scene.triangle_centroids();
    BinaryBvh t = MortonBuilder::build({boxes, centers}, {4, 1, {}});
    const double before = t.sah_cost();
    const auto report = ReinsertionOptimizer::optimize(t);
    EXPECT_GE(report.rounds, 1u);
    EXPECT_GT(report.moves, 0u);
    EXPECT_LT(t.sah_cost(), before * 0.99);  // a Morton tree has much to gain
}

TEST(Reinsertion, LeavesTinyTreesAlone) {
    Scene scene;
    scene.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    scene.add_triangle({2, 0, 0}, {3, 0, 0}, {2, 1, 0});
    const auto tris = triangles_of(scene);
    BinaryBvh t = SpatialSplitBuilder::build(tris, sbvh_config(0.3f, 1));
    const BinaryBvh copy = t;
    ReinsertionOptimizer::optimize(t);
    EXPECT_EQ(t.prims, copy.prims);
    EXPECT_EQ(t.nodes.size(), copy.nodes.size());
}

TEST(BvhHighQuality, SameTreeForOneAndTwoThreads) {
    const Scene scene = test::random_triangles(test::scaled(20000), 6, -1, 1, 0.1f);
    BvhOptions o = parse_options(high(), BvhOptions{});
    ASSERT_EQ(o.builder, BuilderKind::sbvh);
    ASSERT_TRUE(o.reinsert);
    BinaryBvh one, two;
    with_threads(1, [&] { one = build_binary(scene, o); });
    with_threads(2, [&] { two = build_binary(scene, o); });
    ASSERT_EQ(one.nodes.size(), two.nodes.size());
    EXPECT_EQ(0, std::memcmp(one.nodes.data(), two.nodes.data(), one.nodes.size() * sizeof(Bvh2Node)));
    EXPECT_EQ(one.prims, two.prims);
}

TEST(BvhHighQuality, AgreesWithBruteForceOnRandomRays) {
    for (const Scene& scene : {slivers(test::scaled(2000), 7), test::random_triangles(test::scaled(2000), 8)}) {
        const std::vector<Ray> rays = random_rays(test::scaled(3000), 9);
        for (const char* name : kBvhNames)
            for (const char* kernel : {"simd", "scalar"})
                expect_agrees_with_brute_force(*build_accel(name, scene, high({{"kernel", kernel}})), scene, rays,
                                               std::string(name) + " " + kernel);
    }
}

TEST(BvhHighQuality, AgreesWithBruteForceOnCameraRays) {
    for (const char* name : {"cornell", "teapot-stadium"}) {
        const Scene scene = builtin_scene(name);
        const std::vector<Ray> rays = primary_rays(Camera{default_view(scene), 64, 48});
        for (const char* accel : kBvhNames)
            expect_agrees_with_brute_force(*build_accel(accel, scene, high()), scene, rays,
                                           std::string(accel) + " on " + name);
    }
}

TEST(BvhHighQuality, AgreesWithBruteForceOnAdversarialScenes) {
    for (const test::AdversarialCase& c : test::adversarial_cases())
        for (const auto& [accel, budget] : {std::pair{"bvh2", "0.3"}, {"bvh8", "0.3"}, {"bvh8", "2"}})
            expect_agrees_with_brute_force(*build_accel(accel, c.scene, high({{"split_budget", budget}})), c.scene,
                                           c.rays, std::string(accel) + " on " + c.name + " budget " + budget);
}

TEST(BvhHighQuality, ParamsAreCheckedAndSweepStaysAvailable) {
    const Scene scene = test::random_triangles(200, 10);
    EXPECT_THROW(build_accel("bvh8", scene, high({{"split_budget", "-1"}})), std::invalid_argument);
    EXPECT_THROW(build_accel("bvh8", scene, high({{"reinsert", "2"}})), std::invalid_argument);
    EXPECT_THROW(build_accel("bvh8", scene, high({{"builder", "nope"}})), std::invalid_argument);
    const BvhOptions sweep = parse_options(high({{"builder", "sweep"}, {"reinsert", "0"}}), BvhOptions{});
    EXPECT_EQ(sweep.builder, BuilderKind::sweep);
    EXPECT_FALSE(sweep.reinsert);
    AccelConfig medium;
    medium.params["builder"] = "sbvh";
    EXPECT_EQ(parse_options(medium, BvhOptions{}).builder, BuilderKind::sbvh);
    EXPECT_FALSE(parse_options(medium, BvhOptions{}).reinsert);
}

namespace {

BvhOptions presplit_options(float budget, uint32_t max_leaf = 8) {
    BvhOptions o;
    o.builder = BuilderKind::binned;
    o.presplit = budget;
    o.max_leaf = max_leaf;
    return o;
}

}  // namespace

TEST(Presplit, TreeIsValidAndCoversEveryTriangle) {
    const Scene scene = slivers(test::scaled(3000), 12);
    const auto tris = triangles_of(scene);
    for (uint32_t max_leaf : {1u, 8u}) {
        SCOPED_TRACE("max_leaf " + std::to_string(max_leaf));
        const size_t refs = expect_valid_tree(build_binary(scene, presplit_options(0.3f, max_leaf)), tris, max_leaf);
        EXPECT_GT(refs, tris.size());  // slivers do get cut
    }
}

TEST(Presplit, StaysWithinTheBudgetAndCutsEachTriangleWithinItsBox) {
    const Scene scene = slivers(test::scaled(4000), 13);
    const std::vector<BBox> boxes = scene.triangle_bounds();
    for (float budget : {0.0f, 0.05f, 0.3f, 2.0f}) {
        SCOPED_TRACE("budget " + std::to_string(budget));
        const PresplitRefs out = presplit_triangles(scene, budget);
        const auto refs = out.refs.span();
        EXPECT_LE(double(refs.size()), std::floor(double(scene.size()) * (1.0 + budget)) + 0.5);
        if (budget == 0.0f) {
            EXPECT_EQ(refs.size(), scene.size());
        }
        std::vector<int> pieces(scene.size());
        BBox box, cbox;
        for (size_t i = 0; i < refs.size(); ++i) {
            ++pieces[refs[i].id];
            EXPECT_TRUE(contains(boxes[refs[i].id], refs[i].box)) << "reference " << i;
            EXPECT_TRUE(i == 0 || refs[i - 1].id <= refs[i].id);  // in triangle order
            box.extend(refs[i].box), cbox.extend(refs[i].center);
        }
        for (size_t t = 0; t < scene.size(); ++t) EXPECT_GE(pieces[t], 1) << "triangle " << t;
        EXPECT_EQ(box, out.box);
        EXPECT_EQ(cbox, out.cbox);
    }
}

TEST(Presplit, LowerSahThanUnsplitOnOverlappingTriangles) {
    const Scene scene = slivers(test::scaled(4000), 14);
    EXPECT_LT(build_binary(scene, presplit_options(0.3f)).sah_cost(), build_binary(scene, presplit_options(0)).sah_cost());
}

TEST(Presplit, HandlesDegenerateAndCoincidentTriangles) {
    Scene scene;  // as the spatial split test: shared centroids, zero-area triangles, a plane of slivers
    for (int i = 0; i < 60; ++i) scene.add_triangle({-1, -1, float(i)}, {1, -1, float(-i)}, {0, 2, 0});
    for (int i = 0; i < 40; ++i) scene.add_triangle({float(i), 0, 0}, {float(i), 0, 0}, {float(i) + 1, 0, 0});
    for (int i = 0; i < 40; ++i)
        scene.add_triangle({-5, float(i) * 0.1f, 3}, {5, float(i) * 0.1f, 3}, {0, 0.05f + float(i) * 0.1f, 3});
    const auto tris = triangles_of(scene);
    expect_valid_tree(build_binary(scene, presplit_options(0.5f, 4)), tris, 4);
    const PresplitRefs refs = presplit_triangles(scene, 4.0f);
    std::vector<int> pieces(scene.size());
    for (const auto& r : refs.refs.span()) ++pieces[r.id];
    for (size_t t = 60; t < 100; ++t) EXPECT_EQ(pieces[t], 1) << "zero-area triangle " << t << " was cut";
}

TEST(Presplit, SameReferencesAndTreeForOneAndTwoThreads) {
    const Scene scene = slivers(test::scaled(20000), 15);
    PresplitRefs one, two;
    with_threads(1, [&] { one = presplit_triangles(scene, 0.3f); });
    with_threads(2, [&] { two = presplit_triangles(scene, 0.3f); });
    ASSERT_EQ(one.refs.size(), two.refs.size());
    EXPECT_EQ(0, std::memcmp(one.refs.data(), two.refs.data(), one.refs.size() * sizeof(one.refs[0])));
    BinaryBvh t1, t2;
    with_threads(1, [&] { t1 = build_binary(scene, presplit_options(0.3f)); });
    with_threads(2, [&] { t2 = build_binary(scene, presplit_options(0.3f)); });
    ASSERT_EQ(t1.nodes.size(), t2.nodes.size());
    EXPECT_EQ(0, std::memcmp(t1.nodes.data(), t2.nodes.data(), t1.nodes.size() * sizeof(Bvh2Node)));
    EXPECT_EQ(t1.prims, t2.prims);
}

TEST(Presplit, DefaultBvhsAgreeWithBruteForceOnSlivers) {
    const Scene scene = slivers(test::scaled(2000), 16);
    const std::vector<Ray> rays = random_rays(test::scaled(3000), 17);
    for (const char* name : kBvhNames)
        for (const char* kernel : {"simd", "scalar"})
            expect_agrees_with_brute_force(*build_accel(name, scene, AccelConfig{Quality::medium, {{"kernel", kernel}}}),
                                           scene, rays, std::string(name) + " " + kernel);
}
