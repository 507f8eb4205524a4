// The integrators: the image is bit-identical with every watertight
// structure of the registry (and the same within rounding with embree's own
// intersection test) and for any thread count; white furnaces (a closed emitting box,
// an open box under a white sky) give their analytic radiance; the error
// against a converged reference falls as 1/sqrt(spp); the distribution and
// path integrators, and Whitted's, agree where they compute the same light;
// secondary rays do not hit their own surface; images and ray dumps are
// written and read back.
#include "raysift/render/integrator.h"

#include <gtest/gtest.h>
#include <stb/stb_image.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numbers>

#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "test_support.h"

using namespace raysift;

namespace {

// The Cornell box's triangles (builtin:cornell): floor 0-1, ceiling 2-3,
// back 4-5, right 6-7, left 8-9, the light 10-11, the short block 12-21,
// the tall block 22-31.
constexpr uint32_t kLight0 = 10, kShort0 = 12, kTall0 = 22;

/// The Cornell box at w x h with its light emitting, red and green walls and
/// no other lights. `rich` makes the tall block glossy and the short one glass.
World cornell(int w, int h, bool rich = false) {
    World world = load_world("builtin:cornell");
    world.lights.clear();
    world.camera.width = w;
    world.camera.height = h;
    Material white, red, green, light, glossy, glass;
    white.diffuse = {0.73f, 0.73f, 0.73f};
    red.diffuse = {0.65f, 0.05f, 0.05f};
    green.diffuse = {0.12f, 0.45f, 0.15f};
    light.diffuse = {0.78f, 0.78f, 0.78f};
    light.emission = {17.0f, 12.0f, 4.0f};
    glossy.diffuse = {0.2f, 0.2f, 0.5f};
    glossy.specular = {0.6f, 0.6f, 0.6f};
    glossy.exponent = 60;
    glass.diffuse = {0, 0, 0};
    glass.transmission = {0.95f, 0.95f, 0.95f};
    glass.ior = 1.5f;
    world.materials = {white, red, green, light, glossy, glass};
    world.material_of.assign(world.scene.size(), 0);
    world.material_of[6] = world.material_of[7] = 2;
    world.material_of[8] = world.material_of[9] = 1;
    world.material_of[kLight0] = world.material_of[kLight0 + 1] = 3;
    if (rich) {
        for (uint32_t i = kTall0; i < kTall0 + 10; ++i) world.material_of[i] = 4;
        for (uint32_t i = kShort0; i < kShort0 + 10; ++i) world.material_of[i] = 5;
    }
    return world;
}

IntegratorOptions opts(IntegratorKind kind, int spp, uint64_t seed = 1, int depth = 5) {
    IntegratorOptions o;
    o.integrator = kind;
    o.spp = spp;
    o.seed = seed;
    o.max_depth = depth;
    return o;
}

FloatImage render_with(const World& world, const std::string& accel, const IntegratorOptions& o) {
    auto a = build_accel(accel, world.scene);
    return render_world(world, *a, o).image;
}

double mean(const FloatImage& img) {
    double s = 0;
    for (const Vec3& c : img.pixels) s += (double(c.x) + c.y + c.z) / 3;
    return s / double(img.pixels.size());
}

double rmse(const FloatImage& a, const FloatImage& b) {
    double s = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i) {
        const Vec3 d = a.pixels[i] - b.pixels[i];
        s += dot(d, d) / 3;
    }
    return std::sqrt(s / double(a.pixels.size()));
}

float max_component(const Vec3& v) {
    return std::max(v.x, std::max(v.y, v.z));
}

bool bit_equal(const FloatImage& a, const FloatImage& b) {
    return a.width == b.width && a.height == b.height &&
           std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(Vec3)) == 0;
}

/// Appends the quad a b c d with its winding turned so that it faces `inside`.
void add_facing_quad(Scene& s, Vec3 a, Vec3 b, Vec3 c, Vec3 d, Vec3 inside) {
    const Vec3 n = cross(b - a, c - a);
    if (dot(n, inside - (a + c) * 0.5f) < 0) std::swap(b, d);
    s.add_triangle(a, b, c);
    s.add_triangle(a, c, d);
}

/// A closed unit cube facing inwards, the camera inside it.
World closed_box(const Material& m) {
    World world;
    const Vec3 o{0.5f, 0.5f, 0.5f};
    for (int axis = 0; axis < 3; ++axis)
        for (float side : {0.0f, 1.0f}) {
            Vec3 p[4];
            for (int k = 0; k < 4; ++k) {
                const float u = float(k == 1 || k == 2), v = float(k >= 2);
                p[k][axis] = side;
                p[k][(axis + 1) % 3] = u;
                p[k][(axis + 2) % 3] = v;
            }
            add_facing_quad(world.scene, p[0], p[1], p[2], p[3], o);
        }
    world.materials = {m};
    world.camera.view = View{{0.5f, 0.5f, 0.2f}, {0.5f, 0.4f, 1.0f}, {0, 1, 0}, 90};
    world.camera.width = world.camera.height = 8;
    return world;
}

}  // namespace

// ---- the same image everywhere ---------------------------------------------------

class IntegratorEveryStructure : public ::testing::TestWithParam<test::RegistryVariant> {};

TEST_P(IntegratorEveryStructure, RendersTheSameImageAsBruteForce) {
    const World world = cornell(24, 20, true);
    for (auto kind : {IntegratorKind::path, IntegratorKind::distribution}) {
        const IntegratorOptions o = opts(kind, 2, 3, 6);
        const FloatImage reference = render_with(world, "brute-force", o);
        auto accel = GetParam().build(world.scene);
        const FloatImage image = render_world(world, *accel, o).image;
        if (GetParam().info->watertight) {
            EXPECT_TRUE(bit_equal(image, reference)) << GetParam().label() << " " << to_string(kind);
            continue;
        }
        // A structure with its own intersection test (embree) finds the same
        // triangles at t, u, v a few ulps away: the same image within rounding.
        size_t close = 0;
        for (size_t i = 0; i < image.pixels.size(); ++i) {
            const Vec3 d = image.pixels[i] - reference.pixels[i];
            close += max_component(abs(d)) <= 1e-3f * (1.0f + max_component(reference.pixels[i]));
        }
        EXPECT_GE(double(close), 0.97 * double(image.pixels.size())) << GetParam().label() << " " << to_string(kind);
        EXPECT_NEAR(mean(image), mean(reference), 1e-3 * mean(reference)) << GetParam().label();
    }
}

// Motion blur: every structure that traces moving geometry renders the
// moving world as brute force does (the others refuse it when built).
TEST_P(IntegratorEveryStructure, RendersTheSameMotionBlurAsBruteForce) {
    if (!GetParam().variant->capabilities.motion) GTEST_SKIP() << "no motion support";
    World world = load_world("builtin:motion");
    world.camera.width = 24;
    world.camera.height = 16;
    const IntegratorOptions o = opts(IntegratorKind::distribution, 2, 5, 3);
    const FloatImage reference = render_with(world, "brute-force", o);
    auto accel = GetParam().build(world.scene);
    const FloatImage image = render_world(world, *accel, o).image;
    if (GetParam().info->watertight) {
        EXPECT_TRUE(bit_equal(image, reference)) << GetParam().label();
        return;
    }
    size_t close = 0;
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const Vec3 d = image.pixels[i] - reference.pixels[i];
        close += max_component(abs(d)) <= 1e-3f * (1.0f + max_component(reference.pixels[i]));
    }
    EXPECT_GE(double(close), 0.97 * double(image.pixels.size())) << GetParam().label();
}

INSTANTIATE_TEST_SUITE_P(Registry, IntegratorEveryStructure, ::testing::ValuesIn(test::registry_variants()),
                         test::variant_param_name);

TEST(Integrator, SameImageForAnyThreadCount) {
    const World world = cornell(40, 30, true);
    for (auto sampler : {SamplerKind::independent, SamplerKind::stratified, SamplerKind::sobol}) {
        IntegratorOptions o = opts(IntegratorKind::path, 3, 5, 8);
        o.sampler = sampler;
        o.filter = FilterKind::gaussian;
        o.filter_radius = 1.5f;
        FloatImage one, two;
        with_threads(1, [&] { one = render_with(world, "bvh8", o); });
        with_threads(2, [&] { two = render_with(world, "bvh8", o); });
        EXPECT_TRUE(bit_equal(one, two)) << to_string(sampler);
        EXPECT_GT(mean(one), 0.01);
    }
}

// ---- furnaces ------------------------------------------------------------------

TEST(Integrator, ClosedEmittingBoxIsAFurnace) {
    // Every wall emits Le and reflects albedo a: L = Le / (1 - a) everywhere,
    // reached only by summing every bounce (Russian roulette, MIS of the
    // light samples of the walls themselves).
    Material m;
    m.diffuse = Vec3(0.5f);
    m.emission = Vec3(0.5f);
    const World world = closed_box(m);
    const FloatImage img = render_with(world, "bvh8", opts(IntegratorKind::path, 256, 1, 200));
    std::printf("closed furnace: mean %.4f (expected 1)\n", mean(img));
    EXPECT_NEAR(mean(img), 1.0, 0.02);
    for (const Vec3& c : img.pixels) EXPECT_NEAR((c.x + c.y + c.z) / 3, 1.0, 0.15);
}

TEST(Integrator, OpenBoxUnderAWhiteSkyIsAFurnace) {
    // Albedo 1 and an environment of 1: every path that leaves the box
    // carries exactly 1, so every pixel is 1.
    World world = cornell(16, 16);
    world.materials = {Material{}};
    world.materials[0].diffuse = Vec3(1.0f);
    world.material_of.clear();
    world.environment = Vec3(1.0f);
    const FloatImage img = render_with(world, "bvh8", opts(IntegratorKind::path, 16, 1, 400));
    std::printf("open furnace: mean %.4f (expected 1)\n", mean(img));
    EXPECT_NEAR(mean(img), 1.0, 0.01);
    for (const Vec3& c : img.pixels) {
        EXPECT_LE(c.x, 1.0f + 1e-3f);
        EXPECT_GT(c.x, 0.85f);
    }
}

// ---- convergence and agreement ----------------------------------------------------

TEST(Integrator, ErrorFallsAsOneOverTheRootOfTheSampleCount) {
    // The lower half of the box, soft shadows and all, without the light
    // itself: pixels that see the light's edge would dominate the error.
    World world = cornell(24, 24);
    world.camera.view.look_at = {278, 170, 0};
    world.camera.view.fov_deg = 28;
    IntegratorOptions ref = opts(IntegratorKind::distribution, 2048, 99);
    ref.sampler = SamplerKind::independent;
    const FloatImage reference = render_with(world, "bvh8", ref);
    // A least-squares slope of log RMSE against log spp: -1/2 for Monte Carlo.
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    const int counts[] = {4, 8, 16, 32, 64};
    for (int spp : counts) {
        IntegratorOptions o = opts(IntegratorKind::distribution, spp, 7);
        o.sampler = SamplerKind::independent;
        const double e = rmse(render_with(world, "bvh8", o), reference);
        std::printf("spp %d: RMSE %.5f\n", spp, e);
        const double x = std::log(double(spp)), y = std::log(e);
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
    }
    const double n = 5, slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    std::printf("slope of log RMSE against log spp: %.3f (Monte Carlo: -0.5)\n", slope);
    EXPECT_NEAR(slope, -0.5, 0.08);
    // The scrambled Sobol samples do better than independent ones at the same count.
    IntegratorOptions ind = opts(IntegratorKind::distribution, 64, 7), sob = ind;
    ind.sampler = SamplerKind::independent;
    const double e_sobol = rmse(render_with(world, "bvh8", sob), reference);
    const double e_independent = rmse(render_with(world, "bvh8", ind), reference);
    std::printf("64 spp: RMSE sobol %.5f, independent %.5f\n", e_sobol, e_independent);
    EXPECT_LT(e_sobol, e_independent);
}

/// Means over blocks of 4 x 4 pixels agree within noise.
void expect_agree(const FloatImage& a, const FloatImage& b, double tolerance) {
    ASSERT_EQ(a.pixels.size(), b.pixels.size());
    double worst = 0;
    for (int by = 0; by < a.height; by += 4)
        for (int bx = 0; bx < a.width; bx += 4) {
            double ma = 0, mb = 0;
            for (int y = by; y < by + 4; ++y)
                for (int x = bx; x < bx + 4; ++x) {
                    ma += (a.at(x, y).x + a.at(x, y).y + a.at(x, y).z) / 48.0;
                    mb += (b.at(x, y).x + b.at(x, y).y + b.at(x, y).z) / 48.0;
                }
            EXPECT_NEAR(ma, mb, tolerance * std::max(ma, mb) + 0.005) << "block " << bx << "," << by;
            worst = std::max(worst, std::fabs(ma - mb) / std::max({ma, mb, 1e-9}));
        }
    std::printf("image means %.5f and %.5f (%.2f %% apart); worst 4x4 block %.2f %% apart\n", mean(a), mean(b),
                100 * std::fabs(mean(a) - mean(b)) / mean(a), 100 * worst);
    EXPECT_NEAR(mean(a), mean(b), 0.01 * mean(a));
}

TEST(Integrator, DistributionAgreesWithDirectLightPathTracing) {
    // On a diffuse Cornell box both compute direct light only (path: one
    // bounce), with different estimators per pixel seed.
    const World world = cornell(16, 16);
    const FloatImage dist = render_with(world, "bvh8", opts(IntegratorKind::distribution, 256, 1));
    const FloatImage path = render_with(world, "bvh8", opts(IntegratorKind::path, 256, 2, 1));
    expect_agree(dist, path, 0.06);
}

TEST(Integrator, WhittedAgreesWithPathTracingUnderAPointLight) {
    World world = cornell(16, 16);
    world.material_of[kLight0] = world.material_of[kLight0 + 1] = 0;
    Light l;
    l.position = {278, 500, 279};
    l.intensity = Vec3(80000.0f);
    world.lights = {l};
    const FloatImage whitted = render_with(world, "bvh8", opts(IntegratorKind::whitted, 64, 1));
    const FloatImage path = render_with(world, "bvh8", opts(IntegratorKind::path, 64, 2, 1));
    expect_agree(whitted, path, 0.04);
    EXPECT_GT(mean(whitted), 0.05);
}

TEST(Integrator, PathTracingAddsInterreflection) {
    const World world = cornell(16, 16);
    const double direct = mean(render_with(world, "bvh8", opts(IntegratorKind::distribution, 64, 1)));
    const double full = mean(render_with(world, "bvh8", opts(IntegratorKind::path, 64, 1, 8)));
    EXPECT_GT(full, 1.2 * direct);
}

// ---- robustness ---------------------------------------------------------------

TEST(Integrator, SecondaryRaysDoNotHitTheirOwnSurface) {
    // A finely tessellated plane far from the origin under a directional
    // light: every pixel sees the plane, fully lit, at kd E cos / pi.
    World world;
    const float x0 = 1000, z0 = -2000, size = 400;
    constexpr int kCells = 30;
    for (int i = 0; i < kCells; ++i)
        for (int j = 0; j < kCells; ++j) {
            const float a = x0 + size * float(i) / kCells, b = x0 + size * float(i + 1) / kCells;
            const float c = z0 + size * float(j) / kCells, d = z0 + size * float(j + 1) / kCells;
            add_facing_quad(world.scene, {a, 50, c}, {b, 50, c}, {b, 50, d}, {a, 50, d}, {0, 1000, 0});
        }
    world.materials[0].diffuse = Vec3(0.5f);
    Light sun;
    sun.kind = Light::Kind::directional;
    sun.direction = normalize(Vec3{0.3f, -0.5f, 0.2f});
    sun.intensity = Vec3(2.0f);
    world.lights = {sun};
    world.camera.view = View{{x0 + 200, 120, z0 + 200}, {x0 + 230, 50, z0 + 260}, {0, 1, 0}, 40};
    world.camera.width = 32;
    world.camera.height = 24;
    const float expected = 0.5f / std::numbers::pi_v<float> * 2.0f * (0.5f / length(Vec3{0.3f, -0.5f, 0.2f}));
    for (auto kind : {IntegratorKind::whitted, IntegratorKind::distribution}) {
        const FloatImage img = render_with(world, "bvh8", opts(kind, 4, 1));
        for (const Vec3& c : img.pixels) ASSERT_NEAR(c.x, expected, 1e-4f * expected) << to_string(kind);
    }
}

TEST(Integrator, RefusesBadOptions) {
    const World world = cornell(4, 4);
    auto a = build_accel("brute-force", world.scene);
    EXPECT_THROW(render_world(world, *a, opts(IntegratorKind::path, 0)), std::invalid_argument);
    IntegratorOptions o = opts(IntegratorKind::path, 1);
    o.filter_radius = -1;
    EXPECT_THROW(render_world(world, *a, o), std::invalid_argument);
    EXPECT_THROW(parse_integrator("bidirectional"), std::invalid_argument);
}

// ---- shading normals and glass -----------------------------------------------------

/// A 20 x 20 floor quad at y = 0 from an OBJ whose four corners have the
/// normal `vn` ("" for none), seen from above, lit by one directional light
/// arriving from `to_light`.
World floor_with_normals(const test::TempDir& dir, const std::string& vn, Vec3 to_light) {
    std::string obj = "v -10 0 -10\nv -10 0 10\nv 10 0 10\nv 10 0 -10\n";
    obj += vn.empty() ? "f 1 2 3 4\n" : "vn " + vn + "\nf 1//1 2//1 3//1 4//1\n";
    World world = load_world(dir.write("floor.obj", obj));
    world.materials[0].diffuse = Vec3(0.5f);
    Light sun;
    sun.kind = Light::Kind::directional;
    sun.direction = -normalize(to_light);
    sun.intensity = Vec3(2.0f);
    world.lights = {sun};
    world.camera.view = View{{0, 5, -1}, {0, 0, 0}, {0, 1, 0}, 20};
    world.camera.width = world.camera.height = 8;
    return world;
}

TEST(Integrator, ObjVnNormalsSetTheShadingCosine) {
    // Every pixel sees the floor at kd E cos / pi, the cosine taken with the
    // OBJ's vn (tilted 30 degrees towards +x), or with the geometric normal
    // where the file has no vn or gives one from below (turned to the
    // geometric normal's side); light from below the geometric surface
    // never arrives, whatever the shading normal.
    test::TempDir dir;
    const Vec3 to_light = normalize(Vec3{0.5f, 1, 0});
    const float lit = 0.5f / std::numbers::pi_v<float> * 2.0f;
    const Vec3 tilted = normalize(Vec3{0.5f, 0.8660254f, 0});
    struct Case {
        std::string vn;
        Vec3 to_light;
        float expected;
    };
    const Case cases[] = {
        {"0.5 0.8660254 0", to_light, lit * dot(tilted, to_light)},
        {"", to_light, lit * to_light.y},
        {"0 -1 0", to_light, lit * to_light.y},
        {"0.5 0.8660254 0", normalize(Vec3{1, -0.2f, 0}), 0.0f},  // above the shading normal's horizon only
    };
    for (const Case& c : cases)
        for (auto kind : {IntegratorKind::whitted, IntegratorKind::distribution, IntegratorKind::path}) {
            SCOPED_TRACE(std::string("vn '") + c.vn + "', " + to_string(kind));
            const World world = floor_with_normals(dir, c.vn, c.to_light);
            ASSERT_EQ(world.normals.empty(), c.vn.empty());
            const FloatImage img = render_with(world, "bvh8", opts(kind, 4, 1, 1));
            for (const Vec3& px : img.pixels) ASSERT_NEAR(px.x, c.expected, 1e-4f * lit);
        }
}

/// builtin:glass's glass sphere (radius 1, 32 x 64 facets with their
/// normals) alone, transmitting everything, under a white environment,
/// filling the frame.
World glass_sphere_furnace() {
    const World glass = load_world("builtin:glass");
    World world;
    world.scene.positions = glass.scene.positions;
    for (uint32_t i = 0; i < uint32_t(glass.scene.size()); ++i)
        if (glass.material(i).name == "glass") {
            world.scene.indices.push_back(glass.scene.indices[i]);
            world.normals.push_back(glass.normals[i]);
        }
    Material m;
    m.diffuse = Vec3(0.0f);
    m.transmission = Vec3(1.0f);
    m.ior = 1.5f;
    world.materials = {m};
    world.environment = Vec3(1.0f);
    world.camera.view = View{{0, 1, -4}, {0, 1, 0}, {0, 1, 0}, 20};
    world.camera.width = world.camera.height = 12;
    return world;
}

TEST(Integrator, GlassSphereUnderAWhiteSkyIsAFurnace) {
    // A dielectric neither absorbs nor emits: whatever the path through the
    // sphere, it leaves it and sees the sky, so every pixel is 1. Whitted's
    // integrator follows both rays of each interface (but the weakest) and
    // is nearly exact at few samples; the others choose one, unbiased.
    const World world = glass_sphere_furnace();
    ASSERT_EQ(world.scene.size(), 2u * 32u * 64u - 2u * 64u);
    struct Case {
        IntegratorKind kind;
        int spp;
        double pixel_tolerance;
    };
    for (const Case& c : {Case{IntegratorKind::whitted, 4, 0.02}, Case{IntegratorKind::distribution, 64, 0.15},
                          Case{IntegratorKind::path, 64, 0.15}}) {
        SCOPED_TRACE(to_string(c.kind));
        const FloatImage img = render_with(world, "bvh8", opts(c.kind, c.spp, 1, 64));
        double worst = 0;
        for (const Vec3& px : img.pixels) worst = std::max(worst, std::fabs(double(px.y) - 1.0));
        std::printf("glass furnace, %s at %d spp: mean %.4f, worst pixel %.4f off (expected 1)\n", to_string(c.kind),
                    c.spp, mean(img), worst);
        EXPECT_NEAR(mean(img), 1.0, 0.01);
        EXPECT_LT(worst, c.pixel_tolerance);
    }
}

TEST(Integrator, GlassSphereConvergesToTheSameImageEveryWay) {
    // builtin:glass's spheres before its wall and floor, these black and
    // glowing (the wall more than the floor), under a white sky and no
    // other light, so that Whitted's integrator and the path tracer compute
    // the same light: Whitted at 16 samples is already close to the path
    // tracer at many.
    World world = load_world("builtin:glass");
    world.lights.clear();
    world.environment = Vec3(1.0f);
    const int checks = world.find_material("checks");
    ASSERT_GE(checks, 0);
    Material floor, wall;
    floor.diffuse = wall.diffuse = Vec3(0.0f);
    floor.emission = Vec3(0.25f);
    wall.emission = Vec3(0.5f);
    world.materials[size_t(checks)] = floor;
    world.materials.push_back(wall);
    world.material_of[2] = world.material_of[3] = uint32_t(world.materials.size() - 1);  // the wall's quad
    world.camera.view = View{{0, 2, -5}, {0, 1, 0.5f}, {0, 1, 0}, 30};
    world.camera.width = 24;
    world.camera.height = 24;
    const FloatImage whitted = render_with(world, "bvh8", opts(IntegratorKind::whitted, 16, 1, 16));
    const FloatImage path = render_with(world, "bvh8", opts(IntegratorKind::path, 512, 2, 16));
    expect_agree(whitted, path, 0.05);
}

// ---- motion ----------------------------------------------------------------------

TEST(Integrator, ShutterInstantsSeeTheSceneAtThatTime) {
    const AccelInfo* motion = nullptr;
    for (const auto& info : accel_registry())
        if (info.capabilities.motion) motion = &info;
    if (!motion) GTEST_SKIP() << "no structure traces moving scenes in this build";
    World world = cornell(16, 16);
    World at_end = world;
    world.scene.time_steps = {world.scene.positions, world.scene.positions};
    for (uint32_t i = kTall0; i < kTall0 + 10; ++i)
        for (uint32_t v : world.scene.indices[i]) {
            world.scene.time_steps[1][v] = world.scene.positions[v] + Vec3{-150, 0, 0};
            at_end.scene.positions[v] = world.scene.time_steps[1][v];
        }
    const IntegratorOptions o = opts(IntegratorKind::distribution, 4, 1);
    world.camera.shutter_open = world.camera.shutter_close = 0.0f;
    World at_start = world;
    at_start.scene.time_steps.clear();
    EXPECT_TRUE(bit_equal(render_with(world, motion->name, o), render_with(at_start, "brute-force", o)));
    world.camera.shutter_open = world.camera.shutter_close = 1.0f;
    EXPECT_TRUE(bit_equal(render_with(world, motion->name, o), render_with(at_end, "brute-force", o)));
    world.camera.shutter_open = 0.0f;  // the whole shutter: a blur between the two
    const FloatImage blur = render_with(world, motion->name, o);
    EXPECT_FALSE(bit_equal(blur, render_with(at_end, "brute-force", o)));
}

// ---- output -------------------------------------------------------------------

TEST(Integrator, CountsAndKeepsTheRaysOfEachKind) {
    const World world = cornell(12, 10, true);
    IntegratorOptions o = opts(IntegratorKind::path, 2, 1, 4);
    o.keep_rays = 50;
    auto a = build_accel("bvh8", world.scene);
    const IntegratorResult r = render_world(world, *a, o);
    EXPECT_EQ(r.kinds[size_t(RayKind::camera)].rays, 12u * 10u * 2u);
    for (size_t k = 0; k < kRayKinds; ++k) {
        EXPECT_GT(r.kinds[k].rays, 0u) << to_string(RayKind(k));
        EXPECT_EQ(r.kept[k].rays.size(), std::min<size_t>(50, r.kept[k].rays.size()));
    }
    EXPECT_EQ(r.kept[size_t(RayKind::camera)].rays.size(), 50u);
    const auto dir = std::filesystem::temp_directory_path() / ("raysift_dump_" + std::to_string(::getpid()));
    write_kept_rays(dir.string(), r);
    for (size_t k = 0; k < kRayKinds; ++k) {
        const TimedRays back = read_timed_rays((dir / (std::string(to_string(RayKind(k))) + ".rays")).string());
        ASSERT_EQ(back.rays.size(), r.kept[k].rays.size());
        EXPECT_EQ(std::memcmp(back.rays.data(), r.kept[k].rays.data(), back.rays.size() * sizeof(Ray)), 0);
    }
    std::filesystem::remove_all(dir);
}

TEST(Integrator, WritesOpenExrAndPngThatReadBack) {
    const World world = cornell(20, 12);
    const FloatImage img = render_with(world, "bvh8", opts(IntegratorKind::distribution, 2));
    const auto base = std::filesystem::temp_directory_path() / ("raysift_img_" + std::to_string(::getpid()));
    write_image(base.string() + ".exr", img);
    const FloatImage back = read_exr(base.string() + ".exr");
    EXPECT_TRUE(bit_equal(img, back));
    write_image(base.string() + ".png", img, 1.0f);
    int w = 0, h = 0, channels = 0;
    unsigned char* px = stbi_load((base.string() + ".png").c_str(), &w, &h, &channels, 3);
    ASSERT_NE(px, nullptr);
    EXPECT_EQ(w, 20);
    EXPECT_EQ(h, 12);
    const Image expected = tone_map(img, 1.0f);
    EXPECT_EQ(std::memcmp(px, expected.rgb.data(), expected.rgb.size()), 0);
    stbi_image_free(px);
    std::filesystem::remove(base.string() + ".exr");
    std::filesystem::remove(base.string() + ".png");
    EXPECT_THROW(write_image(base.string() + ".tiff", img), InputError);
    try {
        write_image("/nonexistent-folder/x.exr", img);
        FAIL() << "no error";
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find("/nonexistent-folder/x.exr"), std::string::npos);
    }
    EXPECT_THROW(read_exr("/nonexistent-folder/x.exr"), InputError);
}

TEST(ToneMap, IsMonotoneAndEncodesSrgb) {
    FloatImage img(4, 1);
    img.pixels = {Vec3(0.0f), Vec3(0.1f), Vec3(1.0f), Vec3(100.0f)};
    const Image out = tone_map(img);
    EXPECT_EQ(out.rgb[0], 0);
    EXPECT_LT(out.rgb[3], out.rgb[6]);
    EXPECT_LT(out.rgb[6], out.rgb[9]);
    EXPECT_GE(out.rgb[9], 254);
    EXPECT_LT(tone_map(img, -2.0f).rgb[6], out.rgb[6]);
}
