// The cone tracer (bundle/cone/cone.h, after Amanatides, "Ray Tracing with
// Cones", 1984): coverage of analytic cases, agreement with stratified
// supersampling on random scenes, area-light visibility, thread-count
// independence and bad input.
#include "bundle/cone/cone.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "raysift/accel/accel.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"

namespace raysift::bundle {
namespace {

/// A pixel of side `size` on the plane z = 1 in front of the origin, centred at (cx, cy).
PixelBeam pixel_at(float cx, float cy, float size) {
    const float h = 0.5f * size;
    return {{0, 0, 0}, {{{cx - h, cy - h, 1}, {cx + h, cy - h, 1}, {cx + h, cy + h, 1}, {cx - h, cy + h, 1}}}};
}

std::map<uint32_t, float> coverage_of(const ConeTracer& tracer, const PixelBeam& pixel) {
    std::vector<Fragment> frags;
    tracer.pixel_coverage(pixel, frags);
    std::map<uint32_t, float> out;
    for (const Fragment& f : frags) out[f.prim] += f.coverage;
    return out;
}

float total(const std::map<uint32_t, float>& c) {
    float s = 0;
    for (const auto& [prim, share] : c) s += share;
    return s;
}

/// Shares of each triangle (and kInvalidPrim for the background) from an
/// n x n stratified grid of rays through the pixel's film square.
std::map<uint32_t, float> supersampled(const Accel& accel, const PixelBeam& pixel, int n) {
    std::vector<Ray> rays;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const float u = (float(i) + 0.5f) / float(n), v = (float(j) + 0.5f) / float(n);
            const Vec3 d =
                lerp(lerp(pixel.corners[0], pixel.corners[1], u), lerp(pixel.corners[3], pixel.corners[2], u), v);
            rays.push_back({pixel.apex, 0.0f, d});
        }
    std::vector<Hit> hits(rays.size());
    accel.intersect(rays, hits);
    std::map<uint32_t, float> out;
    for (const Hit& h : hits) out[h.prim] += 1.0f / float(rays.size());
    return out;
}

/// Half the L1 distance of two coverage vectors, the background included.
float coverage_error(std::map<uint32_t, float> cone, const std::map<uint32_t, float>& ref) {
    cone[kInvalidPrim] += 1.0f - total(cone);
    float err = 0;
    for (const auto& [prim, share] : ref) err += std::fabs(share - (cone.count(prim) ? cone.at(prim) : 0.0f));
    for (const auto& [prim, share] : cone)
        if (!ref.count(prim)) err += std::fabs(share);
    return 0.5f * err;
}

TEST(Cone, LargeTriangleCoversTheWholeCone) {
    Scene s;
    s.add_triangle({-100, -100, 5}, {100, -100, 5}, {0, 100, 5});
    const ConeTracer tracer(s);
    std::vector<Fragment> frags;
    tracer.pixel_coverage(pixel_at(0.01f, 0.02f, 0.01f), frags);
    ASSERT_EQ(frags.size(), 1u);
    EXPECT_NEAR(frags[0].coverage, 1.0f, 1e-5f);
    EXPECT_NEAR(frags[0].point.z, 5.0f, 1e-4f);
    EXPECT_NEAR(frags[0].point.x, 0.05f, 1e-3f);  // the pixel's centre direction at depth 5
    EXPECT_NEAR(frags[0].point.y, 0.10f, 1e-3f);
}

TEST(Cone, EdgeThroughTheAxisCoversHalf) {
    // A huge triangle whose edge x = 0 runs through the pixel's centre line, at two depths
    // and at a tilt: the 16-gon is symmetric, so half is exact up to rounding (tolerance 1e-3).
    for (float depth : {2.0f, 50.0f}) {
        Scene s;
        s.add_triangle({0, -1000, depth}, {0, 1000, depth}, {1000, 0, depth + 300});
        const ConeTracer tracer(s);
        const auto c = coverage_of(tracer, pixel_at(0, 0, 0.02f));
        ASSERT_EQ(c.size(), 1u);
        EXPECT_NEAR(c.at(0), 0.5f, 1e-3f) << depth;
    }
}

TEST(Cone, TriangleBehindAFullCoverIsHidden) {
    Scene s;
    s.add_triangle({-100, -100, 5}, {100, -100, 5}, {0, 100, 5});
    s.add_triangle({-0.01f, -0.01f, 8}, {0.01f, -0.01f, 8}, {0, 0.01f, 8});  // small, behind
    s.add_triangle({-100, -100, 9}, {100, -100, 9}, {0, 100, 9});            // large, behind
    const ConeTracer tracer(s);
    const auto c = coverage_of(tracer, pixel_at(0, 0, 0.01f));
    EXPECT_NEAR(c.at(0), 1.0f, 1e-5f);
    EXPECT_FALSE(c.count(1));
    EXPECT_FALSE(c.count(2));
}

TEST(Cone, PartialCoverInFrontOfAWallSharesThePixel) {
    // A small triangle in front covers part of the pixel, the wall behind takes the rest.
    Scene s;
    s.add_triangle({0, -100, 3}, {0, 100, 3}, {100, 0, 3});
    s.add_triangle({-100, -100, 9}, {100, -100, 9}, {0, 100, 9});
    const ConeTracer tracer(s);
    const auto c = coverage_of(tracer, pixel_at(0, 0, 0.01f));
    EXPECT_NEAR(c.at(0), 0.5f, 1e-3f);
    EXPECT_NEAR(c.at(1), 0.5f, 1e-3f);
}

TEST(Cone, TrianglesSharingAnEdgeSumToOne) {
    // A quad split along a diagonal through the pixel, and a fan of six around a vertex inside it.
    Scene quad;
    quad.add_triangle({-1, -1, 4}, {1, -1, 4}, {1, 1, 4});
    quad.add_triangle({-1, -1, 4}, {1, 1, 4}, {-1, 1, 4});
    const ConeTracer q(quad);
    for (float off : {0.0f, 0.003f, -0.004f}) {
        const auto c = coverage_of(q, pixel_at(off, 0, 0.02f));
        EXPECT_NEAR(total(c), 1.0f, 1e-4f) << off;
    }
    Scene fan;
    const Vec3 hub{0.002f, -0.001f, 3};
    auto rim = [&](int k) {  // a non-planar fan: the rim vertices at varying depth
        const float a = float(k % 6) * 1.0472f;
        return hub + Vec3{std::cos(a), std::sin(a), k % 2 ? 0.3f : -0.2f};
    };
    for (int i = 0; i < 6; ++i) fan.add_triangle(hub, rim(i), rim(i + 1));
    const ConeTracer f(fan);
    const auto c = coverage_of(f, pixel_at(0, 0, 0.01f));
    EXPECT_EQ(c.size(), 6u);
    EXPECT_NEAR(total(c), 1.0f, 1e-4f);
}

TEST(Cone, DegenerateTrianglesNeverContribute) {
    Scene s;
    s.add_triangle({-1, -1, 4}, {1, 1, 4}, {3, 3, 4});  // collinear
    s.add_triangle({0, 0, 4}, {0, 0, 4}, {1, 0, 4});    // repeated vertex
    s.add_triangle({0, -1, 0}, {0, 1, 0}, {0, 0, 5});   // through the apex: seen edge-on
    const ConeTracer tracer(s);
    EXPECT_TRUE(coverage_of(tracer, pixel_at(0, 0, 0.02f)).empty());
    EXPECT_EQ(tracer.light_visibility({0, 0, 0}, std::vector<Vec3>{{-1, -1, 9}, {1, -1, 9}, {1, 1, 9}, {-1, 1, 9}}),
              1.0f);
}

/// Random triangles about one pixel across, seen through a 24 x 24 grid of pixels.
Scene random_scene(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-0.6f, 0.6f), off(-0.07f, 0.07f);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 c{pos(rng), pos(rng), 3.0f + pos(rng)};
        s.add_triangle(c + Vec3{off(rng), off(rng), off(rng)}, c + Vec3{off(rng), off(rng), off(rng)},
                       c + Vec3{off(rng), off(rng), off(rng)});
    }
    return s;
}

TEST(Cone, AgreesWithSupersamplingOnRandomScenes) {
    // Tolerance: the mean error (half the L1 distance of the coverage
    // vectors) at most 0.02 of a pixel, and no pixel off by more than 0.2;
    // the reference is 24 x 24 stratified rays (its own error is about 0.005).
    constexpr int kPixels = 24;
    const float size = 0.4f / float(kPixels);
    for (uint32_t seed : {1u, 2u}) {
        const Scene s = random_scene(400, seed);
        const ConeTracer tracer(s);
        const auto accel = build_accel("bvh8", s);
        double sum = 0;
        float worst = 0;
        for (int j = 0; j < kPixels; ++j)
            for (int i = 0; i < kPixels; ++i) {
                const PixelBeam p = pixel_at((float(i) + 0.5f) * size - 0.2f, (float(j) + 0.5f) * size - 0.2f, size);
                const float err = coverage_error(coverage_of(tracer, p), supersampled(*accel, p, 24));
                sum += err;
                worst = std::max(worst, err);
            }
        EXPECT_LT(sum / (kPixels * kPixels), 0.02) << seed;
        EXPECT_LT(worst, 0.2f) << seed;
    }
}

TEST(Cone, CoverageSharesSumToAtMostOneAndPointsLieOnTheirTriangles) {
    const Scene s = random_scene(400, 3);
    const ConeTracer tracer(s);
    std::vector<Fragment> frags;
    for (int j = 0; j < 16; ++j)
        for (int i = 0; i < 16; ++i) {
            tracer.pixel_coverage(pixel_at(float(i) * 0.02f - 0.16f, float(j) * 0.02f - 0.16f, 0.02f), frags);
            float sum = 0;
            for (const Fragment& f : frags) {
                EXPECT_GT(f.coverage, 0.0f);
                sum += f.coverage;
                const Triangle t = s.triangle(f.prim);
                const Vec3 n = normalize(t.normal());
                EXPECT_NEAR(dot(f.point - t.v0, n), 0.0f, 1e-3f);  // on the triangle's plane
            }
            EXPECT_LE(sum, 1.0f + 1e-4f);
        }
}

const std::vector<Vec3> kLight{{-0.5f, -0.5f, 10}, {0.5f, -0.5f, 10}, {0.5f, 0.5f, 10}, {-0.5f, 0.5f, 10}};

TEST(Cone, LightWithNothingBetweenIsFullyVisible) {
    Scene s;
    s.add_triangle({-100, -100, -1}, {100, -100, -1}, {0, 100, -1});  // behind the point
    s.add_triangle({-100, -100, 12}, {100, -100, 12}, {0, 100, 12});  // behind the light
    s.add_triangle(kLight[0], kLight[1], kLight[2]);                  // the light itself
    s.add_triangle({5, 5, 5}, {6, 5, 5}, {5, 6, 5});                  // off to the side
    const ConeTracer tracer(s);
    EXPECT_FLOAT_EQ(tracer.light_visibility({0, 0, 0}, kLight), 1.0f);
}

TEST(Cone, HalfCoveredLightIsHalfVisible) {
    Scene s;
    s.add_triangle({0, -100, 5}, {0, 100, 5}, {100, 0, 5});  // the half-space x > 0 at depth 5
    const ConeTracer tracer(s);
    EXPECT_NEAR(tracer.light_visibility({0, 0, 0}, kLight), 0.5f, 0.01f);
    s.add_triangle({-100, -100, 6}, {100, -100, 6}, {0, 100, 6});
    const ConeTracer covered(s);
    EXPECT_EQ(covered.light_visibility({0, 0, 0}, kLight), 0.0f);
    // A wide light, seen from close by (split into several frames), half covered.
    Scene near;
    near.add_triangle({0, -100, 0.5f}, {0, 100, 0.5f}, {100, 0, 0.5f});
    const ConeTracer wide(near);
    const std::vector<Vec3> big{{-5, -5, 1}, {5, -5, 1}, {5, 5, 1}, {-5, 5, 1}};
    EXPECT_NEAR(wide.light_visibility({0, 0, 0}, big), 0.5f, 0.02f);
}

TEST(Cone, LightVisibilityAgreesWithShadowRays) {
    // Random occluders between points and a triangle light; 32 x 32 shadow rays per point as reference.
    const Scene s = random_scene(300, 4);
    const ConeTracer tracer(s);
    const auto accel = build_accel("bvh8", s);
    const std::vector<Vec3> light{{-0.3f, -0.3f, 6}, {0.4f, -0.2f, 6}, {0.0f, 0.4f, 6.2f}};
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(0, 1);
    double sum = 0;
    constexpr int kPoints = 40, kRays = 32;
    for (int p = 0; p < kPoints; ++p) {
        const Vec3 point{u(rng) - 0.5f, u(rng) - 0.5f, 0};
        std::vector<Ray> rays;
        for (int j = 0; j < kRays; ++j)
            for (int i = 0; i < kRays; ++i) {
                float a = (float(i) + 0.5f) / kRays, b = (float(j) + 0.5f) / kRays;
                if (a + b > 1) a = 1 - a, b = 1 - b;  // uniform on the triangle
                const Vec3 q = light[0] + (light[1] - light[0]) * a + (light[2] - light[0]) * b;
                rays.push_back({point, 0.0f, q - point, 0.9999f});
            }
        std::vector<Hit> hits(rays.size());
        accel.get()->intersect(rays, hits);
        float seen = 0;
        for (const Hit& h : hits) seen += h.is_hit() ? 0.0f : 1.0f / float(rays.size());
        sum += std::fabs(tracer.light_visibility(point, light) - seen);
    }
    EXPECT_LT(sum / kPoints, 0.03);
}

TEST(Cone, ResultsDoNotDependOnTheThreadCount) {
    const Scene s = random_scene(400, 5);
    const ConeTracer tracer(s);
    constexpr size_t kPixels = 32;
    auto run = [&](unsigned threads) {
        std::vector<std::vector<Fragment>> out(kPixels * kPixels);
        std::vector<float> vis(kPixels * kPixels);
        with_threads(threads, [&] {
            parallel_for(out.size(), 16, [&](size_t lo, size_t hi) {
                for (size_t k = lo; k < hi; ++k) {
                    const float x = float(k % kPixels) * 0.0125f - 0.2f, y = float(k / kPixels) * 0.0125f - 0.2f;
                    tracer.pixel_coverage(pixel_at(x, y, 0.0125f), out[k]);
                    vis[k] = tracer.light_visibility({x, y, 0}, kLight);
                }
            });
        });
        return std::make_pair(out, vis);
    };
    const auto one = run(1), two = run(2);
    EXPECT_EQ(one.second, two.second);
    for (size_t k = 0; k < one.first.size(); ++k) {
        ASSERT_EQ(one.first[k].size(), two.first[k].size());
        for (size_t i = 0; i < one.first[k].size(); ++i) {
            EXPECT_EQ(one.first[k][i].prim, two.first[k][i].prim);
            EXPECT_EQ(one.first[k][i].coverage, two.first[k][i].coverage);
        }
    }
}

TEST(Cone, BadInputIsAnInputError) {
    Scene s;
    s.add_triangle({-1, -1, 4}, {1, -1, 4}, {0, 1, 4});
    EXPECT_THROW(ConeTracer(s, ConeTracer::Config{9}), InputError);
    EXPECT_THROW(ConeTracer(s, ConeTracer::Config{-1}), InputError);
    EXPECT_THROW(ConeTracer(s, ConeTracer::Config{2, 3}), InputError);  // min depth above max depth
    const ConeTracer tracer(s);
    std::vector<Fragment> out;
    PixelBeam nan_apex = pixel_at(0, 0, 0.01f);
    nan_apex.apex.x = std::nanf("");
    EXPECT_THROW(tracer.pixel_coverage(nan_apex, out), InputError);
    PixelBeam zero = pixel_at(0, 0, 0.01f);
    zero.corners[2] = {0, 0, 0};
    EXPECT_THROW(tracer.pixel_coverage(zero, out), InputError);
    PixelBeam wide = pixel_at(0, 0, 0.01f);
    wide.corners[0] = {0, 0, -1};
    EXPECT_THROW(tracer.pixel_coverage(wide, out), InputError);
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, std::vector<Vec3>{{0, 0, 1}, {1, 0, 1}}), InputError);
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, std::vector<Vec3>{{0, 0, 1}, {1, 0, 1}, {2, 0, 1}}), InputError);
    EXPECT_THROW(tracer.light_visibility({0, 0, std::nanf("")}, kLight), InputError);
    const std::vector<Vec3> dart{{0, 0, 9}, {2, 1, 9}, {0, 0.2f, 9}, {-2, 1, 9}};  // not convex
    EXPECT_THROW(tracer.light_visibility({0, 0, 0}, dart), InputError);
}

}  // namespace
}  // namespace raysift::bundle
