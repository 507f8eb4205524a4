// The camera and the three benchmark workloads: framing, pixel order, and
// secondary rays that start where docs/workloads.md says, for any thread count.
#include "raysift/render/workloads.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>

#include "raysift/accel/brute_force.h"
#include "raysift/core/parallel.h"
#include "raysift/render/camera.h"
#include "test_support.h"

using namespace raysift;

namespace {

bool bit_identical(const std::vector<Ray>& a, const std::vector<Ray>& b) {
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(Ray)) == 0);
}

Camera framed_camera(const Scene& scene, int w = 64, int h = 48) {
    return {default_view(scene), w, h};
}

/// A floor quad (two triangles in y = 0) seen from above and in front, with
/// an occluder and a tall pole that puts the light well above the occluder.
Scene floor_scene() {
    Scene s;
    s.add_triangle({-10, 0, -10}, {10, 0, -10}, {10, 0, 10});
    s.add_triangle({-10, 0, -10}, {10, 0, 10}, {-10, 0, 10});
    s.add_triangle({-1, 2, -1}, {1, 2, -1}, {0, 2, 1});   // an occluder above the centre, below the light
    s.add_triangle({9, 0, 9}, {9.5f, 0, 9}, {9, 10, 9});  // a pole in the corner that raises the bounds
    s.view = View{{0, 5, 8}, {0, 0, 0}, {0, 1, 0}, 50.0f};
    return s;
}

struct Traced {
    Workloads w;
    std::vector<Hit> primary_hits;
};

Traced traced_workloads(const Scene& scene, const Camera& camera, uint64_t seed = 1) {
    BruteForce tracer(scene);
    Traced t{make_workloads(scene, tracer, camera, seed), {}};
    t.primary_hits.resize(t.w.primary.size());
    tracer.intersect(t.w.primary, t.primary_hits);
    return t;
}

/// The unit geometric normal of the hit triangle, turned to face the ray.
Vec3 facing_normal(const Scene& scene, const Ray& ray, const Hit& hit) {
    Vec3 n = normalize(scene.triangle(hit.prim).normal());
    return dot(n, ray.dir) > 0 ? -n : n;
}

}  // namespace

TEST(Camera, MakesOneRayPerPixelRowMajorFromTheTopLeft) {
    Camera cam{View{{0, 0, 0}, {0, 0, -1}, {0, 1, 0}, 90.0f}, 5, 3};
    const auto rays = primary_rays(cam);
    ASSERT_EQ(rays.size(), 15u);
    const Ray& top_left = rays[0];
    EXPECT_LT(top_left.dir.x, 0.0f);  // left of the view axis
    EXPECT_GT(top_left.dir.y, 0.0f);  // above it
    EXPECT_GT(rays[4].dir.x, 0.0f);   // the end of the first row is right
    EXPECT_LT(rays[14].dir.y, 0.0f);  // the last row is below
    const Ray& centre = rays[7];      // the centre pixel of an odd-sized picture looks straight ahead
    EXPECT_NEAR(centre.dir.x, 0.0f, 1e-6f);
    EXPECT_NEAR(centre.dir.y, 0.0f, 1e-6f);
    for (const Ray& r : rays) {
        EXPECT_NEAR(length(r.dir), 1.0f, 1e-6f);
        EXPECT_EQ(r.tmin, 0.0f);
        EXPECT_TRUE(std::isinf(r.tmax));
        EXPECT_EQ(r.org, cam.view.eye);
    }
}

TEST(Camera, VerticalFovSpansThePixelCentres) {
    const int h = 101;
    Camera cam{View{{0, 0, 0}, {0, 0, -1}, {0, 1, 0}, 60.0f}, 1, h};
    const auto rays = primary_rays(cam);
    // The top pixel centre is half a pixel below the top edge of the fov.
    const float top = std::atan2(rays[0].dir.y, -rays[0].dir.z);
    const float expected = std::atan((1.0f - 1.0f / h) * std::tan(30.0f * std::numbers::pi_v<float> / 180.0f));
    EXPECT_NEAR(top, expected, 1e-5f);
}

TEST(Camera, RejectsDegenerateCameras) {
    EXPECT_THROW(primary_rays({View{{0, 0, 0}, {0, 0, -1}, {0, 1, 0}, 60}, 0, 10}), std::invalid_argument);
    EXPECT_THROW(primary_rays({View{{1, 1, 1}, {1, 1, 1}, {0, 1, 0}, 60}, 4, 4}), std::invalid_argument);
    EXPECT_THROW(primary_rays({View{{0, 0, 0}, {0, 1, 0}, {0, 1, 0}, 60}, 4, 4}), std::invalid_argument);
    EXPECT_THROW(primary_rays({View{{0, 0, 0}, {0, 0, -1}, {0, 1, 0}, 180}, 4, 4}), std::invalid_argument);
}

TEST(Camera, DefaultViewIsTheScenesOwnWhenItHasOne) {
    Scene s = floor_scene();
    const View v = default_view(s);
    EXPECT_EQ(v.eye, s.view->eye);
    EXPECT_EQ(v.look_at, s.view->look_at);
    EXPECT_EQ(v.fov_deg, s.view->fov_deg);
}

TEST(Camera, FramedViewSeesTheWholeModelFromOutside) {
    const Scene s = test::random_triangles(500, 3, -5, 20);
    const View v = default_view(s);
    const BBox b = s.bounds();
    EXPECT_FALSE(b.contains(v.eye));
    EXPECT_EQ(v.look_at, b.center());
    // Every corner of the bounds lies inside the vertical half-angle around the view axis.
    const Vec3 forward = normalize(v.look_at - v.eye);
    const float half = 0.5f * v.fov_deg * std::numbers::pi_v<float> / 180.0f;
    for (int c = 0; c < 8; ++c) {
        const Vec3 corner{c & 1 ? b.hi.x : b.lo.x, c & 2 ? b.hi.y : b.lo.y, c & 4 ? b.hi.z : b.lo.z};
        const float angle = std::acos(std::clamp(dot(normalize(corner - v.eye), forward), -1.0f, 1.0f));
        EXPECT_LE(angle, half + 1e-4f) << "corner " << c;
    }
}

TEST(Workloads, SecondaryCountsMatchPrimaryHits) {
    const Scene s = test::random_triangles(2000, 5);
    const Traced t = traced_workloads(s, framed_camera(s));
    size_t hits = 0;
    for (const Hit& h : t.primary_hits) hits += h.is_hit();
    EXPECT_EQ(t.w.primary.size(), 64u * 48u);
    EXPECT_GT(hits, 0u);
    EXPECT_LT(hits, t.w.primary.size());  // some pixels miss, and make no secondary rays
    EXPECT_EQ(t.w.shadow.size(), hits);
    EXPECT_EQ(t.w.diffuse.size(), hits);
}

TEST(Workloads, MissedPrimaryRaysMakeNoSecondaryRays) {
    Scene s = test::random_triangles(200, 6);
    s.view = View{{0, 0, 10}, {0, 0, 20}, {0, 1, 0}, 30.0f};  // looking away from the model
    const Traced t = traced_workloads(s, framed_camera(s));
    EXPECT_EQ(t.w.primary.size(), 64u * 48u);
    EXPECT_TRUE(t.w.shadow.empty());
    EXPECT_TRUE(t.w.diffuse.empty());
}

TEST(Workloads, ShadowRaysRunFromTheOffsetHitToJustShortOfTheLight) {
    const Scene s = floor_scene();
    const Camera cam = framed_camera(s);
    const Traced t = traced_workloads(s, cam);
    const Vec3 light = default_light(s, cam.view);
    const float offset = ray_offset(s);
    size_t k = 0;
    for (size_t i = 0; i < t.primary_hits.size(); ++i) {
        const Hit& h = t.primary_hits[i];
        if (!h.is_hit()) continue;
        const Ray& shadow = t.w.shadow[k++];
        EXPECT_EQ(shadow.tmin, 0.0f);
        EXPECT_LT(shadow.tmax, 1.0f);
        EXPECT_GT(shadow.tmax, 0.999f);
        EXPECT_LT(length(shadow.at(1.0f) - light), 1e-4f);  // t = 1 is the light
        // The origin is the hit point lifted by the offset along the normal facing the camera.
        const Ray& primary = t.w.primary[i];
        const Vec3 n = facing_normal(s, primary, h);
        const Vec3 lift = shadow.org - primary.at(h.t);
        EXPECT_NEAR(dot(lift, n), offset, 1e-3f * offset + 1e-5f);
    }
    EXPECT_EQ(k, t.w.shadow.size());
}

TEST(Workloads, TheOccluderCastsAShadowOnTheFloor) {
    const Scene s = floor_scene();
    const Traced t = traced_workloads(s, framed_camera(s));
    std::vector<Hit> occluded(t.w.shadow.size());
    BruteForce(s).occluded(t.w.shadow, occluded);
    size_t shadowed = 0;
    for (const Hit& h : occluded) shadowed += h.is_hit();
    EXPECT_GT(shadowed, 0u);
    EXPECT_LT(shadowed, occluded.size());
}

TEST(Workloads, DiffuseRaysLieInTheHemisphereOfTheFacingNormal) {
    const Scene s = test::random_triangles(2000, 7);
    const Traced t = traced_workloads(s, framed_camera(s, 96, 72));
    size_t k = 0;
    double mean_cos = 0;
    for (size_t i = 0; i < t.primary_hits.size(); ++i) {
        const Hit& h = t.primary_hits[i];
        if (!h.is_hit()) continue;
        const Ray& d = t.w.diffuse[k];
        EXPECT_EQ(d.org, t.w.shadow[k].org);
        ++k;
        EXPECT_NEAR(length(d.dir), 1.0f, 1e-5f);
        EXPECT_EQ(d.tmin, 0.0f);
        EXPECT_TRUE(std::isinf(d.tmax));
        const float c = dot(d.dir, facing_normal(s, t.w.primary[i], h));
        EXPECT_GT(c, 0.0f);
        mean_cos += c;
    }
    ASSERT_GT(k, 1000u);
    // A cosine-weighted direction has E[cos theta] = 2/3 (uniform would give 1/2).
    EXPECT_NEAR(mean_cos / double(k), 2.0 / 3.0, 0.02);
}

TEST(Workloads, AreBitIdenticalForAnyThreadCount) {
    const Scene s = test::random_triangles(3000, 8);
    const Camera cam = framed_camera(s, 80, 60);
    BruteForce tracer(s);
    Workloads one, two, all;
    with_threads(1, [&] { one = make_workloads(s, tracer, cam, 42); });
    with_threads(2, [&] { two = make_workloads(s, tracer, cam, 42); });
    all = make_workloads(s, tracer, cam, 42);
    for (const Workloads* w : {&two, &all}) {
        EXPECT_TRUE(bit_identical(one.primary, w->primary));
        EXPECT_TRUE(bit_identical(one.shadow, w->shadow));
        EXPECT_TRUE(bit_identical(one.diffuse, w->diffuse));
    }
}

#ifdef RAYSIFT_HAVE_EMBREE
TEST(Workloads, AreBitIdenticalForAnyThreadCountWithEmbreeAsTracer) {
    const Scene s = test::random_triangles(3000, 9);
    const Camera cam = framed_camera(s, 80, 60);
    auto tracer = build_accel("embree", s);
    Workloads one, two;
    with_threads(1, [&] { one = make_workloads(s, *tracer, cam, 3); });
    with_threads(2, [&] { two = make_workloads(s, *tracer, cam, 3); });
    EXPECT_TRUE(bit_identical(one.shadow, two.shadow));
    EXPECT_TRUE(bit_identical(one.diffuse, two.diffuse));
}
#endif

TEST(Workloads, TheSeedChangesOnlyTheDiffuseRays) {
    const Scene s = test::random_triangles(1000, 10);
    const Camera cam = framed_camera(s);
    BruteForce tracer(s);
    const Workloads a = make_workloads(s, tracer, cam, 1), b = make_workloads(s, tracer, cam, 2);
    EXPECT_TRUE(bit_identical(a.primary, b.primary));
    EXPECT_TRUE(bit_identical(a.shadow, b.shadow));
    ASSERT_EQ(a.diffuse.size(), b.diffuse.size());
    size_t same = 0;
    for (size_t i = 0; i < a.diffuse.size(); ++i) same += a.diffuse[i].dir == b.diffuse[i].dir;
    EXPECT_LT(same, a.diffuse.size() / 100 + 1);
}

TEST(Workloads, DefaultLightIsInsideTheBoundsAboveTheCentreForAViewFromInside) {
    Scene s = test::random_triangles(500, 11, -3, 7);
    const BBox b = s.bounds();
    const Vec3 inside = b.center();
    const Vec3 y_up = default_light(s, View{inside, inside + Vec3{1, 0, 0}, {0, 1, 0}, 60});
    EXPECT_TRUE(b.contains(y_up));
    EXPECT_FLOAT_EQ(y_up.x, b.center().x);
    EXPECT_FLOAT_EQ(y_up.z, b.center().z);
    EXPECT_GT(y_up.y, b.center().y + 0.4f * b.diagonal().y);
    // Dabrovic Sponza is +z up: the light follows the view's up, whatever its length.
    const Vec3 z_up = default_light(s, View{inside, inside + Vec3{1, 0, 0}, {0, 0, 2}, 60});
    EXPECT_TRUE(b.contains(z_up));
    EXPECT_FLOAT_EQ(z_up.y, b.center().y);
    EXPECT_GT(z_up.z, b.center().z + 0.4f * b.diagonal().z);
}

TEST(Workloads, DefaultLightIsAboveAModelSeenFromOutside) {
    const Scene s = test::random_triangles(500, 13, -3, 7);
    const BBox b = s.bounds();
    const View framed = default_view(s);
    ASSERT_FALSE(b.contains(framed.eye));
    const Vec3 light = default_light(s, framed);
    EXPECT_FALSE(b.contains(light));
    EXPECT_GT(light.y, b.hi.y);  // over the model, so a closed model is not in its own shadow everywhere
    EXPECT_FLOAT_EQ(light.x, b.center().x);
    EXPECT_FLOAT_EQ(light.z, b.center().z);
}

TEST(Workloads, RayOffsetScalesWithTheScene) {
    const Scene small = test::random_triangles(100, 12, -1, 1);
    Scene large = small;
    for (Vec3& p : large.positions) p *= 1000.0f;
    EXPECT_GT(ray_offset(small), 0.0f);
    EXPECT_NEAR(ray_offset(large) / ray_offset(small), 1000.0f, 10.0f);
    EXPECT_LT(ray_offset(small), 1e-3f * length(small.bounds().diagonal()));
}

TEST(Workloads, EmptySceneGivesPrimaryRaysOnly) {
    const Scene empty;
    const Traced t = traced_workloads(empty, framed_camera(empty, 8, 8));
    EXPECT_EQ(t.w.primary.size(), 64u);
    EXPECT_TRUE(t.w.shadow.empty());
    EXPECT_TRUE(t.w.diffuse.empty());
}
