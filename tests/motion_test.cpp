// Motion blur: every structure that traces moving geometry (capabilities
// .motion, every registry variant) gives brute force's hits at ray times in
// the shutter, on fast and slow linear motion, on multi-step motion at times
// on and between the steps (0 and 1 included), and on triangles that
// collapse at some time. Structures without motion refuse a moving scene;
// times change nothing over a static scene; a trace without times is a
// trace at time 0; motion-bvh builds and traces the same for any thread
// count. Brute force itself is checked against a triangle moving in z.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "accel/motion_bvh/motion_bvh.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::test;

namespace {

/// n small random triangles in [-1, 1]^3, each translated by a random
/// vector of length up to `travel` over the shutter (two time steps).
Scene linear_motion(size_t n, float travel, uint32_t seed) {
    Scene s = random_triangles(n, seed, -1, 1, 0.1f);
    std::mt19937 rng(seed + 1);
    std::uniform_real_distribution<float> d(-1, 1);
    std::vector<Vec3> end = s.positions;
    for (size_t t = 0; t < s.size(); ++t) {
        const Vec3 move = Vec3{d(rng), d(rng), d(rng)} * travel;
        for (uint32_t v : s.indices[t]) end[v] = end[v] + move;
    }
    s.time_steps = {s.positions, end};
    s.name = "linear-motion";
    return s;
}

/// n random triangles spinning about the y axis through the origin by a
/// quarter turn, sampled at `steps` time steps (piecewise linear motion).
Scene spinning(size_t n, int steps, uint32_t seed) {
    Scene s = random_triangles(n, seed, -1, 1, 0.15f);
    s.time_steps.resize(steps);
    for (int k = 0; k < steps; ++k) {
        const float a = 0.5f * std::numbers::pi_v<float> * float(k) / float(steps - 1);
        for (const Vec3& p : s.positions)
            s.time_steps[k].push_back({std::cos(a) * p.x + std::sin(a) * p.z, p.y, -std::sin(a) * p.x + std::cos(a) * p.z});
    }
    s.positions = s.time_steps[0];
    s.name = "spinning";
    return s;
}

/// Rays from a sphere around the scene towards points inside its bounds.
std::vector<Ray> rays_into(const Scene& scene, size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    const BBox b = scene.bounds();
    const Vec3 c = b.center(), d = b.diagonal();
    const float radius = std::max({d.x, d.y, d.z});
    std::vector<Ray> rays(n);
    for (Ray& r : rays) {
        const Vec3 target = b.lo + Vec3{u(rng) * d.x, u(rng) * d.y, u(rng) * d.z};
        const Vec3 from = c + normalize(Vec3{u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f}) * radius;
        r = {from, 0.0f, target - from, std::numeric_limits<float>::infinity()};
    }
    return rays;
}

/// A time per ray: random in [0, 1], with 0, 1, every step time and every
/// mid-step time among them.
std::vector<float> times_for(size_t n, const Scene& scene, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<float> special = {0.0f, 1.0f};
    const size_t steps = scene.time_step_count();
    for (size_t k = 0; k + 1 < steps; ++k) {
        special.push_back(float(k) / float(steps - 1));
        special.push_back((float(k) + 0.5f) / float(steps - 1));
    }
    std::vector<float> t(n);
    for (size_t i = 0; i < n; ++i) t[i] = i % 4 == 0 ? special[(i / 4) % special.size()] : u(rng);
    return t;
}

std::vector<RegistryVariant> motion_variants() {
    std::vector<RegistryVariant> out;
    for (const RegistryVariant& v : registry_variants())
        if (v.variant->capabilities.motion) out.push_back(v);
    return out;
}

/// Expects `accel` to give the hits of brute force at the rays' times:
/// within the spec's tolerance, and bit for bit for a watertight structure.
void expect_agrees_at_times(const RegistryVariant& v, const Scene& scene, std::span<const Ray> rays,
                            std::span<const float> times, const std::string& what) {
    const auto reference = build_accel("brute-force", scene);
    const auto accel = v.build(scene);
    ASSERT_EQ(accel->moving(), scene.moving());
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> want(rays.size()), got(rays.size());
        reference->trace(q, rays, times, want);
        accel->trace(q, rays, times, got);
        const Agreement a = compare_hits(got, want, q);
        EXPECT_EQ(a.agree, a.rays) << what << (q == Query::closest ? " closest" : " any") << ": only ours "
                                   << a.only_a_hits << ", only brute force " << a.only_b_hits << ", t differs "
                                   << a.t_differs;
        if (q == Query::closest && v.info->watertight) {
            size_t exact = 0;
            for (size_t i = 0; i < rays.size(); ++i)
                exact += got[i].prim == want[i].prim && (!got[i].is_hit() || got[i].t == want[i].t);
            EXPECT_EQ(exact, rays.size()) << what << ": a watertight structure gives brute force's hits exactly";
        }
        if (v.variant->capabilities.counts_traversal) {
            std::vector<Hit> counted(rays.size());
            std::vector<TraversalCounters> counters(rays.size());
            accel->trace(q, rays, times, counted, counters);
            EXPECT_EQ(compare_hits(counted, got, q).agree, rays.size()) << what << ": counting changes no hit";
            uint64_t tests = 0;
            for (const auto& c : counters) tests += c.triangles;
            EXPECT_GT(tests, 0u) << what << ": counters count";
        }
    }
}

class MotionAgreement : public ::testing::TestWithParam<RegistryVariant> {};

TEST_P(MotionAgreement, FastLinearMotion) {
    const Scene scene = linear_motion(scaled(400), 1.0f, 11);
    const auto rays = rays_into(scene, scaled(1500), 12);
    expect_agrees_at_times(GetParam(), scene, rays, times_for(rays.size(), scene, 13), "fast linear motion");
}

TEST_P(MotionAgreement, SlowLinearMotion) {
    const Scene scene = linear_motion(scaled(400), 0.02f, 21);
    const auto rays = rays_into(scene, scaled(1500), 22);
    expect_agrees_at_times(GetParam(), scene, rays, times_for(rays.size(), scene, 23), "slow linear motion");
}

TEST_P(MotionAgreement, MultiStepMotionOnAndBetweenSteps) {
    const Scene scene = spinning(scaled(300), 5, 31);
    const auto rays = rays_into(scene, scaled(1500), 32);
    expect_agrees_at_times(GetParam(), scene, rays, times_for(rays.size(), scene, 33), "spinning, 5 steps");
}

TEST_P(MotionAgreement, TrianglesThatCollapse) {
    // Triangle 0 lies flat (v2 on v0) at time 0.5, triangle 1 has zero area at
    // time 0 (step 0) and opens by time 1; both lie in z = 0.
    Scene s;
    s.name = "collapsing";
    s.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    s.add_triangle({2, 0, 0}, {3, 0, 0}, {2.5f, 0, 0});
    s.time_steps = {s.positions, s.positions};
    s.time_steps[1][2] = {0, -1, 0};
    s.time_steps[1][5] = {2.5f, 1, 0};
    const auto ray_at = [](float x, float y) { return Ray{{x, y, 1}, 0, {0, 0, -1}}; };
    const std::vector<Ray> rays = {ray_at(0.25f, 0.0f), ray_at(0.1f, 0.1f), ray_at(0.1f, 0.1f), ray_at(0.1f, -0.1f),
                                   ray_at(2.5f, 0.0f),  ray_at(2.5f, 0.0f), ray_at(2.5f, 0.2f), ray_at(2.5f, 0.2f)};
    const std::vector<float> times = {0.5f, 0.5f, 0.25f, 0.75f, 0.0f, 1.0f, 0.0f, 1.0f};
    const auto accel = GetParam().build(s);
    std::vector<Hit> hits(rays.size());
    accel->trace(Query::closest, rays, times, hits);
    EXPECT_FALSE(hits[0].is_hit()) << "on triangle 0 when it is flat";
    EXPECT_FALSE(hits[1].is_hit()) << "inside triangle 0's old place when it is flat";
    EXPECT_EQ(hits[2].prim, 0u) << "triangle 0 before it collapses";
    EXPECT_EQ(hits[3].prim, 0u) << "triangle 0 after it turned over";
    EXPECT_FALSE(hits[4].is_hit()) << "triangle 1 has zero area at time 0";
    EXPECT_FALSE(hits[6].is_hit());
    EXPECT_EQ(hits[7].prim, 1u) << "triangle 1 at time 1";
    expect_agrees_at_times(GetParam(), s, rays, times, "collapsing triangles");
}

TEST_P(MotionAgreement, TimesChangeNothingOverAStaticScene) {
    const Scene scene = random_triangles(scaled(300), 41);
    const auto rays = rays_into(scene, scaled(800), 42);
    const auto times = times_for(rays.size(), linear_motion(1, 1, 1), 43);
    const auto accel = GetParam().build(scene);
    EXPECT_FALSE(accel->moving());
    std::vector<Hit> plain(rays.size()), timed(rays.size());
    accel->trace(Query::closest, rays, plain);
    accel->trace(Query::closest, rays, times, timed);
    EXPECT_EQ(compare_hits(timed, plain, Query::closest).agree, rays.size());
    expect_agrees_with_brute_force(*accel, scene, rays, GetParam().label() + " static");
}

TEST_P(MotionAgreement, NoTimesIsTimeZero) {
    const Scene scene = linear_motion(scaled(300), 1.0f, 51);
    const auto rays = rays_into(scene, scaled(800), 52);
    const auto accel = GetParam().build(scene);
    std::vector<Hit> plain(rays.size()), zero(rays.size());
    const std::vector<float> zeros(rays.size(), 0.0f);
    for (Query q : {Query::closest, Query::any}) {
        accel->trace(q, rays, plain);
        accel->trace(q, rays, zeros, zero);
        EXPECT_EQ(compare_hits(plain, zero, q).agree, rays.size());
    }
}

TEST_P(MotionAgreement, OutOfShutterTimesAreClamped) {
    const Scene scene = linear_motion(scaled(200), 1.0f, 61);
    const auto rays = rays_into(scene, scaled(400), 62);
    const auto accel = GetParam().build(scene);
    std::vector<float> outside(rays.size()), clamped(rays.size());
    for (size_t i = 0; i < rays.size(); ++i) {
        outside[i] = i % 2 ? 1.5f : -0.5f;
        clamped[i] = i % 2 ? 1.0f : 0.0f;
    }
    std::vector<Hit> a(rays.size()), b(rays.size());
    accel->trace(Query::closest, rays, outside, a);
    accel->trace(Query::closest, rays, clamped, b);
    EXPECT_EQ(compare_hits(a, b, Query::closest).agree, rays.size());
}

INSTANTIATE_TEST_SUITE_P(Motion, MotionAgreement, ::testing::ValuesIn(motion_variants()), variant_param_name);

TEST(Motion, BruteForceTracesTheTriangleAtTheRayTime) {
    // One triangle moving from z = 0 to z = -2: a ray along -z from z = 1
    // meets it at t = 1 + 2 time.
    Scene s;
    s.add_triangle({-1, -1, 0}, {1, -1, 0}, {0, 1, 0});
    s.time_steps = {s.positions, s.positions};
    for (Vec3& p : s.time_steps[1]) p.z = -2;
    const auto accel = build_accel("brute-force", s);
    const std::vector<Ray> rays(3, Ray{{0, 0, 1}, 0, {0, 0, -1}});
    const std::vector<float> times = {0.0f, 0.5f, 1.0f};
    std::vector<Hit> hits(3);
    accel->trace(Query::closest, rays, times, hits);
    EXPECT_FLOAT_EQ(hits[0].t, 1.0f);
    EXPECT_FLOAT_EQ(hits[1].t, 2.0f);
    EXPECT_FLOAT_EQ(hits[2].t, 3.0f);
}

TEST(Motion, StaticStructuresRefuseAMovingScene) {
    const Scene scene = linear_motion(10, 1.0f, 71);
    size_t refused = 0;
    for (const AccelInfo& info : accel_registry()) {
        if (info.capabilities.motion) continue;
        try {
            build_accel(info.name, scene);
            ADD_FAILURE() << info.name << " built a moving scene";
        } catch (const std::invalid_argument& e) {
            const std::string msg = e.what();
            EXPECT_NE(msg.find("does not trace moving geometry"), std::string::npos) << msg;
            EXPECT_NE(msg.find("motion-bvh"), std::string::npos) << msg;
            EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line: " << msg;
            ++refused;
        }
    }
    EXPECT_GT(refused, 0u);
}

TEST(Motion, MotionStructuresAreRegistered) {
    EXPECT_TRUE(find_accel("brute-force").capabilities.motion);
    EXPECT_TRUE(find_accel("motion-bvh").capabilities.motion);
    EXPECT_GE(find_accel("motion-bvh").variants.size(), 3u);
}

TEST(Motion, TemporalSplitsWhereMotionIsFast) {
    // Spinning triangles: their linear bounds over the whole shutter are
    // loose, so the motion SAH splits time; with temporal-splits=off it does not.
    const Scene scene = spinning(2000, 9, 81);
    auto splits = [&](const AccelConfig& config) {
        const auto accel = build_accel("motion-bvh", scene, config);
        for (const auto& [name, value] : accel->stats().figures)
            if (name == "temporal_splits") return value;
        return -1.0;
    };
    EXPECT_GT(splits({}), 0.0);
    EXPECT_EQ(splits({.params = {{"temporal-splits", "off"}}}), 0.0);
}

TEST(Motion, MotionBvhIsTheSameForAnyThreadCount) {
    // Spinning triangles, and fast motion (four time segments).
    for (const Scene& scene : {spinning(3000, 5, 101), builtin_scene("moving-fast")}) {
        const auto rays = rays_into(scene, 2000, 102);
        const auto times = times_for(rays.size(), scene, 103);
        std::vector<std::pair<std::string, double>> figures[3];
        std::vector<Hit> hits[3];
        const unsigned threads[3] = {1, 2, 4};
        for (int i = 0; i < 3; ++i)
            with_threads(threads[i], [&] {
                const auto accel = build_accel("motion-bvh", scene);
                figures[i] = accel->stats().figures;
                hits[i].resize(rays.size());
                accel->trace(Query::closest, rays, times, hits[i]);
            });
        for (int i = 1; i < 3; ++i) {
            EXPECT_EQ(figures[0], figures[i]) << scene.name << ": the same tree";
            EXPECT_EQ(std::memcmp(hits[0].data(), hits[i].data(), rays.size() * sizeof(Hit)), 0)
                << scene.name << ": the same hits";
        }
    }
}

TEST(Motion, RaysAtTheTimeSegmentBoundaryAgree) {
    // On fast motion the root splits time and its halves split it again, so
    // the tree has one root per quarter of the shutter and a ray starts at
    // the one its time falls in; at a boundary (and one ulp either side)
    // either root must give brute force's hits.
    const Scene scene = builtin_scene("moving-fast");
    const auto accel = build_accel("motion-bvh", scene);
    double segments = 0;
    for (const auto& [name, value] : accel->stats().figures)
        if (name == "time_segments") segments = value;
    ASSERT_EQ(segments, 4.0) << "the root and its halves split time on fast motion";
    const auto rays = rays_into(scene, scaled(96), 93);
    std::vector<float> times(rays.size());
    for (size_t i = 0; i < times.size(); ++i) {
        const float boundary = 0.25f * float(1 + (i / 3) % 3);
        times[i] = i % 3 == 0 ? boundary : std::nextafter(boundary, i % 3 == 1 ? 0.0f : 1.0f);
    }
    for (const RegistryVariant& v : motion_variants())
        if (v.info->name == "motion-bvh") expect_agrees_at_times(v, scene, rays, times, "boundary " + v.label());
}

TEST(Motion, MovingBuiltinsAreDeterministicAndTraceLikeBruteForce) {
    for (const char* name : {"moving-fast", "moving-slow"}) {
        const Scene a = builtin_scene(name), b = builtin_scene(name);
        ASSERT_TRUE(a.moving()) << name;
        EXPECT_EQ(a.time_step_count(), 5u);
        EXPECT_EQ(a.time_steps, b.time_steps) << name << " is deterministic";
        EXPECT_EQ(a.indices, b.indices);
        const auto rays = rays_into(a, scaled(64), 91);
        const auto times = times_for(rays.size(), a, 92);
        for (const RegistryVariant& v : motion_variants())
            if (v.is_default() && v.info->name != "brute-force")
                expect_agrees_at_times(v, a, rays, times, std::string(name) + " " + v.label());
    }
}

}  // namespace

namespace {

/// Triangle ids in the leaves of `tree` (indexed leaves), sorted; and the
/// wide nodes' children in all.
std::vector<uint32_t> leaf_prims_of(const motion::MotionBvh<8>& tree, size_t& children) {
    std::vector<uint32_t> prims;
    for (const auto& block : tree.index_blocks)
        for (uint32_t p : block.prim)
            if (p != kInvalidPrim) prims.push_back(p);
    children = 0;
    for (const auto& node : tree.nodes)
        for (const auto& c : node.child) children += c.bits != motion::MotionRef::kEmpty;
    std::sort(prims.begin(), prims.end());
    return prims;
}

TEST(Motion, SahCollapseKeepsEveryReferenceInFullerNodes) {
    // The SAH collapse spreads the same binary tree over the wide nodes'
    // slots: the leaves hold the same references as the greedy collapse's,
    // in fewer nodes whose slots are fuller, and it traces
    // like brute force (the greedy collapse and two time segments too).
    const Scene scene = linear_motion(scaled(3000), 1.5f, 111);
    motion::MotionOptions options;
    options.indexed_leaves = true;
    const auto sah = motion::MotionBvh<8>::build(scene, options);
    options.sah_collapse = false;
    const auto greedy = motion::MotionBvh<8>::build(scene, options);
    size_t sah_children = 0, greedy_children = 0;
    EXPECT_EQ(leaf_prims_of(sah, sah_children), leaf_prims_of(greedy, greedy_children));
    EXPECT_EQ(sah.references, greedy.references);
    EXPECT_LT(sah.nodes.size(), greedy.nodes.size());
    EXPECT_GT(double(sah_children) / double(sah.nodes.size()), double(greedy_children) / double(greedy.nodes.size()));

    const auto rays = rays_into(scene, scaled(2000), 112);
    const auto times = times_for(rays.size(), scene, 113);
    const auto reference = build_accel("brute-force", scene);
    for (const char* collapse : {"collapse=sah", "collapse=greedy", "segments=2"}) {
        const std::string kv = collapse;
        const auto accel =
            build_accel("motion-bvh", scene, {.params = {{kv.substr(0, kv.find('=')), kv.substr(kv.find('=') + 1)}}});
        std::vector<Hit> want(rays.size()), got(rays.size());
        reference->trace(Query::closest, rays, times, want);
        accel->trace(Query::closest, rays, times, got);
        size_t exact = 0;
        for (size_t i = 0; i < rays.size(); ++i)
            exact += got[i].prim == want[i].prim && (!got[i].is_hit() || got[i].t == want[i].t);
        EXPECT_EQ(exact, rays.size()) << collapse;
    }
}

}  // namespace
