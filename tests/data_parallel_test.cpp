// Data-parallel tracing: the partition cuts space into disjoint regions
// that hold every triangle overlapping them, balanced and deterministic; rays forwarded through the
// parts get brute force's answers on the adversarial suite, random scenes
// and a real scene, for any number of parts; the forwarding figures add up.
#include "accel/data_parallel.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "adversarial_scenes.h"
#include "raysift/accel/brute_force.h"
#include "raysift/io/mesh.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::test;

namespace {

TEST(Partition, RegionsAreDisjointAndHoldEveryTriangleThatOverlapsThem) {
    const Scene scene = random_triangles(1001, 3);
    for (int parts : {1, 2, 3, 7, 16}) {
        SCOPED_TRACE(parts);
        const auto split = partition_scene(scene, parts);
        ASSERT_EQ(split.size(), size_t(parts));
        std::vector<int> seen(scene.size(), 0);
        size_t largest = 0;
        for (const ScenePart& p : split) {
            ASSERT_EQ(p.prim_of.size(), p.scene.size());
            largest = std::max(largest, p.scene.size());
            for (size_t i = 0; i < p.scene.size(); ++i) {
                ++seen[p.prim_of[i]];
                const Triangle a = p.scene.triangle(i), b = scene.triangle(p.prim_of[i]);
                EXPECT_TRUE(a.v0 == b.v0 && a.v1 == b.v1 && a.v2 == b.v2);
            }
            for (const ScenePart& q : split) {  // regions meet at most in a plane
                if (&p == &q) continue;
                const Vec3 d = intersection(p.bounds, q.bounds).diagonal();
                EXPECT_TRUE(d.x <= 0 || d.y <= 0 || d.z <= 0);
            }
        }
        for (int s : seen) EXPECT_GE(s, 1);
        EXPECT_LE(largest, 3 * scene.size() / size_t(parts) + 1) << "the median splits balance the parts";
        // Every point of a triangle lies in the region of a part that holds it.
        std::mt19937 rng(7);
        for (uint32_t prim = 0; prim < scene.size(); prim += 13) {
            const Vec3 point = point_on(scene.triangle(prim), rng);
            bool held = false;
            for (const ScenePart& p : split)
                held |=
                    p.bounds.contains(point) && std::find(p.prim_of.begin(), p.prim_of.end(), prim) != p.prim_of.end();
            EXPECT_TRUE(held) << prim;
        }
        const auto again = partition_scene(scene, parts);
        for (size_t p = 0; p < split.size(); ++p) EXPECT_EQ(again[p].prim_of, split[p].prim_of);
    }
    EXPECT_THROW(partition_scene(scene, 0), std::invalid_argument);
}

void expect_forwarding_agrees(const Scene& scene, const std::vector<Ray>& rays, int parts, const std::string& what) {
    const DataParallelTracer tracer(scene, parts, "bvh8");
    BruteForce reference(scene);
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> want(rays.size()), got(rays.size());
        reference.trace(q, rays, want);
        const ForwardingFigures f = tracer.trace(q, rays, got);
        const Agreement a = compare_hits(got, want, q);
        EXPECT_EQ(a.agree, a.rays) << what << " parts " << parts << (q == Query::closest ? " closest" : " any")
                                   << ": only ours " << a.only_a_hits << ", only brute force " << a.only_b_hits
                                   << ", t differs " << a.t_differs;
        uint64_t visits = 0;
        for (uint64_t v : f.visits_per_part) visits += v;
        EXPECT_EQ(visits, f.visits);
        EXPECT_LE(f.forwards, f.visits);
        EXPECT_EQ(f.bytes, f.forwards * sizeof(TravellingRay));
        if (parts == 1) {
            EXPECT_EQ(f.forwards, 0u);
        }
    }
}

TEST(DataParallel, AgreesWithBruteForceOnTheAdversarialSuite) {
    for (const AdversarialCase& c : adversarial_cases()) {
        const std::vector<Ray> rays(c.rays.begin(), c.rays.begin() + ptrdiff_t(std::min<size_t>(c.rays.size(), 400)));
        expect_forwarding_agrees(c.scene, rays, 3, c.name);
    }
}

TEST(DataParallel, AgreesWithBruteForceOnRandomScenesAndRays) {
    std::mt19937 rng(11);
    const Scene scene = random_triangles(1500, 5);
    std::vector<Ray> rays;
    for (int i = 0; i < 1500; ++i) {
        const Vec3 org = random_unit(rng) * (i % 3 == 0 ? 0.5f : 3.0f);  // inside parts and outside the scene
        Ray r{org, 0.0f, random_unit(rng)};
        if (i % 7 == 0) r.dir[i % 3] = 0.0f;  // zero direction components
        if (i % 11 == 0) r.tmax = 1.0f;       // windows that end inside the scene
        rays.push_back(r);
    }
    for (int parts : {1, 2, 3, 8}) expect_forwarding_agrees(scene, rays, parts, "random");
}

// Rays along the split planes, between triangles that fall in different parts.
TEST(DataParallel, RaysInTheSplitPlanesLoseNoHits) {
    Scene grid;
    for (int i = 0; i < 16; ++i)
        for (int j = 0; j < 16; ++j) {
            const Vec3 a{float(i), float(j), 0}, b{float(i + 1), float(j), 0}, c{float(i), float(j + 1), 0};
            grid.add_triangle(a, b, c);
            grid.add_triangle(b, {float(i + 1), float(j + 1), 0}, c);
        }
    std::vector<Ray> rays;
    for (int i = 0; i <= 16; ++i)
        for (int j = 0; j <= 16; ++j) {
            rays.push_back({{float(i), float(j), 5}, 0.0f, {0, 0, -1}});             // down onto shared vertices
            rays.push_back({{float(i) + 0.5f, -1, 0}, 0.0f, {0, 1, 0}});             // in the triangles' plane
            rays.push_back({{float(i), float(j) + 0.5f, 3}, 0.0f, {0.25f, 0, -1}});  // across shared edges
        }
    for (int parts : {2, 4, 9}) expect_forwarding_agrees(grid, rays, parts, "grid");
}

TEST(DataParallel, AgreesOnARealScene) {
    const std::filesystem::path bunny =
        std::filesystem::path(RAYSIFT_SCENES_DIR) / "stanford-bunny" / "stanford-bunny.obj";
    if (!std::filesystem::exists(bunny)) GTEST_SKIP() << "no " << bunny;
    const Scene scene = load_scene(bunny.string());
    std::mt19937 rng(2);
    const BBox box = scene.bounds();
    std::vector<Ray> rays;
    for (int i = 0; i < 300; ++i) {
        const Vec3 target = point_on(scene.triangle(rng() % scene.size()), rng);
        const Vec3 org = box.center() + random_unit(rng) * length(box.diagonal());
        rays.push_back({org, 0.0f, target - org});
    }
    expect_forwarding_agrees(scene, rays, 4, "bunny");
}

}  // namespace
