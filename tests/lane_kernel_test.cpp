// The one lane kernel (geometry/triangle_lanes.h): every loader and width
// gives the scalar watertight test's answer bit for bit, zero-area triangles
// are never hit, and the tie rule is one total order. Then, for every
// registered structure: kernel=scalar and kernel=simd give identical hits,
// degenerate triangles are never hit in any mode, and of triangles at equal
// distance the lowest id wins, as in brute force.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "geometry/triangle_lanes.h"
#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "test_support.h"

using namespace raysift;

namespace {

bool same_bits(float a, float b) {
    return std::memcmp(&a, &b, sizeof a) == 0;
}

bool same_hit(const Hit& a, const Hit& b) {
    return std::memcmp(&a, &b, sizeof a) == 0;
}

/// Triangles that meet at shared edges and vertices of an integer lattice
/// (rays through them test the double fall-back), mixed with exactly
/// degenerate ones (collinear, a repeated vertex, all three equal) and random ones.
std::vector<Triangle> stress_triangles(uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> coord(-4, 4);
    std::uniform_real_distribution<float> f(-2, 2);
    std::vector<Triangle> tris;
    auto lattice = [&] { return Vec3(float(coord(rng)), float(coord(rng)), float(coord(rng))); };
    for (int i = 0; i < 96; ++i) {
        const Vec3 a = lattice(), b = lattice(), c = lattice();
        switch (i % 6) {
            case 0: tris.push_back({a, b, a + (b - a) * 2.0f}); break;  // collinear
            case 1: tris.push_back({a, a, c}); break;                   // repeated vertex
            case 2: tris.push_back({a, a, a}); break;                   // a point
            case 3: tris.push_back({{f(rng), f(rng), f(rng)}, {f(rng), f(rng), f(rng)}, {f(rng), f(rng), f(rng)}}); break;
            default: tris.push_back({a, b, c}); break;                  // lattice: shared edges and vertices
        }
    }
    return tris;
}

/// Rays through lattice points and edge midpoints (exact in float), along
/// axes and diagonals, and random ones.
std::vector<Ray> stress_rays(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> coord(-4, 4), dir(-2, 2);
    std::uniform_real_distribution<float> f(-1, 1);
    std::vector<Ray> rays;
    while (rays.size() < n) {
        Vec3 target(float(coord(rng)), float(coord(rng)), float(coord(rng)));
        if (rays.size() % 3 == 1) target = target + Vec3(0.5f, 0, 0);
        Vec3 d(float(dir(rng)), float(dir(rng)), float(dir(rng)));
        if (rays.size() % 4 == 3) d = {f(rng), f(rng), f(rng)};
        if (d.x == 0 && d.y == 0 && d.z == 0) continue;
        rays.push_back({target - d * 8.0f, 0.0f, d, rays.size() % 5 == 0 ? 8.0f : INFINITY});
    }
    return rays;
}

std::vector<TriangleBlock> blocks_of(const std::vector<Triangle>& tris) {
    std::vector<TriangleBlock> blocks(blocks_for(uint32_t(tris.size())), TriangleBlock::empty());
    for (size_t i = 0; i < tris.size(); ++i) blocks[i / 4].set(int(i % 4), tris[i], uint32_t(i));
    return blocks;
}

/// Each lane of W / 4 blocks against the scalar test of the lane's original
/// triangle: the same hit mask, t and barycentrics, bit for bit.
/// At `scale` the triangles and the ray origins are multiplied by it (a
/// power of two): far enough, a product of three coordinates leaves the
/// float range, and every t must stay finite.
template <int W>
void expect_block_lanes_match_scalar(float scale = 1.0f) {
    auto tris = stress_triangles(7 + W);
    for (Triangle& t : tris) t = {t.v0 * scale, t.v1 * scale, t.v2 * scale};
    const auto blocks = blocks_of(tris);
    auto rays = stress_rays(test::scaled(4000), 11 + W);
    for (Ray& r : rays) r.org = r.org * scale, r.tmax *= scale;
    size_t hits = 0, degenerate_hits = 0;
    for (const Ray& ray : rays) {
        const LaneRay lr(ray);
        for (size_t b = 0; b + W / 4 <= blocks.size(); b += W / 4) {
            simd::Hits<W> h;
            simd::intersect<W>(load_blocks<W>(&blocks[b], lr), lr.shear<W>(), simd::splat<W>(ray.tmin),
                               simd::splat<W>(ray.tmax), simd::kAll<W>, h);
            for (int l = 0; l < W; ++l) {
                const uint32_t prim = block_prim(&blocks[b], l);
                TriangleHit th{};
                const bool scalar = prim != kInvalidPrim &&
                                    intersect_triangle(lr.w, tris[prim], ray.tmin, ray.tmax, th);
                const bool lane = (h.mask >> l) & 1;
                ASSERT_EQ(lane, scalar) << W << " lanes, triangle " << prim << ", " << test::describe(ray);
                if (prim != kInvalidPrim && is_degenerate(tris[prim].v0, tris[prim].v1, tris[prim].v2))
                    degenerate_hits += lane;
                if (!lane) continue;
                ++hits;
                EXPECT_TRUE(std::isfinite(th.t)) << W << " lanes, triangle " << prim << ", " << test::describe(ray);
                EXPECT_TRUE(same_bits(h.t[l], th.t) && same_bits(h.u[l], th.u) && same_bits(h.v[l], th.v))
                    << W << " lanes, triangle " << prim << ": t " << h.t[l] << " vs " << th.t;
            }
        }
    }
    EXPECT_EQ(degenerate_hits, 0u);
    EXPECT_GT(hits, rays.size() / 4) << "the rays must hit something to test anything";
}

TEST(LaneKernel, FourLanesGiveTheScalarTestsHits) {
    expect_block_lanes_match_scalar<4>();
}

TEST(LaneKernel, EightLanesGiveTheScalarTestsHits) {
    if (!simd::kHave8) GTEST_SKIP() << "no 8-lane SIMD path in this build (no AVX2)";
    expect_block_lanes_match_scalar<8>();
}

TEST(LaneKernel, FarTrianglesGiveTheScalarTestsHits) {
    expect_block_lanes_match_scalar<4>(std::ldexp(1.0f, 50));
    if (simd::kHave8) expect_block_lanes_match_scalar<8>(std::ldexp(1.0f, 50));
}

TEST(LaneKernel, SixteenLanesGiveTheScalarTestsHits) {
    if (!simd::kHave16) GTEST_SKIP() << "no 16-lane SIMD path in this build (no AVX-512)";
    expect_block_lanes_match_scalar<16>();
}

/// A run of blocks through every width, against the scalar run: the same
/// closest hit (the tie rule) and the same any hit, bit for bit.
TEST(LaneKernel, BlockRunsGiveTheScalarRunsHits) {
    auto tris = stress_triangles(3);
    for (size_t i = 0; i < 24; ++i) tris.push_back(tris[i * 3 % tris.size()]);  // exact duplicates: equal t
    const auto blocks = blocks_of(tris);
    const auto rays = stress_rays(test::scaled(4000), 5);
    size_t hits = 0;
    for (const Ray& ray : rays) {
        const LaneRay lr(ray);
        for (uint32_t first = 0; first < blocks.size(); first += 7) {
            const uint32_t n = std::min<uint32_t>(uint32_t(blocks.size()) - first, 1 + first % 8);
            Hit simd_closest{ray.tmax, kInvalidPrim}, scalar_closest{ray.tmax, kInvalidPrim};
            Hit simd_any = simd_closest, scalar_any = scalar_closest;
            intersect_block_run<true, Query::closest, true>(&blocks[first], n, lr, ray.tmin, simd_closest);
            intersect_block_run<false, Query::closest>(&blocks[first], n, lr, ray.tmin, scalar_closest);
            intersect_block_run<true, Query::any, true>(&blocks[first], n, lr, ray.tmin, simd_any);
            intersect_block_run<false, Query::any>(&blocks[first], n, lr, ray.tmin, scalar_any);
            ASSERT_TRUE(same_hit(simd_closest, scalar_closest)) << test::describe(ray) << ": "
                                                                << test::describe(simd_closest) << " vs "
                                                                << test::describe(scalar_closest);
            ASSERT_TRUE(same_hit(simd_any, scalar_any)) << test::describe(ray);
            // The closest hit is the least (t, prim) of the triangles alone.
            Hit want{ray.tmax, kInvalidPrim};
            for (uint32_t b = first; b < first + n; ++b)
                for (int l = 0; l < 4; ++l) {
                    TriangleHit th{};
                    const uint32_t prim = blocks[b].prim[l];
                    if (prim != kInvalidPrim && intersect_triangle(lr.w, tris[prim], ray.tmin, want.t, th) &&
                        precedes(th.t, prim, want.t, want.prim))
                        want = {th.t, prim, th.u, th.v};
                }
            ASSERT_TRUE(same_hit(scalar_closest, want)) << test::describe(ray);
            hits += want.prim != kInvalidPrim;
        }
    }
    EXPECT_GT(hits, 0u);
}

#if defined(__AVX2__)
TEST(LaneKernel, GatheredLanesGiveTheScalarTestsHits) {
    auto tris = stress_triangles(13);
    make_degenerate_unhittable(tris);
    const auto original = stress_triangles(13);
    const auto rays = stress_rays(test::scaled(3000), 17);
    std::mt19937 rng(19);
    std::uniform_int_distribution<uint32_t> pick(0, uint32_t(tris.size()) - 1);
    size_t hits = 0;
    for (const Ray& ray : rays) {
        const LaneRay lr(ray);
        uint32_t ids[8];
        for (uint32_t& id : ids) id = pick(rng);
        const unsigned n = 1 + pick(rng) % 8;
        simd::Hits<8> h;
        simd::intersect<8>(gather_triangles(tris.data(), ids, n, lr), lr.shear<8>(), simd::splat<8>(ray.tmin),
                           simd::splat<8>(ray.tmax), (1u << n) - 1, h);
        for (unsigned l = 0; l < 8; ++l) {
            TriangleHit th{};
            const bool scalar = l < n && intersect_triangle(lr.w, original[ids[l]], ray.tmin, ray.tmax, th);
            ASSERT_EQ(bool((h.mask >> l) & 1), scalar) << "lane " << l << ", " << test::describe(ray);
            if (!scalar) continue;
            ++hits;
            EXPECT_TRUE(same_bits(h.t[l], th.t) && same_bits(h.u[l], th.u) && same_bits(h.v[l], th.v));
        }
    }
    EXPECT_GT(hits, 0u);
}

/// One triangle against a packet's lanes: each lane that shares the packet's
/// permutation gets the scalar test's answer for its own ray.
template <int K>
void expect_packet_lanes_match_scalar() {
    const auto tris = stress_triangles(23);
    const auto blocks = blocks_of(tris);
    const auto rays = stress_rays(test::scaled(2000) / K * K + K, 29);
    size_t tested = 0, hits = 0;
    for (size_t p = 0; p + K <= rays.size(); p += K) {
        alignas(64) float org[3][K], dir[3][K];
        for (int l = 0; l < K; ++l)
            for (int a = 0; a < 3; ++a) org[a][l] = rays[p + l].org[a], dir[a][l] = rays[p + l].dir[a];
        const PacketLaneRays<K> r(simd::kAll<K>, org, dir);
        ASSERT_NE(r.lanes, 0u);
        simd::F<K> tmin, tmax;
        for (int l = 0; l < K; ++l) tmin[l] = rays[p + l].tmin, tmax[l] = rays[p + l].tmax;
        for (size_t b = 0; b < blocks.size(); ++b)
            for (int i = 0; i < 4; ++i) {
                if (blocks[b].prim[i] == kInvalidPrim) continue;
                simd::Hits<K> h;
                simd::intersect<K>(broadcast_triangle<K>(blocks[b], i, r), r.shear, tmin, tmax, r.lanes, h);
                for (uint32_t m = r.lanes; m; m &= m - 1) {
                    const int l = std::countr_zero(m);
                    const Ray& ray = rays[p + l];
                    TriangleHit th{};
                    const bool scalar =
                        intersect_triangle(WatertightRay(ray), tris[blocks[b].prim[i]], ray.tmin, ray.tmax, th);
                    ++tested;
                    ASSERT_EQ(bool((h.mask >> l) & 1), scalar) << test::describe(ray);
                    if (!scalar) continue;
                    ++hits;
                    EXPECT_TRUE(same_bits(h.t[l], th.t) && same_bits(h.u[l], th.u) && same_bits(h.v[l], th.v));
                }
            }
    }
    EXPECT_GT(tested, 1000u);
    EXPECT_GT(hits, 0u);
}

TEST(LaneKernel, PacketLanesGiveTheScalarTestsHits) {
    expect_packet_lanes_match_scalar<8>();
    expect_packet_lanes_match_scalar<16>();
}
#endif

TEST(LaneKernel, TieRuleIsOneTotalOrder) {
    EXPECT_TRUE(precedes(1.0f, 9, 2.0f, 0));
    EXPECT_FALSE(precedes(2.0f, 0, 1.0f, 9));
    EXPECT_TRUE(precedes(1.0f, 3, 1.0f, 4));
    EXPECT_FALSE(precedes(1.0f, 4, 1.0f, 3));
    EXPECT_FALSE(precedes(1.0f, 4, 1.0f, 4));
    EXPECT_TRUE(precedes(5.0f, 4, 5.0f, kInvalidPrim)) << "a first hit at exactly tmax is taken";
    // The nearest lane does not depend on the order of the lanes.
    simd::F<8> t = {3, 1, 1, 2, 1, 4, 1, 9};
    const uint32_t ids[8] = {7, 6, 2, 1, 5, 0, 3, 4};
    EXPECT_EQ(nearest_lane<8>(0xFF, t, [&](int l) { return ids[l]; }), 2);
    EXPECT_EQ(nearest_lane<8>(0xFF & ~(1u << 2), t, [&](int l) { return ids[l]; }), 6);
}

// ------------------------------------------------------- every structure --

class LaneKernelStructures : public ::testing::TestWithParam<test::RegistryVariant> {
protected:
    std::string name() const { return GetParam().label(); }
    std::unique_ptr<Accel> build(const Scene& scene) const { return GetParam().build(scene); }
    static std::vector<Hit> trace(const Accel& accel, Query q, std::span<const Ray> rays, TraceMode mode) {
        std::vector<Hit> hits(rays.size());
        accel.trace(q, rays, hits, {}, mode);
        return hits;
    }
};

/// The user's scene: triangles whose three vertices are exactly collinear
/// (integer coordinates), each with a ray aimed at a point of its segment;
/// and triangles with coincident vertices, with rays at the point.
Scene collinear_scene(size_t n, std::vector<Ray>& rays) {
    std::mt19937 rng(31);
    std::uniform_int_distribution<int> shift(-50, 50), step(-3, 3);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 o(float(shift(rng)), float(shift(rng)), float(shift(rng)));
        Vec3 d(float(step(rng)), float(step(rng)), float(step(rng)));
        if (d.x == 0 && d.y == 0 && d.z == 0) d = {1, 2, 3};
        if (i % 10 == 9)
            s.add_triangle(o, o, o + d);  // two coincident vertices
        else
            s.add_triangle(o, o + d, o + d * 2.0f);
        const Vec3 target = o + d * (i % 3 == 0 ? 1.0f : 0.5f);
        const Vec3 from = target + Vec3(float(step(rng)) + 0.25f, 7.0f, float(step(rng)) - 0.5f);
        rays.push_back({from, 0.0f, target - from});
        rays.push_back({o - d, 0.0f, d});  // along the segment's line
    }
    return s;
}

TEST_P(LaneKernelStructures, DegenerateTrianglesAreNeverHit) {
    std::vector<Ray> rays;
    const Scene scene = collinear_scene(test::scaled(3000), rays);
    const auto accel = build(scene);
    for (Query q : {Query::closest, Query::any})
        for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
            size_t hits = 0;
            for (const Hit& h : trace(*accel, q, rays, mode)) hits += h.is_hit();
            EXPECT_EQ(hits, 0u) << name() << (q == Query::closest ? " closest" : " any")
                                << (mode == TraceMode::packet ? ", packets" : ", single rays") << ": of "
                                << rays.size() << " rays at zero-area triangles";
        }
}

TEST_P(LaneKernelStructures, DegenerateTrianglesHideNothingBehindThem) {
    // Each real triangle has degenerate ones in front of it, in the same
    // leaves and cells: the rays must reach the real one.
    std::vector<Ray> unused;
    Scene scene = collinear_scene(test::scaled(600), unused);
    std::vector<Ray> rays;
    std::mt19937 rng(37);
    std::uniform_real_distribution<float> f(-40, 40);
    for (size_t i = 0; i < test::scaled(600); ++i) {
        const Vec3 c(f(rng), f(rng), f(rng));
        scene.add_triangle(c + Vec3(-2, -2, 0), c + Vec3(2, -2, 0), c + Vec3(0, 2, 0));
        scene.add_triangle(c + Vec3(-1, 0, 1), c + Vec3(1, 0, 1), c + Vec3(2, 0, 1));  // collinear, in front
        rays.push_back({c + Vec3(0.25f, 0, 9), 0.0f, {0, 0, -1}});
    }
    const auto accel = build(scene);
    BruteForce reference(scene);
    for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
        const auto got = trace(*accel, Query::closest, rays, mode);
        std::vector<Hit> want(rays.size());
        reference.intersect(rays, want);
        size_t hits = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            hits += want[i].is_hit();
            EXPECT_EQ(got[i].prim, want[i].prim) << name() << ": " << test::describe(rays[i]);
        }
        EXPECT_GT(hits, rays.size() / 2);
    }
}

TEST_P(LaneKernelStructures, EqualDistancesGoToTheLowestId) {
    if (!GetParam().info->watertight) GTEST_SKIP() << name() << " has its own tie rule";
    // Every triangle three times, in shuffled id order: the closest hit of
    // every ray is a tie, which the lowest id of the three must win.
    Scene base = test::random_triangles(test::scaled(1500), 41, -1, 1, 0.2f);
    std::vector<uint32_t> order;
    for (uint32_t k = 0; k < 3; ++k)
        for (uint32_t i = 0; i < base.size(); ++i) order.push_back(i);
    std::shuffle(order.begin(), order.end(), std::mt19937(43));
    Scene scene;
    for (uint32_t i : order) {
        const Triangle t = base.triangle(i);
        scene.add_triangle(t.v0, t.v1, t.v2);
    }
    std::vector<Ray> rays;
    std::mt19937 rng(47);
    std::uniform_real_distribution<float> f(-1, 1);
    for (size_t i = 0; i < test::scaled(3000); ++i) {
        const Triangle t = base.triangle(i % base.size());
        const Vec3 target = t.v0 * 0.2f + t.v1 * 0.3f + t.v2 * 0.5f;
        const Vec3 from(f(rng) * 3, f(rng) * 3, 3.0f);
        rays.push_back({from, 0.0f, target - from});
    }
    const auto accel = build(scene);
    std::vector<Hit> want(rays.size());
    BruteForce(scene).intersect(rays, want);
    for (TraceMode mode : {TraceMode::single, TraceMode::packet}) {
        const auto got = trace(*accel, Query::closest, rays, mode);
        size_t differ = 0;
        long first = -1;
        for (size_t i = 0; i < rays.size(); ++i)
            if (!same_hit(got[i], want[i]) && differ++ == 0) first = long(i);
        EXPECT_EQ(differ, 0u) << name() << (mode == TraceMode::packet ? " packets" : " single rays")
                              << ": first at ray " << first << ": "
                              << (first >= 0 ? test::describe(got[first]) + " vs brute force " +
                                                   test::describe(want[first])
                                             : "");
    }
}

TEST_P(LaneKernelStructures, ScalarAndSimdKernelsGiveIdenticalHits) {
    if (!GetParam().is_default()) GTEST_SKIP() << "checked once per structure, on its default configuration";
    AccelConfig scalar, simd;
    scalar.params["kernel"] = "scalar";
    simd.params["kernel"] = "simd";
    std::unique_ptr<Accel> a, b;
    std::vector<Ray> rays;
    Scene scene = collinear_scene(test::scaled(300), rays);
    scene.append(test::random_triangles(test::scaled(3000), 53, -60, 60, 6));
    std::mt19937 rng(59);
    std::uniform_real_distribution<float> f(-70, 70);
    for (size_t i = 0; i < test::scaled(4000); ++i)
        rays.push_back({{f(rng), f(rng), f(rng)}, 0.0f, {f(rng), f(rng), f(rng)}});
    try {
        a = build_accel(GetParam().info->name, scene, scalar);
        b = build_accel(GetParam().info->name, scene, simd);
    } catch (const std::invalid_argument&) {
        GTEST_SKIP() << name() << " has no kernel parameter";
    }
    for (Query q : {Query::closest, Query::any}) {
        const auto x = trace(*a, q, rays, TraceMode::single), y = trace(*b, q, rays, TraceMode::single);
        size_t differ = 0, hits = 0;
        for (size_t i = 0; i < rays.size(); ++i) differ += !same_hit(x[i], y[i]), hits += x[i].is_hit();
        EXPECT_EQ(differ, 0u) << name() << (q == Query::closest ? " closest" : " any");
        EXPECT_GT(hits, rays.size() / 10);
    }
}

INSTANTIATE_TEST_SUITE_P(Registry, LaneKernelStructures, ::testing::ValuesIn(test::registry_variants()),
                         test::variant_param_name);

}  // namespace
