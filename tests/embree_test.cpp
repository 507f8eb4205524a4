// The embree reference backend: the same hits as brute force, the same
// conventions (ids, barycentrics, misses, occlusion records) as raysift.
#ifdef RAYSIFT_HAVE_EMBREE

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/core/parallel.h"
#include "test_support.h"

using namespace raysift;

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

/// Rays from random points of a box around the scene towards random points
/// inside it; every fourth ray is a finite segment, so tmax is exercised too.
std::vector<Ray> random_rays(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> outer(-2.0f, 2.0f), inner(-1.0f, 1.0f), len(0.2f, 2.0f);
    std::vector<Ray> rays(n);
    for (size_t i = 0; i < n; ++i) {
        Vec3 o{outer(rng), outer(rng), outer(rng)};
        Vec3 target{inner(rng), inner(rng), inner(rng)};
        rays[i] = {o, 0.0f, target - o, i % 4 == 0 ? len(rng) : kInf};
    }
    return rays;
}

std::vector<Hit> trace(const Accel& accel, Query q, const std::vector<Ray>& rays, TraceMode mode = TraceMode::single) {
    std::vector<Hit> hits(rays.size());
    accel.trace(q, rays, hits, {}, mode);
    return hits;
}

/// Embree's hits in both modes against the reference's.
void expect_agreement(const Accel& accel, const Scene& scene, Query q, const std::vector<Ray>& rays) {
    const auto reference = trace(BruteForce(scene), q, rays);
    for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
        SCOPED_TRACE(mode == TraceMode::single ? "single rays" : "packets");
        const Agreement a = compare_hits(reference, trace(accel, q, rays, mode), q);
        EXPECT_GE(a.fraction(), 0.9999) << "only brute force hit: " << a.only_a_hits
                                        << ", only embree hit: " << a.only_b_hits << ", t differs: " << a.t_differs;
    }
}

/// One triangle in the z = 0 plane: v0 at the origin, v1 on +x, v2 on +y.
Scene unit_triangle() {
    Scene s;
    s.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    return s;
}

}  // namespace

TEST(Embree, IsRegisteredAsANonWatertightReference) {
    const AccelInfo& info = find_accel("embree");
    EXPECT_TRUE(info.reference);
    EXPECT_FALSE(info.watertight);
    auto accel = build_accel("embree", unit_triangle());
    EXPECT_TRUE(accel->has_packets());
    EXPECT_FALSE(accel->counts_traversal());
}

TEST(Embree, RejectsUnknownParameters) {
    AccelConfig config;
    config.params["leaf_size"] = "4";
    EXPECT_THROW(build_accel("embree", unit_triangle(), config), std::invalid_argument);
}

TEST(Embree, RejectsIndicesOutsideTheVertexArray) {
    Scene scene = unit_triangle();
    scene.indices.push_back({0, 1, 3});
    EXPECT_THROW(build_accel("embree", scene), std::invalid_argument);
}

TEST(Embree, ClosestHitsAgreeWithBruteForceOnRandomScenes) {
    for (uint32_t seed : {1u, 2u, 3u}) {
        const Scene scene = test::random_triangles(test::scaled(3000), seed);
        const auto rays = random_rays(test::scaled(20000), seed + 100);
        auto accel = build_accel("embree", scene);
        expect_agreement(*accel, scene, Query::closest, rays);
    }
}

TEST(Embree, OcclusionAgreesWithBruteForceOnRandomScenes) {
    for (uint32_t seed : {4u, 5u}) {
        const Scene scene = test::random_triangles(test::scaled(3000), seed);
        const auto rays = random_rays(test::scaled(20000), seed + 100);
        auto accel = build_accel("embree", scene);
        expect_agreement(*accel, scene, Query::any, rays);
    }
}

TEST(Embree, EveryQualityPresetBuildsAndAgrees) {
    const Scene scene = test::random_triangles(test::scaled(5000), 7);
    const auto rays = random_rays(test::scaled(10000), 8);
    for (Quality q : {Quality::low, Quality::medium, Quality::high}) {
        SCOPED_TRACE(to_string(q));
        AccelConfig config;
        config.quality = q;
        auto accel = build_accel("embree", scene, config);
        EXPECT_GT(accel->memory_bytes(), 0u);
        expect_agreement(*accel, scene, Query::closest, rays);
        expect_agreement(*accel, scene, Query::any, rays);
    }
}

TEST(Embree, BarycentricsWeightV1AndV2) {
    auto accel = build_accel("embree", unit_triangle());
    const Hit h = trace(*accel, Query::closest, {Ray{{0.2f, 0.3f, -1.0f}, 0, {0, 0, 2}, kInf}})[0];
    ASSERT_TRUE(h.is_hit());
    EXPECT_EQ(h.prim, 0u);
    EXPECT_NEAR(h.t, 0.5f, 1e-6f);  // in units of the unnormalised direction
    EXPECT_NEAR(h.u, 0.2f, 1e-6f);  // the weight of v1 = (1, 0, 0)
    EXPECT_NEAR(h.v, 0.3f, 1e-6f);  // the weight of v2 = (0, 1, 0)
}

TEST(Embree, HitsReconstructTheHitPointOnRandomScenes) {
    const Scene scene = test::random_triangles(test::scaled(2000), 11);
    const auto rays = random_rays(test::scaled(5000), 12);
    auto accel = build_accel("embree", scene);
    size_t hits = 0;
    const auto result = trace(*accel, Query::closest, rays);
    for (size_t i = 0; i < rays.size(); ++i) {
        if (!result[i].is_hit()) continue;
        ++hits;
        const Hit& h = result[i];
        ASSERT_LT(h.prim, scene.size());
        const Triangle t = scene.triangle(h.prim);
        const Vec3 from_bary = t.v0 * (1 - h.u - h.v) + t.v1 * h.u + t.v2 * h.v;
        EXPECT_LT(length(from_bary - rays[i].at(h.t)), 1e-4f) << "ray " << i;
    }
    EXPECT_GT(hits, rays.size() / 10);
}

TEST(Embree, PrimitiveIdsFollowTheSceneOrder) {
    Scene scene;  // three parallel triangles at z = 1, 2, 3 added out of depth order
    for (float z : {2.0f, 1.0f, 3.0f}) scene.add_triangle({-1, -1, z}, {1, -1, z}, {0, 1, z});
    auto accel = build_accel("embree", scene);
    const Hit h = trace(*accel, Query::closest, {Ray{{0, 0, 0}, 0, {0, 0, 1}, kInf}})[0];
    EXPECT_EQ(h.prim, 1u);
    EXPECT_NEAR(h.t, 1.0f, 1e-6f);
    const Hit back = trace(*accel, Query::closest, {Ray{{0, 0, 5}, 0, {0, 0, -1}, kInf}})[0];
    EXPECT_EQ(back.prim, 2u);  // back faces are hit too
}

TEST(Embree, RayWindowIsHonoured) {
    auto accel = build_accel("embree", unit_triangle());
    const Vec3 o{0.25f, 0.25f, -1.0f}, d{0, 0, 1};
    const std::vector<Ray> rays = {
        {o, 0.0f, d, 0.5f},            // ends before the triangle
        {o, 1.5f, d, kInf},            // starts after it
        {o, 0.0f, d, 2.0f},            // contains it
        {o, -3.0f, {0, 0, -1}, kInf},  // negative tmin reaches back to it at t = -1
    };
    for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
        const auto h = trace(*accel, Query::closest, rays, mode);
        EXPECT_FALSE(h[0].is_hit());
        EXPECT_FALSE(h[1].is_hit());
        ASSERT_TRUE(h[2].is_hit());
        EXPECT_NEAR(h[2].t, 1.0f, 1e-6f);
        ASSERT_TRUE(h[3].is_hit());
        EXPECT_NEAR(h[3].t, -1.0f, 1e-5f);
        const auto occ = trace(*accel, Query::any, rays, mode);
        EXPECT_FALSE(occ[0].is_hit());
        EXPECT_FALSE(occ[1].is_hit());
        EXPECT_TRUE(occ[2].is_hit());
        EXPECT_TRUE(occ[3].is_hit());
    }
}

TEST(Embree, OccludedRaysGetAValidRecord) {
    auto accel = build_accel("embree", unit_triangle());
    for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
        const auto h = trace(*accel, Query::any, {Ray{{0.25f, 0.25f, -1.0f}, 0.5f, {0, 0, 1}, 10.0f}}, mode);
        ASSERT_TRUE(h[0].is_hit());
        EXPECT_LT(h[0].prim, 1u);  // a primitive of the scene
        EXPECT_GE(h[0].t, 0.5f);
        EXPECT_LE(h[0].t, 10.0f);
    }
}

TEST(Embree, EmptySceneBuildsAndMisses) {
    const Scene empty;
    auto accel = build_accel("embree", empty);
    const auto rays = random_rays(100, 1);
    for (TraceMode mode : {TraceMode::single, TraceMode::packet})
        for (Query q : {Query::closest, Query::any})
            for (const Hit& h : trace(*accel, q, rays, mode)) EXPECT_FALSE(h.is_hit());
}

TEST(Embree, UntraceableRaysMissInEveryMode) {
    Scene scene;  // a huge triangle that every sane ray below would hit
    scene.add_triangle({-100, -100, 1}, {100, -100, 1}, {0, 100, 1});
    auto accel = build_accel("embree", scene);
    const Vec3 o{0, 0, 0}, d{0, 0, 1};
    std::vector<Ray> rays = {
        {{kNaN, 0, 0}, 0, d, kInf},
        {o, 0, {0, 0, 0}, kInf},
        {o, 0, {kInf, 0, 1}, kInf},
        {o, 2.0f, d, 1.0f},
        {o, 0, d, kNaN},
        {o, kNaN, d, kInf},
        {o, -kInf, d, kInf},
        {o, 0, {0, kNaN, 1}, kInf},
        // Beyond Embree's own coordinate range (1.844e18), where it would abort:
        {{0, 0, -2e18f}, 0, d, kInf},
        {o, 0, {0, 0, 3e18f}, kInf},
        {{0, 0, -1e18f}, -1e18f, d, kInf},  // starts at -2e18 once tmin is moved into the origin
    };
    const size_t bad = rays.size();
    rays.push_back({o, 0, d, kInf});  // one good ray in the same packet, to show the packet still runs
    for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::stream}) {
        for (Query q : {Query::closest, Query::any}) {
            const auto h = trace(*accel, q, rays, mode);
            for (size_t i = 0; i < bad; ++i) EXPECT_FALSE(h[i].is_hit()) << "ray " << i;
            EXPECT_TRUE(h[bad].is_hit());
        }
    }
}

TEST(Embree, PacketsGiveTheSameHitsAsSingleRays) {
    const Scene scene = test::random_triangles(test::scaled(3000), 21);
    // An odd count leaves a partial packet at the end of the last chunk.
    auto rays = random_rays(test::scaled(10000) + 13, 22);
    rays[5].dir = {0, 0, 0};  // an untraceable ray inside a packet
    auto accel = build_accel("embree", scene);
    for (Query q : {Query::closest, Query::any}) {
        const auto single = trace(*accel, q, rays, TraceMode::single);
        const auto packet = trace(*accel, q, rays, TraceMode::packet);
        size_t same_prim = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            EXPECT_TRUE(hits_agree(single[i], packet[i], q)) << "ray " << i;
            same_prim += single[i].prim == packet[i].prim;
        }
        if (q == Query::closest) {
            EXPECT_EQ(same_prim, rays.size());
        }
    }
}

TEST(Embree, ReportsMemoryThatGrowsWithTheScene) {
    auto small = build_accel("embree", test::random_triangles(1000, 31));
    auto large = build_accel("embree", test::random_triangles(20000, 31));
    EXPECT_GT(small->memory_bytes(), 0u);
    EXPECT_GT(large->memory_bytes(), small->memory_bytes());
    const AccelStats s = large->stats();
    EXPECT_EQ(s.memory_bytes, large->memory_bytes());
    EXPECT_GE(s.build_ms, 0.0);
    bool has_bytes_per_triangle = false;
    for (const auto& [name, value] : s.figures) {
        if (name == "bytes_per_triangle") {
            has_bytes_per_triangle = true;
            EXPECT_NEAR(value, double(s.memory_bytes) / 20000.0, 1e-6);
        }
    }
    EXPECT_TRUE(has_bytes_per_triangle);
}

TEST(Embree, BuildsUnderEveryThreadCountGiveTheSameHits) {
    const Scene scene = test::random_triangles(test::scaled(20000), 41);
    const auto rays = random_rays(test::scaled(10000), 42);
    std::vector<Hit> one, two;
    with_threads(1, [&] { one = trace(*build_accel("embree", scene), Query::closest, rays); });
    with_threads(2, [&] { two = trace(*build_accel("embree", scene), Query::closest, rays); });
    const Agreement a = compare_hits(one, two, Query::closest);
    EXPECT_EQ(a.agree, a.rays);
}

#endif  // RAYSIFT_HAVE_EMBREE
