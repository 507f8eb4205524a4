// The general BSP tree (bsp): the exact cell areas its SAH uses, that it
// really uses arbitrary planes where they fit the geometry, that every
// triangle is kept, and that its parameters are checked. Its hits are
// checked by the conformance and adversarial suites like every structure.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <stdexcept>

#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "accel/bsp/bsp.h"
#include "accel/bsp/polytope.h"
#include "raysift/core/error.h"
#include "raysift/io/mesh.h"

using namespace raysift;
using namespace raysift::bsp;

namespace {

/// n parallel thin strips, each two triangles, in planes tilted 45 degrees about the z axis.
Scene slanted_strips(int n) {
    Scene s;
    const float r = std::sqrt(0.5f);
    for (int i = 0; i < n; ++i) {
        const float off = 0.1f * float(i);
        auto p = [&](float u, float z) { return Vec3{u * r + off, u * r - off, z}; };
        s.add_triangle(p(0, 0), p(4, 0), p(4, 1));
        s.add_triangle(p(0, 0), p(4, 1), p(0, 1));
    }
    return s;
}

}  // namespace

TEST(BspPolytope, BoxAndAxisSplitAreas) {
    const Polytope box = Polytope::box({{0, 0, 0}, {1, 2, 3}});
    EXPECT_NEAR(box.area(), 2 * (2 + 6 + 3), 1e-12);
    const auto [below, above] = box.split_areas({{0, 0, 1}, 1.0});  // 1x2x1 and 1x2x2
    EXPECT_NEAR(below, 2 * (2 + 2 + 1), 1e-12);
    EXPECT_NEAR(above, 2 * (2 + 4 + 2), 1e-12);
}

TEST(BspPolytope, DiagonalCutAreasMatchThePartsAndGeometry) {
    const Polytope cube = Polytope::box({{0, 0, 0}, {1, 1, 1}});
    const double r = 1 / std::sqrt(2.0);
    const Plane diagonal{{r, r, 0}, r};  // through two opposite vertical edges: two prisms
    const auto [below, above] = cube.split_areas(diagonal);
    const double prism = 2 * 0.5 + 1 + 1 + std::sqrt(2.0);  // two half squares, two sides, the diagonal cap
    EXPECT_NEAR(below, prism, 1e-12);
    EXPECT_NEAR(above, prism, 1e-12);
    const auto [part_below, part_above] = cube.split(diagonal);
    EXPECT_NEAR(part_below.area(), below, 1e-12);
    EXPECT_NEAR(part_above.area(), above, 1e-12);
    // Cutting a part again gives the same areas as building the smaller part.
    const Plane half{{0, 0, 1}, 0.5};
    const auto [a, b] = part_below.split_areas(half);
    const auto [pa, pb] = part_below.split(half);
    EXPECT_NEAR(a, pa.area(), 1e-12);
    EXPECT_NEAR(b, pb.area(), 1e-12);
    EXPECT_NEAR(a, 2 * 0.5 + 2 * 0.5 + std::sqrt(2.0) * 0.5, 1e-12);  // two triangles, two sides, the diagonal
}

TEST(BspPolytope, PlaneMissingTheCellLeavesItOnOneSide) {
    const Polytope cube = Polytope::box({{0, 0, 0}, {1, 1, 1}});
    const auto [below, above] = cube.split_areas({{1, 0, 0}, 2.0});
    EXPECT_NEAR(below, 6.0, 1e-12);
    EXPECT_NEAR(above, 0.0, 1e-12);
}

TEST(Bsp, SlantedGeometryGetsGeneralPlanesAndLowerCost) {
    const Scene scene = slanted_strips(24);
    BspOptions general, axis;
    axis.orientations = false;
    const BspLayout g = build_bsp(scene, general), a = build_bsp(scene, axis);
    EXPECT_GT(g.general_nodes, 0u);
    EXPECT_EQ(a.general_nodes, 0u);
    // The strips' own planes separate them without cutting any: fewer references and a lower SAH.
    EXPECT_LT(g.sah_cost, a.sah_cost);
    EXPECT_LE(g.refs.size(), a.refs.size());
}

TEST(Bsp, EveryTriangleIsReferencedAndDuplicationIsBounded) {
    const Scene scene = slanted_strips(40);
    BspOptions o;
    o.max_refs_per_triangle = 2.0f;
    const BspTree tree(scene, o);
    const std::vector<uint32_t> prims = tree.prims();
    const std::set<uint32_t> distinct(prims.begin(), prims.end());
    EXPECT_EQ(distinct.size(), scene.size());
    // Each subtree holds at most its share of the budget, so the leaves hold at most the root's.
    EXPECT_LE(prims.size(), size_t(2.0 * double(scene.size())));
}

TEST(Bsp, HitsAgreeWithBruteForceOnSlantedStrips) {
    const Scene scene = slanted_strips(30);
    const auto bsp = build_accel("bsp", scene);
    const BruteForce reference(scene);
    std::vector<Ray> rays;
    for (int i = 0; i < 400; ++i) {
        const float u = float(i % 20) / 19.0f, v = float(i / 20) / 19.0f;
        rays.push_back({{-2.0f, 6.0f * u - 3.0f, v}, 0.0f, normalize(Vec3{1.0f, 0.3f * (v - 0.5f), 0.05f}), INFINITY});
    }
    std::vector<Hit> got(rays.size()), want(rays.size());
    bsp->intersect(rays, got);
    reference.intersect(rays, want);
    int hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(got[i].prim, want[i].prim) << "ray " << i;
        hits += want[i].is_hit();
    }
    EXPECT_GT(hits, 100);
}

TEST(Bsp, RejectsBadParameters) {
    const Scene scene = slanted_strips(2);
    EXPECT_THROW(build_accel("bsp", scene, {.params = {{"max_depth", "99"}}}), std::invalid_argument);
    EXPECT_THROW(build_accel("bsp", scene, {.params = {{"intersection_cost", "nan"}}}), std::invalid_argument);
    EXPECT_THROW(build_accel("bsp", scene, {.params = {{"orientation", "on"}}}), std::invalid_argument);
}

TEST(Bsp, EmptyAndDegenerateScenesMissEverything) {
    Scene scene;
    scene.add_triangle({0, 0, 0}, {1, 1, 1}, {2, 2, 2});  // zero area
    const auto bsp = build_accel("bsp", scene);
    std::vector<Ray> rays{{{0.5f, 0.5f, -1}, 0, {0, 0, 1}, INFINITY}};
    std::vector<Hit> hits(1);
    bsp->intersect(rays, hits);
    EXPECT_FALSE(hits[0].is_hit());
}

TEST(StudyScenes, RotateSuffixTurnsTheSceneAboutItsCentre) {
    const Scene plain = load_scene("builtin:cornell");
    const Scene turned = load_scene("builtin:cornell@rotate=z,90");
    ASSERT_EQ(plain.size(), turned.size());
    BBox a, b;
    for (const Vec3& p : plain.positions) a.extend(p);
    for (const Vec3& p : turned.positions) b.extend(p);
    // A quarter turn about z swaps the box's x and y extents and keeps its centre and z extent.
    EXPECT_NEAR(a.diagonal().x, b.diagonal().y, 1e-3);
    EXPECT_NEAR(a.diagonal().y, b.diagonal().x, 1e-3);
    EXPECT_NEAR(a.diagonal().z, b.diagonal().z, 1e-3);
    EXPECT_NEAR(length(a.center() - b.center()), 0.0f, 1e-3);
    // Lengths are kept for any axis.
    const Scene slanted = load_scene("builtin:cornell@rotate=1,2,3,30");
    for (size_t i = 0; i < plain.size(); i += 5)
        EXPECT_NEAR(length(plain.triangle(i).normal()), length(slanted.triangle(i).normal()),
                    1e-4 * length(plain.triangle(i).normal()) + 1e-6);
    EXPECT_EQ(turned.name, "builtin:cornell@rotate=z,90");
}

TEST(StudyScenes, BadRotationsAreInputErrors) {
    for (const char* spec : {"builtin:cornell@rotate=w,10", "builtin:cornell@rotate=0,0,0,10",
                             "builtin:cornell@rotate=x,nan", "builtin:cornell@rotate=x", "builtin:cornell@rotate=1,2,30"})
        EXPECT_THROW(load_scene(spec), InputError) << spec;
}

TEST(StudyScenes, PowerLinesRunOffTheAxes) {
    const Scene s = load_scene("builtin:power-lines");
    EXPECT_EQ(s.size(), 76800u);
    // Every wire's long edges point away from all three axes by more than 5 degrees.
    for (size_t i = 0; i < s.size(); i += 97) {
        const Triangle t = s.triangle(i);
        Vec3 longest = t.v1 - t.v0;
        for (const Vec3& e : {t.v2 - t.v1, t.v0 - t.v2})
            if (length(e) > length(longest)) longest = e;
        const Vec3 d = abs(normalize(longest));
        EXPECT_LT(std::max({d.x, d.y, d.z}), std::cos(5.0f * 3.14159265f / 180.0f)) << "triangle " << i;
    }
}
