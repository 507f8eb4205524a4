// The directional structures (Haines and Greenberg's light buffer and its
// last-occluder cache, Arvo and Kirk's ray classification, ray
// reordering, the item buffer): the conservative projection onto the
// direction cube against brute force on many points, and the light paths
// of the wrappers, which the registry's random rays never take, against
// brute force on shadow rays: origins on surfaces, rays through triangle
// edges as seen from the light, triangles behind and around the light.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "adversarial_scenes.h"
#include "accel/directional/direction_cube.h"
#include "accel/directional/ray_reorder.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "raysift/render/item_buffer.h"
#include "test_support.h"
#include "geometry/watertight.h"

using namespace raysift;
using namespace raysift::directional;
using namespace raysift::test;

namespace {

using Rng = std::mt19937;

float uniform(Rng& rng, float lo, float hi) { return std::uniform_real_distribution<float>(lo, hi)(rng); }

Vec3 barycentric(const Triangle& t, float a, float b) { return t.v0 * (1 - a - b) + t.v1 * a + t.v2 * b; }

/// Random points of the triangle, its vertices and points on its edges.
std::vector<Vec3> points_of(const Triangle& t, Rng& rng, int n) {
    std::vector<Vec3> points = {t.v0, t.v1, t.v2};
    for (int i = 0; i < n; ++i) {
        float a = uniform(rng, 0, 1), b = uniform(rng, 0, 1);
        if (a + b > 1) a = 1 - a, b = 1 - b;
        if (i % 4 == 0) b = 0;          // on an edge
        if (i % 4 == 1) b = 1 - a;      // on the opposite edge
        points.push_back(barycentric(t, a, b));
    }
    return points;
}

/// Triangles around a light at the origin: small and large, crossing the
/// cube's faces and edges, behind it and all around it.
Scene around_light(size_t n, uint32_t seed) {
    Scene s = random_triangles(n, seed, -3, 3, 1.5f);
    s.add_triangle({-5, -5, 1}, {5, -5, 1}, {0, 5, 1});      // in front of +z, over every cell's centre
    s.add_triangle({1, 1, -1}, {-1, 1, 1}, {1, -1, 1});      // across three faces
    s.add_triangle({-9, -9, -0.5f}, {9, -9, -0.5f}, {0, 9, 2});  // a tilted plane passing near the light
    return s;
}

/// A scene with a light where shadow rays meet every case: boxes, random
/// triangles, a big floor, and a triangle containing the light.
struct LightScene {
    Scene scene;
    Vec3 light;
};

LightScene light_scene() {
    LightScene ls;
    ls.scene.append(box_mesh({0, 0, 0}, {1, 1, 1}));
    ls.scene.append(box_mesh({-2, -1, 0.25f}, {-0.5f, 0.75f, 3}));
    ls.scene.append(random_triangles(200, 11, -3, 3, 0.4f));
    ls.scene.add_triangle({-6, -2, -6}, {6, -2, -6}, {0, -2, 6});  // floor
    ls.light = {0.3f, 2.5f, 0.2f};
    ls.scene.add_triangle({-0.7f, 2.5f, -0.8f}, {1.3f, 2.5f, -0.6f}, {0.3f, 2.5f, 1.9f});  // the light lies in it
    ls.scene.add_triangle({0.3f, 2.5004f, 0.2f}, {0.5f, 2.6f, 0.3f}, {0.1f, 2.7f, 0.1f});  // just beside the light
    return ls;
}

/// Shadow rays to the light as the workloads make them (tmax just short of
/// it, or 1): from points on triangles, from random points, and from behind
/// triangle edges and vertices as the light sees them, so that they graze.
std::vector<Ray> shadow_rays(const Scene& s, const Vec3& light, size_t n, uint32_t seed) {
    Rng rng(seed);
    const BBox box = s.bounds();
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const Triangle t = s.triangle(std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng));
        Vec3 org;
        switch (i % 4) {
            case 0:  // on a surface
                org = points_of(t, rng, 1).back();
                break;
            case 1:  // anywhere
                org = {uniform(rng, box.lo.x, box.hi.x), uniform(rng, box.lo.y, box.hi.y), uniform(rng, box.lo.z, box.hi.z)};
                break;
            default: {  // behind an edge point or a vertex, seen from the light
                const Vec3 p = i % 4 == 2 ? points_of(t, rng, 1).back() : t.v1;
                org = light + (p - light) * uniform(rng, 1.05f, 3.0f);
            }
        }
        rays.push_back({org, 0.0f, light - org, (i / 4) % 2 ? 1.0f : 1.0f - 1e-4f});
    }
    return rays;
}

/// Expects occlusion answers equal to brute force's, every hit real.
void expect_occlusion_matches(const Accel& accel, const Scene& scene, std::span<const Ray> rays, const char* what) {
    std::vector<Hit> want(rays.size()), got(rays.size());
    BruteForce(scene).occluded(rays, want);
    accel.occluded(rays, got);
    size_t wrong = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        if (got[i].is_hit() != want[i].is_hit()) {
            if (++wrong <= 3) ADD_FAILURE() << what << ": " << describe(rays[i]) << " got " << describe(got[i])
                                            << ", brute force " << describe(want[i]);
            continue;
        }
        if (!got[i].is_hit()) continue;
        TriangleHit th;
        ASSERT_LT(got[i].prim, scene.size());
        EXPECT_TRUE(intersect_triangle(WatertightRay(rays[i]), scene.triangle(got[i].prim), rays[i].tmin,
                                       rays[i].tmax, th) &&
                    th.t == got[i].t)
            << what << ": reported occluder is not hit: " << describe(rays[i]) << " " << describe(got[i]);
    }
    EXPECT_EQ(wrong, 0u) << what;
}

double figure(const Accel& accel, const std::string& name) {
    for (const auto& [key, value] : accel.stats().figures)
        if (key == name) return value;
    ADD_FAILURE() << "no figure " << name;
    return 0;
}

std::string light_text(const Vec3& l) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%.9g,%.9g,%.9g", l.x, l.y, l.z);
    return buf;
}

}  // namespace

TEST(DirectionCube, ProjectionListsEveryCellATrianglesPointsFallIn) {
    const Scene s = around_light(scaled(300), 5);
    const Vec3 light{0, 0, 0};
    for (int res : {1, 7, 32}) {
        const DirectionGrid grid{res};
        Rng rng(9);
        size_t checked = 0;
        for (size_t i = 0; i < s.size(); ++i) {
            const Triangle t = s.triangle(i);
            if (distance_to_box(light, t.bbox()) < 1e-3) continue;  // near-list triangles are not projected
            std::set<int> cells;
            project_triangle(t, light, grid, 0.0, [&](int c) { cells.insert(c); });
            for (const Vec3& p : points_of(t, rng, 64)) {
                const int cell = grid.cell(cube_direction(p.x, p.y, p.z));
                ASSERT_TRUE(cells.count(cell)) << "res " << res << " triangle " << i << " misses cell " << cell;
                ++checked;
            }
        }
        EXPECT_GT(checked, 1000u);
    }
}

TEST(DirectionCube, ProjectionOfASmallTriangleIsSmall) {
    // Conservative, but not everything: a triangle seen under a small angle lists few cells.
    const DirectionGrid grid{64};
    std::set<int> cells;
    project_triangle({{0.1f, 0.1f, 5}, {0.2f, 0.1f, 5}, {0.1f, 0.2f, 5}}, {0, 0, 0}, grid, 1e-3,
                     [&](int c) { cells.insert(c); });
    EXPECT_GE(cells.size(), 1u);
    EXPECT_LE(cells.size(), 4u);
}

TEST(DirectionCube, LightRayTakesOnlyRaysThatEndAtTheLight) {
    const DirectionGrid grid{16};
    const Vec3 light{1, 2, 3};
    LightRay lr;
    const Vec3 org{4.3f, 1.1f, 2.2f};
    EXPECT_TRUE(light_ray({org, 0, light - org, 0.9999f}, light, 0.01, grid, lr));
    EXPECT_GT(lr.far_distance, length(light - org) * 0.999);
    EXPECT_FALSE(light_ray({org, 0, light - org, 2.0f}, light, 0.01, grid, lr));          // beyond the light
    EXPECT_FALSE(light_ray({org, 0, Vec3{1, 0, 0}, 0.5f}, light, 0.01, grid, lr));        // elsewhere
    EXPECT_FALSE(light_ray({light, 0, Vec3{1, 0, 0}, 1.0f}, light, 0.01, grid, lr));      // from the light
}

TEST(DirectionCube, LightParameterIsAPoint) {
    AccelConfig c;
    EXPECT_FALSE(light_param(c));
    c.params["light"] = "1,-2.5,3e2";
    EXPECT_EQ(*light_param(c), (Vec3{1, -2.5f, 300}));
    for (const char* bad : {"1,2", "1,2,3,4", "a,b,c", "1,nan,2", "1,2,inf", ""}) {
        c.params["light"] = bad;
        EXPECT_THROW(light_param(c), std::invalid_argument) << bad;
    }
}

TEST(DirectionCube, CommonEndPointOnlyWhenEveryRayEndsThere) {
    const Vec3 light{10, 20, -5};
    std::vector<Ray> rays = shadow_rays(random_triangles(50, 3, -5, 5), light, 64, 4);
    ASSERT_TRUE(common_end_point(rays));
    EXPECT_LT(length(*common_end_point(rays) - light), 1e-4f);
    rays[7].dir = rays[7].dir * 0.5f;
    EXPECT_FALSE(common_end_point(rays));
}

class PointLightWrappers : public ::testing::TestWithParam<const char*> {};

TEST_P(PointLightWrappers, ShadowRaysAgreeWithBruteForceWithTheLightGivenOrFound) {
    const LightScene ls = light_scene();
    const std::vector<Ray> rays = shadow_rays(ls.scene, ls.light, scaled(6000), 21);
    for (bool given : {true, false}) {
        AccelConfig config;
        config.params["res"] = "16";
        if (given) config.params["light"] = light_text(ls.light);
        const auto accel = build_accel(GetParam(), ls.scene, config);
        expect_occlusion_matches(*accel, ls.scene, rays, given ? "light given" : "light found");
        EXPECT_GT(figure(*accel, "light rays %"), 80.0) << "the light path must answer most shadow rays";
        EXPECT_EQ(figure(*accel, "lights"), 1.0);
    }
}

TEST_P(PointLightWrappers, ShadowRaysAgreeAroundALightInsideClutter) {
    const Scene s = around_light(scaled(400), 8);
    for (int res : {1, 5, 64}) {
        AccelConfig config;
        config.params["res"] = std::to_string(res);
        config.params["light"] = "0,0,0";
        const auto accel = build_accel(GetParam(), s, config);
        expect_occlusion_matches(*accel, s, shadow_rays(s, {0, 0, 0}, scaled(3000), uint32_t(res)),
                                 ("res " + std::to_string(res)).c_str());
    }
}

TEST_P(PointLightWrappers, OtherRaysGoToTheBase) {
    const LightScene ls = light_scene();
    AccelConfig config;
    config.params["light"] = light_text(ls.light);
    config.params["base"] = "grid";
    const auto accel = build_accel(GetParam(), ls.scene, config);
    Rng rng(3);
    std::vector<Ray> rays;
    for (int i = 0; i < 500; ++i)
        rays.push_back({Vec3{uniform(rng, -3, 3), uniform(rng, -3, 3), uniform(rng, -3, 3)}, 0, random_unit(rng)});
    expect_agrees_with_brute_force(*accel, ls.scene, rays, GetParam());
}

TEST_P(PointLightWrappers, SameHitsForAnyThreadCount) {
    const LightScene ls = light_scene();
    const std::vector<Ray> rays = shadow_rays(ls.scene, ls.light, scaled(4000), 5);
    AccelConfig config;
    config.params["light"] = light_text(ls.light);
    const auto accel = build_accel(GetParam(), ls.scene, config);
    std::vector<Hit> one(rays.size()), two(rays.size());
    with_threads(1, [&] { accel->occluded(rays, one); });
    with_threads(2, [&] { accel->occluded(rays, two); });
    for (size_t i = 0; i < rays.size(); ++i) ASSERT_EQ(one[i].prim, two[i].prim) << i;
}

TEST_P(PointLightWrappers, BadParametersAreRefused) {
    const Scene s = random_triangles(20, 1);
    for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
             {"light", "1,2"}, {"res", "0"}, {"res", "x"}, {"base", "nope"}, {"base", "lightbuffer"}, {"size", "3"}}) {
        AccelConfig config;
        config.params[key] = value;
        EXPECT_THROW(build_accel(GetParam(), s, config), std::invalid_argument) << key << "=" << value;
    }
}

INSTANTIATE_TEST_SUITE_P(Directional, PointLightWrappers, ::testing::Values("lightbuffer", "occluder-cache"),
                         [](const auto& info) {
                             std::string s = info.param;
                             std::replace(s.begin(), s.end(), '-', '_');
                             return s;
                         });

TEST(LastOccluderCache, HitsTheCacheOnCoherentShadowRays) {
    const LightScene ls = light_scene();
    // Rays from a small patch of the floor: neighbours share their occluder.
    std::vector<Ray> rays;
    Rng rng(2);
    for (int i = 0; i < 2000; ++i) {
        const Vec3 org{uniform(rng, 0.2f, 0.6f), -1.99f, uniform(rng, 0.2f, 0.6f)};
        rays.push_back({org, 0, ls.light - org, 1.0f - 1e-4f});
    }
    AccelConfig config;
    config.params["light"] = light_text(ls.light);
    config.params["res"] = "64";
    const auto accel = build_accel("occluder-cache", ls.scene, config);
    expect_occlusion_matches(*accel, ls.scene, rays, "patch");
    EXPECT_GT(figure(*accel, "cache hit %"), 50.0);
}

namespace {

/// Rays from inside and around the scene in every direction, half aimed at triangles.
std::vector<Ray> mixed_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    const BBox b = s.bounds();
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 org{uniform(rng, b.lo.x - 1, b.hi.x + 1), uniform(rng, b.lo.y - 1, b.hi.y + 1),
                       uniform(rng, b.lo.z - 1, b.hi.z + 1)};
        const Triangle t = s.triangle(std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng));
        rays.push_back({org, i % 5 == 0 ? -0.5f : 0.0f, i % 2 ? random_unit(rng) : points_of(t, rng, 1).back() - org});
    }
    return rays;
}

std::vector<Hit> trace_with(const Accel& accel, Query q, std::span<const Ray> rays, unsigned threads) {
    std::vector<Hit> hits(rays.size());
    with_threads(threads, [&] { accel.trace(q, rays, hits); });
    return hits;
}

}  // namespace

TEST(RayClassification, SameHitsForAnyBudgetAndThreadCount) {
    const Scene s = random_triangles(scaled(1500), 17, -2, 2, 0.2f);
    const std::vector<Ray> rays = mixed_rays(s, scaled(1500), 3);
    AccelConfig small, large;
    small.params["memory_mb"] = "1";
    large.params["memory_mb"] = "4096";
    const auto tight = build_accel("ray-classification", s, small);
    const auto roomy = build_accel("ray-classification", s, large);
    for (Query q : {Query::closest, Query::any}) {
        const std::vector<Hit> want = trace_with(*roomy, q, rays, 1);
        for (const Accel* a : {tight.get(), roomy.get()})
            for (unsigned threads : {1u, 2u}) {
                const std::vector<Hit> got = trace_with(*a, q, rays, threads);
                for (size_t i = 0; i < rays.size(); ++i)
                    ASSERT_TRUE(got[i].prim == want[i].prim && got[i].t == want[i].t)
                        << "ray " << i << " threads " << threads << ": " << describe(got[i]) << " vs "
                        << describe(want[i]);
            }
    }
    expect_agrees_with_brute_force(*tight, s, rays, "1 MB budget");
    EXPECT_GT(figure(*tight, "budget stops"), 0.0) << "the small budget must stop the subdivision";
    EXPECT_LE(tight->memory_bytes(), uint64_t(1.1 * 1024 * 1024) + 6 * 4 * s.size() + 64 * s.size());
    EXPECT_GT(figure(*roomy, "hypercubes"), figure(*tight, "hypercubes"));
}

TEST(RayClassification, RepeatedTrianglesStayBounded) {
    Scene s;
    for (int i = 0; i < 2000; ++i) s.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    s.append(random_triangles(200, 4));
    const std::vector<Ray> rays = mixed_rays(s, scaled(1000), 8);
    AccelConfig config;
    config.params["memory_mb"] = "64";
    const auto accel = build_accel("ray-classification", s, config);
    expect_agrees_with_brute_force(*accel, s, rays, "repeated triangles");
    // Lists that no halving shrinks stop splitting before the budget has to
    // (without that rule the stack's hypercubes split to the depth limit).
    EXPECT_EQ(figure(*accel, "budget stops"), 0.0);
    EXPECT_LT(accel->memory_bytes(), uint64_t(64) << 20);
}

TEST(RayClassification, BadParametersAreRefused) {
    const Scene s = random_triangles(20, 1);
    for (const auto& [key, value] : std::vector<std::pair<std::string, std::string>>{
             {"memory_mb", "0"}, {"memory_mb", "nan"}, {"leaf_size", "0"}, {"max_depth", "1.5"}, {"base", "bvh8"}}) {
        AccelConfig config;
        config.params[key] = value;
        EXPECT_THROW(build_accel("ray-classification", s, config), std::invalid_argument) << key << "=" << value;
    }
}

TEST(ItemBuffer, FirstHitsMatchTheCameraRaysOnNearlyEveryPixel) {
    for (const char* name : {"cornell", "teapot-stadium"}) {
        const Scene s = builtin_scene(name);
        for (bool inside : {false, true}) {
            // From the scene's own view, and from inside its bounds (triangles cross the near plane).
            View view = default_view(s);
            if (inside) view.eye = s.bounds().center(), view.look_at = view.eye + Vec3{0.3f, -0.2f, 1};
            const Camera camera{view, 64, 48};
            const std::vector<Ray> rays = primary_rays(camera);
            std::vector<Hit> want(rays.size());
            BruteForce(s).intersect(rays, want);
            const ItemBuffer items = rasterise_items(s, camera);
            const std::vector<Hit> got = item_buffer_hits(s, items, rays);
            size_t agree = 0, covered = 0;
            for (size_t i = 0; i < rays.size(); ++i) {
                agree += got[i].prim == want[i].prim;
                covered += items.prim[i] != kInvalidPrim;
            }
            EXPECT_GT(covered, rays.size() / 4) << name;
            // Pixel centres on a shared edge or a depth tie may go either way.
            EXPECT_GE(double(agree), 0.98 * double(rays.size())) << name << (inside ? " inside" : "");
            with_threads(2, [&] { EXPECT_EQ(rasterise_items(s, camera).prim, items.prim); });
        }
    }
}

TEST(RayReorder, MortonOrderIsAPermutationThatGroupsNearbyRays) {
    const Scene s = random_triangles(500, 2, -2, 2);
    const std::vector<Ray> rays = mixed_rays(s, 5000, 6);
    const std::vector<uint32_t> order = morton_order(rays, s.bounds());
    std::vector<uint32_t> sorted_ids(order);
    std::sort(sorted_ids.begin(), sorted_ids.end());
    for (size_t i = 0; i < sorted_ids.size(); ++i) ASSERT_EQ(sorted_ids[i], i);
    for (size_t i = 1; i < order.size(); ++i)
        ASSERT_LE(morton_key(rays[order[i - 1]], s.bounds()), morton_key(rays[order[i]], s.bounds()));
    // Traced in Morton order and put back, the hits are the unsorted batch's.
    const auto accel = build_accel("bvh8", s);
    std::vector<Hit> direct(rays.size()), sorted_hits(rays.size()), back(rays.size());
    accel->intersect(rays, direct);
    accel->intersect(gather(rays, order), sorted_hits);
    scatter(sorted_hits, order, back);
    for (size_t i = 0; i < rays.size(); ++i) ASSERT_TRUE(back[i].prim == direct[i].prim && back[i].t == direct[i].t);
    // Consecutive sorted rays share a cube face and start close together.
    size_t same_face = 0;
    for (size_t i = 1; i < order.size(); ++i)
        same_face += morton_key(rays[order[i - 1]], s.bounds()) >> 60 == morton_key(rays[order[i]], s.bounds()) >> 60;
    EXPECT_GT(same_face, order.size() - 7);
}
