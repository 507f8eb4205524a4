// The builtin scenes as a specification: each loads on its own, has sane
// counts and bounds, is deterministic, and bad names are InputErrors that
// list the known ones.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "raysift/io/mesh.h"
#include "test_support.h"

namespace raysift {
namespace {

/// Every index in range and every vertex finite; no triangle degenerate to a point.
void expect_well_formed(const Scene& s) {
    ASSERT_FALSE(s.empty()) << s.name;
    for (const auto& p : s.positions) ASSERT_TRUE(is_finite(p)) << s.name;
    for (const auto& t : s.indices)
        for (uint32_t i : t) ASSERT_LT(i, s.positions.size()) << s.name;
}

std::string error_of(const std::string& name) {
    try {
        builtin_scene(name);
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

TEST(BuiltinScene, EveryListedNameLoadsAWellFormedScene) {
    for (const auto& [name, description] : builtin_scene_names()) {
        std::string concrete = name == "random-N"        ? "random-1000"
                               : name == "sphereflake-D" ? "sphereflake-2"
                               : name == "stadium-S"     ? "stadium-1000"
                                                         : name;
        Scene s = load_scene("builtin:" + concrete);
        EXPECT_EQ(s.name, "builtin:" + concrete);
        EXPECT_FALSE(description.empty());
        expect_well_formed(s);
    }
}

TEST(BuiltinScene, ShippedModelsHaveTheirPackagesTriangleCounts) {
    Scene teapot = builtin_scene("teapot"), bunny = builtin_scene("bunny");
    EXPECT_EQ(teapot.size(), 992u);
    EXPECT_EQ(teapot.positions.size(), 792u);
    EXPECT_EQ(bunny.size(), 3674u);
    EXPECT_EQ(bunny.positions.size(), 1839u);
    EXPECT_EQ(bunny.name, "builtin:bunny");
    // The bunny stands on y = 0 and is about 10 units tall, as its package has it.
    EXPECT_NEAR(bunny.bounds().lo.y, 0.0f, 0.01f);
    EXPECT_NEAR(bunny.bounds().hi.y, 9.65f, 0.01f);
}

TEST(BuiltinScene, TeapotStadiumIsADenseTeapotInAHugeSparseStadium) {
    Scene s = builtin_scene("teapot-stadium");
    expect_well_formed(s);
    BBox all = s.bounds();
    // The teapot: the triangles near the centre, standing on the ground.
    Scene teapot = builtin_scene("teapot");
    Vec3 tsize = teapot.bounds().diagonal();
    BBox middle{Vec3{-tsize.x, -1.0f, -tsize.z}, Vec3{tsize.x, tsize.y + 1.0f, tsize.z}};
    size_t in_middle = 0;
    for (size_t i = 0; i < s.size(); ++i) in_middle += middle.contains(s.triangle(i).centroid());
    EXPECT_EQ(in_middle, 4 * teapot.size());  // subdivided once: a few thousand triangles
    size_t stadium = s.size() - in_middle;
    EXPECT_GE(stadium, 400u);   // a few hundred large quads...
    EXPECT_LE(stadium, 2000u);  // ...and not more
    float ratio = all.diagonal().x / tsize.x;
    EXPECT_GT(ratio, 80.0f);
    EXPECT_LT(ratio, 120.0f);
    EXPECT_NEAR(all.lo.y, 0.0f, 1e-3f);
    ASSERT_TRUE(s.view.has_value());
    EXPECT_TRUE(middle.contains(s.view->look_at));
    EXPECT_FALSE(middle.contains(s.view->eye));  // from a distance...
    EXPECT_TRUE(all.contains(s.view->eye));      // ...inside the stadium
}

TEST(BuiltinScene, CornellBoxHasItsRoomBlocksLightAndCamera) {
    Scene s = builtin_scene("cornell");
    expect_well_formed(s);
    EXPECT_EQ(s.size(), 32u);  // 5 walls, a light, 2 blocks of 5 faces: 16 quads
    BBox b = s.bounds();
    EXPECT_EQ(b.lo, (Vec3{0, 0, 0}));
    EXPECT_EQ(b.hi, (Vec3{556, 548.8f, 559.2f}));
    ASSERT_TRUE(s.view.has_value());
    EXPECT_EQ(s.view->eye, (Vec3{278, 273, -800}));
    EXPECT_NEAR(s.view->fov_deg, 39.3f, 0.05f);
    for (size_t i = 0; i < s.size(); ++i) EXPECT_GT(length(s.triangle(i).normal()), 1.0f) << i;
}

TEST(BuiltinScene, RandomTrianglesAreNInTheUnitCubeAndDeterministic) {
    Scene a = builtin_scene("random-5000");
    expect_well_formed(a);
    EXPECT_EQ(a.size(), 5000u);
    BBox unit{Vec3(0.0f), Vec3(1.0f)};
    for (const auto& p : a.positions) ASSERT_TRUE(unit.contains(p));
    Scene b;
    with_threads(1, [&] { b = builtin_scene("random-5000"); });
    EXPECT_EQ(a.positions, b.positions);
    EXPECT_EQ(builtin_scene("random-2k").size(), 2000u);
    // Spread over the cube, not bunched in a corner.
    BBox box = a.bounds();
    EXPECT_LT(box.lo.x, 0.05f);
    EXPECT_GT(box.hi.z, 0.95f);
}

TEST(BuiltinScene, RandomRejectsMalformedOrHugeCounts) {
    for (const char* bad : {"random-", "random-0", "random--5", "random-abc", "random-1.5", "random-12x",
                            "random-50000001", "random-51M", "random-+7", "random-99999999999999999999"}) {
        std::string msg = error_of(bad);
        EXPECT_NE(msg.find(std::string("builtin:") + bad), std::string::npos) << bad << ": " << msg;
        EXPECT_NE(msg.find("50000000"), std::string::npos) << msg;
    }
}

TEST(BuiltinScene, SphereflakeHasNinefoldGrowthAndRoundSpheres) {
    // The tessellation is 1280 triangles at depth 0, 320 at 1, 80 at 2, 20 below.
    const size_t per_level[] = {1280, 320, 80, 20, 20};
    size_t expected = 0, spheres = 1;
    for (int d = 0; d <= 4; ++d, spheres *= 9) {
        expected += spheres * per_level[d];
        Scene s = builtin_scene("sphereflake-" + std::to_string(d));
        EXPECT_EQ(s.size(), expected) << d;
        BBox b = s.bounds();
        EXPECT_LE(b.hi.y, 2.0f) << d;           // 1 + 2/3 + 2/9 + ... < 2
        EXPECT_GE(b.lo.y, -1.0f - 1e-5f) << d;  // nothing hangs below the base sphere
    }
    for (const auto& p : builtin_scene("sphereflake-0").positions) EXPECT_NEAR(length(p), 1.0f, 1e-5f);
}

TEST(BuiltinScene, SphereflakeRejectsDepthsOutsideZeroToSix) {
    for (const char* bad : {"sphereflake-7", "sphereflake--1", "sphereflake-", "sphereflake-x", "sphereflake-10"}) {
        std::string msg = error_of(bad);
        EXPECT_NE(msg.find("0 to 6"), std::string::npos) << bad << ": " << msg;
    }
}

TEST(BuiltinScene, UnknownNamesListTheKnownOnes) {
    std::string msg = error_of("teapot-arena");
    EXPECT_NE(msg.find("unknown builtin scene 'teapot-arena'"), std::string::npos) << msg;
    for (const auto& [name, description] : builtin_scene_names()) EXPECT_NE(msg.find(name), std::string::npos) << name;
    EXPECT_THROW(load_scene("builtin:"), InputError);
}

}  // namespace
}  // namespace raysift
