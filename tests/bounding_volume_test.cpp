// Bounding volumes over one BVH topology (bvh-sphere, bvh-aabb, bvh-obb,
// bvh-kdop14/18/26, bvh-dobb): each fitted volume holds its subtree's
// geometry, tighter kinds waste fewer volume tests on slanted geometry, the
// 14-DOP area is the box's less its cut corners, the 14-DOP SAH build lowers
// the cost it minimises, the study counters are consistent, and parameters
// are checked. Hits are
// checked by the conformance and adversarial suites like every structure.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <stdexcept>

#include "accel/bounding_volumes/volume_bvh.h"

using namespace raysift;
using bv::VolumeBvh;
using bv::VolumeKind;

namespace {

/// Long thin triangles along a direction tilted out of every axis plane: where boxes are loose.
Scene slanted_sticks(int n) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> pos(-1, 1);
    const Vec3 axis = normalize(Vec3{1, 0.7f, 0.4f}), side = normalize(cross(axis, Vec3{0, 0, 1}));
    Scene s;
    for (int i = 0; i < n; ++i) {
        const Vec3 base{pos(rng) * 3, pos(rng) * 3, pos(rng) * 3};
        s.add_triangle(base, base + axis * 1.5f, base + side * 0.02f);
    }
    return s;
}

std::vector<Ray> rays_through(const Scene& scene, int n) {
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-4, 4);
    std::vector<Ray> rays;
    for (int i = 0; i < n; ++i) {
        const Vec3 from{u(rng), u(rng), 12.0f}, to{u(rng), u(rng), u(rng)};
        rays.push_back({from, 0.0f, normalize(to - from), INFINITY});
    }
    return rays;
}

double vertex_distance(const Vec3& a, const float* c) {
    const double d[3] = {double(a.x) - c[0], double(a.y) - c[1], double(a.z) - c[2]};
    return std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

}  // namespace

TEST(BoundingVolumes, RootSphereAndObbHoldEveryVertex) {
    const Scene scene = slanted_sticks(300);
    const VolumeBvh sphere(scene, VolumeKind::sphere, 4), obb(scene, VolumeKind::obb, 4);
    const auto s = sphere.volume(0), o = obb.volume(0);
    for (size_t i = 0; i < scene.size(); ++i) {
        const Triangle t = scene.triangle(i);
        for (const Vec3& v : {t.v0, t.v1, t.v2}) {
            EXPECT_LE(vertex_distance(v, s.data()), s[3]);
            for (int a = 0; a < 3; ++a) {
                const double p = double(o[3 * a]) * v.x + double(o[3 * a + 1]) * v.y + double(o[3 * a + 2]) * v.z;
                EXPECT_GE(p, o[9 + a]);
                EXPECT_LE(p, o[12 + a]);
            }
        }
    }
}

TEST(BoundingVolumes, ObbOfASlantedStickIsTighterThanItsBox) {
    Scene scene;
    const Vec3 axis = normalize(Vec3{1, 1, 1});
    scene.add_triangle({0, 0, 0}, axis * 10.0f, normalize(Vec3{1, -1, 0}) * 0.1f);
    const VolumeBvh obb(scene, VolumeKind::obb, 4);
    const auto o = obb.volume(0);
    double area = 0, e[3];
    for (int a = 0; a < 3; ++a) e[a] = double(o[12 + a]) - o[9 + a];
    area = 2 * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0]);
    const BBox box = scene.triangle(0).bbox();
    EXPECT_LT(area, 0.1 * box.area());
}

TEST(BoundingVolumes, TighterKindsWasteFewerVolumeTestsOnSlantedGeometry) {
    const Scene scene = slanted_sticks(2000);
    const std::vector<Ray> rays = rays_through(scene, 2000);
    const auto count = [&](VolumeKind k) { return VolumeBvh(scene, k, 4).measure(rays); };
    const bv::VolumeCounts aabb = count(VolumeKind::aabb), kdop26 = count(VolumeKind::kdop26),
                           obb = count(VolumeKind::obb), sphere = count(VolumeKind::sphere);
    for (const bv::VolumeCounts& c : {aabb, kdop26, obb, sphere}) {
        EXPECT_LE(c.volume_hits, c.volume_tests);
        EXPECT_LE(c.false_positives, c.volume_hits);
        EXPECT_GT(c.triangle_tests, 0);
    }
    // The 26-DOP contains the box's slabs and 10 more: its false positives must be clearly fewer.
    EXPECT_LT(kdop26.false_positives, 0.9 * aabb.false_positives);
    EXPECT_LT(obb.false_positives, aabb.false_positives);
    // Spheres around long sticks are far larger than their boxes.
    EXPECT_GT(sphere.false_positives, aabb.false_positives);
}

TEST(BoundingVolumes, Kdop14AreaIsTheBoxLessItsCutCorners) {
    // The unit cube: all 7 slabs touch it (the diagonals at their corners).
    std::array<float, 14> cube = {0, 0, 0, 0, -1, -1, -1, 1, 1, 1, 3, 2, 2, 2};
    EXPECT_DOUBLE_EQ(bv::kdop14_area(cube), 6.0);
    // x + y + z <= 2.5 cuts the (1, 1, 1) corner 0.5 deep: three triangles of 0.125 give way to
    // an equilateral one of side 0.5 sqrt 2.
    cube[7 + 3] = 2.5f;
    EXPECT_NEAR(bv::kdop14_area(cube), 6.0 - 3 * 0.125 + std::sqrt(3.0) / 4 * 0.5, 1e-12);
    // The same cut of the opposite corner, by the lower slab of the same direction.
    cube[7 + 3] = 3, cube[3] = 0.5f;
    EXPECT_NEAR(bv::kdop14_area(cube), 6.0 - 3 * 0.125 + std::sqrt(3.0) / 4 * 0.5, 1e-12);
}

TEST(BoundingVolumes, KdopSahBuildLowersTheKdopSahOfSlantedGeometry) {
    const Scene scene = slanted_sticks(2000);
    const VolumeBvh refitted(scene, VolumeKind::kdop14, 4), optimised(scene, VolumeKind::kdop14, 4, bv::SplitCost::kdop14_sah);
    // The cost the build minimises, over trees of the same triangles.
    EXPECT_LT(optimised.kdop14_sah_cost(), 0.95 * refitted.kdop14_sah_cost());
    const std::vector<Ray> rays = rays_through(scene, 2000);
    EXPECT_LT(optimised.measure(rays).volume_tests, refitted.measure(rays).volume_tests);
    EXPECT_THROW(VolumeBvh(scene, VolumeKind::aabb, 4).kdop14_sah_cost(), std::logic_error);
    EXPECT_THROW(build_accel("bvh-kdop14", scene, {.params = {{"sah", "obb"}}}), std::invalid_argument);
    EXPECT_THROW(build_accel("bvh-aabb", scene, {.params = {{"sah", "kdop"}}}), std::invalid_argument);
}

TEST(BoundingVolumes, BytesPerNodeFollowTheVolume) {
    const Scene scene = slanted_sticks(50);
    auto bytes = [&](const char* name) {
        for (const auto& [key, value] : build_accel(name, scene)->stats().figures)
            if (key == "bytes_per_node") return value;
        return -1.0;
    };
    // 8 bytes of topology plus the volume's floats.
    EXPECT_EQ(bytes("bvh-sphere"), 8 + 4 * 4);
    EXPECT_EQ(bytes("bvh-aabb"), 8 + 6 * 4);
    EXPECT_EQ(bytes("bvh-kdop14"), 8 + 14 * 4);
    EXPECT_EQ(bytes("bvh-kdop18"), 8 + 18 * 4);
    EXPECT_EQ(bytes("bvh-kdop26"), 8 + 26 * 4);
    EXPECT_EQ(bytes("bvh-dobb"), 8 + 8 * 4);
    EXPECT_EQ(bytes("bvh-obb"), 8 + 16 * 4);
}

TEST(BoundingVolumes, RejectsBadParameters) {
    const Scene scene = slanted_sticks(5);
    EXPECT_THROW(build_accel("bvh-kdop14", scene, {.params = {{"max_leaf", "0"}}}), std::invalid_argument);
    EXPECT_THROW(build_accel("bvh-obb", scene, {.params = {{"bins", "8"}}}), std::invalid_argument);
}
