// The beam tracer (bundle/beam/): exact pixel coverage (Heckbert and
// Hanrahan 1984) on analytic cases and against supersampling, and exact
// light visibility (Overbeck, Ramamoorthi and Mark 2007).
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "bundle/beam/beam_tracer.h"
#include "bundle/beam/polygon2.h"
#include "raysift/accel/accel.h"
#include "raysift/core/error.h"

namespace raysift::bundle::beam {
namespace {

/// A pixel of side 2 * half on the plane z = 1 seen from the origin, centred at (cx, cy).
PixelBeam pixel(float cx = 0.0f, float cy = 0.0f, float half = 0.01f) {
    PixelBeam p;
    p.apex = {0, 0, 0};
    p.corners = {Vec3{cx - half, cy - half, 1}, Vec3{cx + half, cy - half, 1}, Vec3{cx + half, cy + half, 1},
                 Vec3{cx - half, cy + half, 1}};
    return p;
}

std::map<uint32_t, double> coverage_of(const BeamTracer& tracer, const PixelBeam& p) {
    std::vector<Fragment> out;
    tracer.pixel_coverage(p, out);
    std::map<uint32_t, double> m;
    for (const Fragment& f : out) m[f.prim] += f.coverage;
    return m;
}

TEST(BeamPolygon, ClipAndSplitKeepArea) {
    Polygon2 square;
    for (Point2 p : {Point2{0, 0}, Point2{1, 0}, Point2{1, 1}, Point2{0, 1}}) square.push(p);
    Polygon2 half;
    clip(square, {1, 0, -0.25}, half);  // x >= 0.25
    EXPECT_NEAR(twice_area(half), 1.5, 1e-12);
    EXPECT_NEAR(centroid(half).x, 0.625, 1e-12);
    // A triangle cutting a corner off: inside plus outside parts is the square.
    Polygon2 tri;
    for (Point2 p : {Point2{0.5, -1}, Point2{2, 0.5}, Point2{0.5, 0.5}}) tri.push(p);
    std::array<HalfPlane, 3> edges{left_of(tri.v[0], tri.v[1]), left_of(tri.v[1], tri.v[2]),
                                   left_of(tri.v[2], tri.v[0])};
    Polygon2 inside;
    double outside = 0;
    split_by(square, edges.data(), 3, 0.0, inside, [&](const Polygon2& p) { outside += twice_area(p); });
    EXPECT_NEAR(twice_area(inside), 2 * 0.25, 1e-12);
    EXPECT_NEAR(outside + twice_area(inside), 2.0, 1e-12);
}

TEST(BeamCoverage, TriangleCoversHalfThePixel) {
    Scene s;
    s.add_triangle({0, -1, 5}, {2, 0, 5}, {0, 1, 5});  // its edge x = 0 halves the pixel
    const BeamTracer tracer(s);
    const auto c = coverage_of(tracer, pixel());
    ASSERT_EQ(c.size(), 1u);
    EXPECT_NEAR(c.at(0), 0.5, 1e-6);
    std::vector<Fragment> out;
    tracer.pixel_coverage(pixel(), out);
    EXPECT_GT(out[0].point.x, 0.0f);  // the visible piece's centroid, on the triangle
    EXPECT_NEAR(out[0].point.z, 5.0f, 1e-5f);
}

TEST(BeamCoverage, TwoTrianglesSharingAnEdgeSumToOne) {
    Scene s;
    const Vec3 a{-1, -1.02f, 4}, b{1.3f, -1, 4}, c{1, 0.98f, 4}, d{-1.1f, 0.8f, 4};
    s.add_triangle(a, b, c);
    s.add_triangle(a, c, d);  // the shared edge a-c crosses the pixel
    const BeamTracer tracer(s);
    const auto m = coverage_of(tracer, pixel(0.003f, 0.0f));
    ASSERT_EQ(m.size(), 2u);
    EXPECT_GT(m.at(0), 0.05);
    EXPECT_GT(m.at(1), 0.05);
    EXPECT_NEAR(m.at(0) + m.at(1), 1.0, 1e-6);
}

TEST(BeamCoverage, OccludedTriangleContributesNothing) {
    Scene s;
    s.add_triangle({-0.2f, -0.2f, 8}, {0.2f, -0.2f, 8}, {0, 0.3f, 8});  // behind
    s.add_triangle({-1, -1, 3}, {1, -1, 3}, {0, 1, 3});                 // in front, covering the pixel
    const BeamTracer tracer(s);
    const auto m = coverage_of(tracer, pixel());
    ASSERT_EQ(m.size(), 1u);
    EXPECT_NEAR(m.at(1), 1.0, 1e-6);
}

TEST(BeamCoverage, TrianglesCrossingInDepthSplitAlongTheirIntersection) {
    Scene s;
    // Planes z = 5 + x and z = 5 - x: the second is nearer where x > 0; they cross at x = 0.
    s.add_triangle({-1, -1, 4}, {1, -1, 6}, {0, 1, 5});
    s.add_triangle({-1, -1, 6}, {1, -1, 4}, {0, 1, 5});
    const BeamTracer tracer(s);
    const auto m = coverage_of(tracer, pixel());
    ASSERT_EQ(m.size(), 2u);
    EXPECT_NEAR(m.at(0), 0.5, 1e-6);
    EXPECT_NEAR(m.at(1), 0.5, 1e-6);
    // Off the axis the split is no longer in the middle: x / z = cx at the crossing line.
    const auto off = coverage_of(tracer, pixel(0.005f, 0.0f));
    EXPECT_NEAR(off.at(1), 0.75, 1e-6);  // the film's x > 0 part of [-0.005, 0.015]
}

TEST(BeamCoverage, DegenerateTrianglesContributeNothing) {
    Scene s;
    s.add_triangle({-1, 0, 2}, {0, 0, 2}, {1, 0, 2});   // collinear, through the pixel
    s.add_triangle({0, 0, 2}, {0, 0, 2}, {0, 0, 2});    // a point
    s.add_triangle({-1, -1, 2}, {0, 1, 2}, {0, 1, 2});  // a repeated vertex
    s.add_triangle({0, 0, 1}, {0, 0, 3}, {0, 1, 2});    // a plane through the eye: seen edge-on
    const BeamTracer tracer(s);
    EXPECT_TRUE(coverage_of(tracer, pixel()).empty());
}

TEST(BeamCoverage, BehindTheEyeIsClipped) {
    Scene s;
    s.add_triangle({-1, -1, -2}, {1, -1, -2}, {0, 1, -2});  // wholly behind
    s.add_triangle({0, -1, -1}, {0, 1, -1}, {1, 0, 3});     // crossing the eye's plane, reaching x > 0 ahead
    const BeamTracer tracer(s);
    const auto m = coverage_of(tracer, pixel(0.5f, 0.0f));
    EXPECT_EQ(m.count(0), 0u);
    // Supersample the same pixel with the watertight rays of brute force.
    const auto brute = build_accel("brute-force", s);
    int hit = 0;
    const int n = 64;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            const Ray r{{0, 0, 0}, 0.0f, {0.49f + 0.02f * (i + 0.5f) / n, -0.01f + 0.02f * (j + 0.5f) / n, 1}};
            Hit h;
            brute->intersect({&r, 1}, {&h, 1});
            hit += h.prim == 1;
        }
    EXPECT_NEAR(m.count(1) ? m.at(1) : 0.0, double(hit) / (n * n), 0.02);
}

/// Random triangles around the view axis, some crossing each other.
Scene random_scene(uint32_t seed, int count) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    Scene s;
    for (int i = 0; i < count; ++i) {
        const Vec3 c{0.05f * u(rng), 0.05f * u(rng), 3.0f + u(rng)};
        auto corner = [&] { return c + Vec3{0.08f * u(rng), 0.08f * u(rng), 0.5f * u(rng)}; };
        s.add_triangle(corner(), corner(), corner());
    }
    return s;
}

TEST(BeamCoverage, AgreesWithSupersamplingOnRandomScenes) {
    for (uint32_t seed = 1; seed <= 3; ++seed) {
        const Scene s = random_scene(seed, 60);
        const BeamTracer tracer(s);
        const auto brute = build_accel("brute-force", s);
        for (const auto& [cx, cy] : {std::pair{0.0f, 0.0f}, std::pair{0.013f, -0.02f}}) {
            const auto exact = coverage_of(tracer, pixel(cx, cy));
            double sum = 0;
            for (const auto& [prim, c] : exact) sum += c;
            EXPECT_LE(sum, 1.0 + 1e-6);
            // 64 x 64 strata, one jittered sample each.
            const int n = 64;
            std::mt19937 rng(seed * 7 + 1);
            std::uniform_real_distribution<float> u(0.0f, 1.0f);
            std::vector<Ray> rays;
            for (int i = 0; i < n; ++i)
                for (int j = 0; j < n; ++j)
                    rays.push_back({{0, 0, 0},
                                    0.0f,
                                    {cx - 0.01f + 0.02f * (i + u(rng)) / n, cy - 0.01f + 0.02f * (j + u(rng)) / n, 1}});
            std::vector<Hit> hits(rays.size());
            brute->intersect(rays, hits);
            std::map<uint32_t, double> sampled;
            for (const Hit& h : hits)
                if (h.is_hit()) sampled[h.prim] += 1.0 / double(rays.size());
            for (const auto& [prim, c] : sampled) {
                // Binomial bound at 5 sigma (stratification only tightens it), plus the sampling of edges.
                const double sigma = std::sqrt(c * (1 - c) / double(rays.size()));
                EXPECT_NEAR(exact.count(prim) ? exact.at(prim) : 0.0, c, 5 * sigma + 2e-3)
                    << "seed " << seed << " prim " << prim;
            }
            for (const auto& [prim, c] : exact) EXPECT_TRUE(sampled.count(prim) || c < 2e-3) << prim;
        }
    }
}

/// A square light of side 2 at height 10 above the origin.
std::vector<Vec3> square_light() {
    return {{-1, 10, -1}, {1, 10, -1}, {1, 10, 1}, {-1, 10, 1}};
}

TEST(BeamShadows, NothingBetweenSeesAllOfTheLight) {
    Scene s;
    s.add_triangle({5, 5, 5}, {6, 5, 5}, {5, 6, 5});        // off to the side
    s.add_triangle({-3, 12, -3}, {3, 12, -3}, {0, 12, 3});  // beyond the light
    const BeamTracer tracer(s);
    EXPECT_EQ(tracer.light_visibility({0, 0, 0}, square_light()), 1.0f);
}

TEST(BeamShadows, HalfCoveringOccluderHidesHalf) {
    Scene s;
    s.add_triangle({0, 5, -5}, {0, 5, 5}, {-5, 5, 0});  // x < 0 at height 5: half of the light's pyramid
    const BeamTracer tracer(s);
    EXPECT_NEAR(tracer.light_visibility({0, 0, 0}, square_light()), 0.5, 1e-5);
    // Overlapping occluders count once: a second one inside the first's shadow changes nothing.
    s.add_triangle({-0.1f, 3, -0.1f}, {-0.4f, 3, -0.1f}, {-0.1f, 3, 0.3f});
    const BeamTracer twice(s);
    EXPECT_NEAR(twice.light_visibility({0, 0, 0}, square_light()), 0.5, 1e-5);
    // Seen from x = 0.5 the shadow's edge moves: the occluder at half height hides x < -0.5 of the light.
    EXPECT_NEAR(twice.light_visibility({0.5f, 0, 0}, square_light()), 0.75, 1e-5);
}

TEST(BeamShadows, AgreesWithShadowRays) {
    const Scene s = [] {
        Scene r = random_scene(11, 40);
        for (Vec3& p : r.positions) p = Vec3{p.x * 8, p.z * 2, p.y * 8};  // a cloud of occluders between y = 2 and 8
        return r;
    }();
    const BeamTracer tracer(s);
    const auto brute = build_accel("brute-force", s);
    const std::vector<Vec3> light = square_light();
    for (const Vec3 x : {Vec3{0, 0, 0}, Vec3{0.3f, 0.5f, -0.2f}}) {
        const int n = 64;
        std::vector<Ray> rays;
        for (int i = 0; i < n; ++i)
            for (int j = 0; j < n; ++j) {
                const Vec3 y{-1 + 2 * (i + 0.5f) / n, 10, -1 + 2 * (j + 0.5f) / n};
                rays.push_back({x, float(BeamTracer::kShadowMargin), y - x, float(1 - BeamTracer::kShadowMargin)});
            }
        std::vector<Hit> hits(rays.size());
        brute->occluded(rays, hits);
        double open = 0;
        for (const Hit& h : hits) open += h.is_hit() ? 0 : 1.0 / double(rays.size());
        EXPECT_NEAR(tracer.light_visibility(x, light), open, 0.02);
    }
}

TEST(BeamShadows, BadLightsAreInputErrors) {
    Scene s;
    s.add_triangle({0, 5, 0}, {1, 5, 0}, {0, 5, 1});
    const BeamTracer tracer(s);
    const std::vector<Vec3> two{{0, 10, 0}, {1, 10, 0}};
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, two), InputError);
    const std::vector<Vec3> line{{0, 10, 0}, {1, 10, 0}, {2, 10, 0}};
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, line), InputError);
    const std::vector<Vec3> dart{{-1, 10, -1}, {1, 10, -1}, {0, 10, -0.5f}, {-1, 10, 1}};  // not convex
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, dart), InputError);
    const std::vector<Vec3> bent{{-1, 10, -1}, {1, 10, -1}, {1, 12, 1}, {-1, 10, 1}};  // not planar
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, bent), InputError);
}

}  // namespace
}  // namespace raysift::bundle::beam
