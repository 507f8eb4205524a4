// The scene queries of raysift/accel/queries.h (behind the Python package's
// all_hits, count_intersections, closest_points and contains) against brute
// force: every hit along rays through shared edges and vertices of lattices
// with coplanar duplicates, over several structures; closest points against
// every triangle; inside tests at points near a box's edges and vertices and
// near an icosphere's surface.
#include "raysift/accel/queries.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "adversarial_scenes.h"
#include "geometry/watertight.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::test;

namespace {

/// Every hit of the ray over all triangles, in (t, prim) order.
std::vector<Hit> brute_hits(const Scene& s, const Ray& r) {
    std::vector<Hit> out;
    if (!is_traceable(r)) return out;
    const WatertightRay w(r);
    for (uint32_t i = 0; i < s.size(); ++i) {
        TriangleHit th;
        if (intersect_triangle(w, s.triangle(i), r.tmin, r.tmax, th)) out.push_back({th.t, i, th.u, th.v});
    }
    std::sort(out.begin(), out.end(), [](const Hit& a, const Hit& b) { return precedes(a.t, a.prim, b.t, b.prim); });
    return out;
}

/// An n x n lattice of unit squares (two triangles each, shared vertices) in the plane z = z0.
void add_lattice(Scene& s, int n, float z0) {
    const uint32_t base = uint32_t(s.positions.size());
    for (int y = 0; y <= n; ++y)
        for (int x = 0; x <= n; ++x) s.positions.push_back({float(x), float(y), z0});
    auto id = [&](int x, int y) { return base + uint32_t(y * (n + 1) + x); };
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            s.indices.push_back({id(x, y), id(x + 1, y), id(x + 1, y + 1)});
            s.indices.push_back({id(x, y), id(x + 1, y + 1), id(x, y + 1)});
        }
}

/// Two lattices, one duplicated exactly (coplanar duplicates with other ids), a tilted one.
Scene layered_scene() {
    Scene s;
    add_lattice(s, 6, 0.0f);
    add_lattice(s, 6, 2.0f);
    add_lattice(s, 6, 0.0f);
    Scene tilted = icosphere(2, {3, 3, 1}, 0.75f);
    s.append(tilted);
    return s;
}

/// Rays through lattice vertices and edge midpoints (axis-aligned and oblique) and random ones.
std::vector<Ray> layered_rays() {
    std::vector<Ray> rays;
    for (int y = 0; y <= 12; ++y)
        for (int x = 0; x <= 12; ++x) {
            const Vec3 p{0.5f * float(x), 0.5f * float(y), 0.0f};
            rays.push_back({p + Vec3{0, 0, -5}, 0.0f, {0, 0, 1}});
            rays.push_back({p + Vec3{-1, -2, -4}, 0.0f, {0.25f, 0.5f, 1}});
            rays.push_back({p + Vec3{0, 0, 7}, 0.0f, {0, 0, -1}, 8.0f});  // window ends between layers
        }
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> pos(-1, 7);
    for (int i = 0; i < 500; ++i) rays.push_back({{pos(rng), pos(rng), -3}, 0.0f, random_unit(rng)});
    rays.push_back({{1, 1, -1}, 0.0f, {0, 0, 0}});  // untraceable
    return rays;
}

void expect_same_hits(const std::vector<Hit>& want, std::span<const Hit> got, const Ray& r, const std::string& what) {
    ASSERT_EQ(want.size(), got.size()) << what << ": " << describe(r);
    for (size_t j = 0; j < want.size(); ++j) {
        EXPECT_EQ(want[j].prim, got[j].prim) << what << " hit " << j << ": " << describe(r);
        EXPECT_EQ(want[j].t, got[j].t) << what << " hit " << j << ": " << describe(r);
    }
}

TEST(SceneQueries, AllHitsEqualBruteForceThroughSharedEdgesAndDuplicates) {
    const Scene scene = layered_scene();
    const std::vector<Ray> rays = layered_rays();
    size_t ties = 0;
    for (const char* name : {"bvh8", "bvh2", "kdtree-sah", "grid", "octree", "brute-force"}) {
        const auto accel = build_accel(name, scene);
        const SceneQueries queries(scene, *accel);
        const HitList list = queries.all_hits(rays);
        ASSERT_EQ(list.offsets.size(), rays.size() + 1);
        for (size_t i = 0; i < rays.size(); ++i) {
            const std::vector<Hit> want = brute_hits(scene, rays[i]);
            for (size_t j = 1; j < want.size(); ++j) ties += want[j].t == want[j - 1].t;
            expect_same_hits(want, std::span(list.hits).subspan(list.offsets[i], list.offsets[i + 1] - list.offsets[i]),
                             rays[i], name);
        }
    }
    EXPECT_GT(ties, 100u);  // the rays do meet equal-t hits (duplicates, shared edges)
}

TEST(SceneQueries, MaxHitsKeepsTheNearestAndCountsAgree) {
    const Scene scene = layered_scene();
    const std::vector<Ray> rays = layered_rays();
    const auto accel = build_accel("bvh8", scene);
    const SceneQueries queries(scene, *accel);
    const HitList capped = queries.all_hits(rays, 3);
    const std::vector<uint32_t> counts = queries.count_hits(rays);
    for (size_t i = 0; i < rays.size(); ++i) {
        std::vector<Hit> want = brute_hits(scene, rays[i]);
        EXPECT_EQ(counts[i], want.size()) << describe(rays[i]);
        want.resize(std::min<size_t>(want.size(), 3));
        expect_same_hits(want,
                         std::span(capped.hits).subspan(capped.offsets[i], capped.offsets[i + 1] - capped.offsets[i]),
                         rays[i], "max_hits 3");
    }
}

TEST(SceneQueries, ClosestPointsAreTheNearestOfEveryTriangle) {
    const Scene scene = random_triangles(400, 3);
    const auto accel = build_accel("bvh8", scene);
    const SceneQueries queries(scene, *accel);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f);
    std::vector<Vec3> points(300);
    for (Vec3& p : points) p = {pos(rng), pos(rng), pos(rng)};
    const std::vector<SurfacePoint> got = queries.closest_points(points);
    for (size_t i = 0; i < points.size(); ++i) {
        // The reference: the minimum over a dense sampling of every triangle can only be farther.
        float sampled = std::numeric_limits<float>::infinity();
        for (size_t t = 0; t < scene.size(); ++t) {
            const Triangle tri = scene.triangle(t);
            for (int a = 0; a <= 8; ++a)
                for (int b = 0; a + b <= 8; ++b) {
                    const Vec3 q = tri.v0 + (tri.v1 - tri.v0) * (float(a) / 8) + (tri.v2 - tri.v0) * (float(b) / 8);
                    sampled = std::min(sampled, length(q - points[i]));
                }
        }
        ASSERT_NE(got[i].prim, kInvalidPrim);
        EXPECT_LE(got[i].distance, sampled * (1 + 1e-5f));
        EXPECT_GE(got[i].distance, sampled - 0.15f);  // no closer than the sampling spacing allows
        // The point lies on its triangle, where its barycentrics say.
        const Triangle tri = scene.triangle(got[i].prim);
        const Vec3 q = tri.v0 * (1 - got[i].u - got[i].v) + tri.v1 * got[i].u + tri.v2 * got[i].v;
        EXPECT_LT(length(q - got[i].point), 1e-5f);
        EXPECT_NEAR(length(got[i].point - points[i]), got[i].distance, 1e-5f);
    }
}

TEST(SceneQueries, ClosestPointsOfOneTriangleByRegion) {
    Scene scene;
    scene.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    const auto accel = build_accel("brute-force", scene);
    const SceneQueries queries(scene, *accel);
    const std::vector<Vec3> points{{0.2f, 0.2f, 3}, {-1, -1, 0}, {2, -0.5f, 1},
                                   {0.5f, -2, 0},   {1, 1, 0},   {-1, 0.5f, 0}};
    const std::vector<Vec3> want{{0.2f, 0.2f, 0}, {0, 0, 0}, {1, 0, 0}, {0.5f, 0, 0}, {0.5f, 0.5f, 0}, {0, 0.5f, 0}};
    const std::vector<SurfacePoint> got = queries.closest_points(points);
    for (size_t i = 0; i < points.size(); ++i) {
        EXPECT_LT(length(got[i].point - want[i]), 1e-6f) << i;
        EXPECT_NEAR(got[i].distance, length(points[i] - want[i]), 1e-6f) << i;
    }
    EXPECT_EQ(queries.closest_points(std::vector<Vec3>{{NAN, 0, 0}})[0].prim, kInvalidPrim);
}

TEST(SceneQueries, ContainsIsExactNearTheEdgesAndVerticesOfABox) {
    const Scene box = box_mesh({0, 0, 0}, {1, 1, 1});
    for (const char* name : {"bvh8", "grid"}) {
        const auto accel = build_accel(name, box);
        const SceneQueries queries(box, *accel);
        // Points at every combination of {just outside, just inside, centre} per axis: on the
        // lines through edges and vertices, within 1e-4 of the surface.
        std::vector<Vec3> points;
        std::vector<uint8_t> want;
        const float coords[] = {-1e-4f, 1e-4f, 0.5f, 1 - 1e-4f, 1 + 1e-4f, 0.0f - 0.25f, 1.25f};
        for (float x : coords)
            for (float y : coords)
                for (float z : coords) {
                    points.push_back({x, y, z});
                    auto in = [](float c) { return c > 0 && c < 1; };
                    want.push_back(uint8_t(in(x) && in(y) && in(z)));
                }
        EXPECT_EQ(queries.contains(points), want) << name;
    }
}

TEST(SceneQueries, ContainsSeparatesAnIcosphereInsideFromOutside) {
    const Scene ico = icosphere(3, {0.1f, -0.2f, 0.3f}, 1.0f);
    const auto accel = build_accel("bvh8", ico);
    const SceneQueries queries(ico, *accel);
    std::mt19937 rng(5);
    std::vector<Vec3> points;
    std::vector<uint8_t> want;
    for (int i = 0; i < 2000; ++i) {
        const float r = i % 2 ? 0.985f : 1.001f;  // inside the inscribed sphere, outside the circumscribed one
        points.push_back(Vec3{0.1f, -0.2f, 0.3f} + random_unit(rng) * r);
        want.push_back(uint8_t(i % 2));
    }
    // Points on the lines from the centre through every vertex.
    for (const Vec3& v : ico.positions) {
        const Vec3 c{0.1f, -0.2f, 0.3f};
        points.push_back(c + (v - c) * 0.5f);
        want.push_back(1);
    }
    points.push_back({NAN, 0, 0});
    want.push_back(0);
    EXPECT_EQ(queries.contains(points), want);
}

}  // namespace
