// Conformance: what every structure in the registry must do, in every
// configuration the registry offers (its variants: kernels, builders,
// presets, switches), checked against the brute-force reference. A
// structure joins by registering itself (accel_registry()); nothing here
// names a structure. The default configuration runs every workload; the
// other variants run a representative subset of the random scenes and every
// other test.
//
// Each workload (a scene, its rays, and the reference's closest and any hits)
// is built once and shared by every structure. Agreement follows
// shared/spec/ray-files.md (ties at equal t are legitimate); every reported
// hit must also be real: its triangle, intersected alone, gives the same t
// inside the ray's window.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>

#include "adversarial_scenes.h"
#include "raysift/accel/accel.h"
#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/core/parallel.h"
#include "test_support.h"
#include "geometry/watertight.h"

using namespace raysift;
using namespace raysift::test;

namespace {

using Rng = std::mt19937;

float uniform(Rng& rng, float lo, float hi) {
    return std::uniform_real_distribution<float>(lo, hi)(rng);
}

struct Workload {
    std::string name;
    Scene scene;
    std::vector<Ray> rays;
    /// Rays whose answer hinges on the last bit of the triangle test (origins
    /// on surfaces, rays in face planes, windows ending at a hit): a structure
    /// that is not watertight may differ on a few of them.
    bool precision_sensitive = false;
    std::vector<Hit> closest, any;  ///< the brute-force answers
};

// ---------------------------------------------------------------- rays --

Ray random_ray_in(Rng& rng, const BBox& box) {
    Vec3 org{uniform(rng, box.lo.x, box.hi.x), uniform(rng, box.lo.y, box.hi.y), uniform(rng, box.lo.z, box.hi.z)};
    return {org, 0.0f, random_unit(rng) * std::pow(10.0f, uniform(rng, -1, 1))};  // any length of dir
}

BBox grown(const BBox& b, float factor) {
    const Vec3 c = b.center(), h = b.diagonal() * (0.5f * factor) + Vec3(1e-3f);
    return {c - h, c + h};
}

/// A mix: from anywhere around the scene in any direction, and aimed at a
/// random point of a random triangle from outside (so most of those hit).
std::vector<Ray> mixed_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    const BBox box = grown(s.bounds(), 1.5f);
    const float radius = length(box.diagonal());
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        if (i % 2 == 0 || s.empty()) {
            rays.push_back(random_ray_in(rng, box));
        } else {
            const size_t prim = std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng);
            const Vec3 target = point_on(s.triangle(prim), rng), org = box.center() + random_unit(rng) * radius;
            rays.push_back({org, 0.0f, target - org});
        }
    }
    return rays;
}

Scene boxes_scene() {
    Scene s;
    s.append(box_mesh({0, 0, 0}, {1, 1, 1}));
    s.append(box_mesh({1, 0, 0}, {2, 0.5f, 0.5f}));  // shares part of the face x = 1
    s.append(box_mesh({-2, -1, 0.25f}, {-0.5f, 0.75f, 3}));
    s.append(box_mesh({0.25f, 0.25f, 2}, {0.75f, 0.75f, 2.5f}));
    s.append(random_triangles(60, 77, -2, 3, 0.2f));
    return s;
}

/// Rays in and parallel to the faces of the boxes: origins exactly on a face
/// plane, moving within it, along the axes and obliquely, and along box edges.
std::vector<Ray> box_face_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    const float planes[] = {0, 1, 2, 0.5f, -2, -1, 0.25f, 0.75f, -0.5f, 3, 2.5f};
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const int normal_axis = int(i % 3);
        Vec3 org{uniform(rng, -3, 4), uniform(rng, -3, 4), uniform(rng, -3, 4)};
        org[normal_axis] = planes[i % std::size(planes)];
        Vec3 dir;
        switch ((i / 3) % 4) {
            case 0:
                dir[(normal_axis + 1) % 3] = (i & 1) ? 1.0f : -1.0f;
                break;  // along an axis in the plane
            case 1:
                dir[(normal_axis + 2) % 3] = (i & 1) ? 1.0f : -1.0f;
                break;
            case 2:  // oblique in the plane
                dir = random_unit(rng);
                dir[normal_axis] = (i & 1) ? 0.0f : -0.0f;
                break;
            default: {  // along a box edge line: a second coordinate on a plane too
                const int other = (normal_axis + 1) % 3;
                org[other] = planes[(i / 7) % std::size(planes)];
                dir[(normal_axis + 2) % 3] = (i & 1) ? 1.0f : -1.0f;
            }
        }
        if (length(dir) == 0) dir[(normal_axis + 1) % 3] = 1;
        rays.push_back({org, 0.0f, dir});
    }
    return rays;
}

/// Axis directions (two zero components, sometimes -0) and one zero component.
std::vector<Ray> axis_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    const BBox box = grown(s.bounds(), 1.5f);
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const int axis = int(i % 3);
        const float z = (i / 3) % 2 ? -0.0f : 0.0f;
        Vec3 dir{z, z, z};
        if ((i / 6) % 2 == 0) {
            dir[axis] = (i / 12) % 2 ? -1.0f : 1.0f;
        } else {
            dir = random_unit(rng);
            dir[axis] = z;
        }
        Ray r = random_ray_in(rng, box);
        r.dir = dir;
        if (i % 4 == 0 && !s.empty()) {  // through a point of a triangle
            const size_t prim = std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng);
            r.org = point_on(s.triangle(prim), rng) - dir * uniform(rng, 1, 5);
        }
        rays.push_back(r);
    }
    return rays;
}

/// Origins exactly at points of triangles (as float computes them), leaving
/// along the normal, against it, and in random directions.
std::vector<Ray> surface_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const size_t prim = std::uniform_int_distribution<size_t>(0, s.size() - 1)(rng);
        const Triangle t = s.triangle(prim);
        Vec3 org = (i % 5 == 4) ? t.v0 : point_on(t, rng);  // sometimes a vertex
        Vec3 dir = (i % 3 == 0) ? normalize(t.normal()) : random_unit(rng);
        if ((i / 2) % 2) dir = -dir;
        rays.push_back({org, (i % 7 == 6) ? 1e-4f : 0.0f, dir});
    }
    return rays;
}

/// Windows cut from the reference's answers: random windows, windows ending or
/// starting exactly at a hit (tmin = tmax = t), tmax = 0, negative tmin.
std::vector<Ray> window_rays(const Scene& s, size_t n, uint32_t seed) {
    Rng rng(seed);
    std::vector<Ray> base = mixed_rays(s, n, seed + 1);
    std::vector<Hit> hits(base.size());
    BruteForce(s).intersect(base, hits);
    std::vector<Ray> rays;
    for (size_t i = 0; i < base.size(); ++i) {
        Ray r = base[i];
        const float t = hits[i].is_hit() ? hits[i].t : 1.0f;
        switch (i % 7) {
            case 0:
                r.tmin = uniform(rng, 0, 2), r.tmax = r.tmin + uniform(rng, 0, 3);
                break;
            case 1:
                r.tmin = t, r.tmax = t;
                break;
            case 2:
                r.tmin = t;
                break;
            case 3:
                r.tmax = t;
                break;
            case 4:
                r.tmax = 0;
                break;
            case 5:
                r.tmin = -uniform(rng, 0, 5), r.tmax = uniform(rng, 0, 5);
                break;
            default:
                r.tmin = std::nextafter(t, INFINITY);
                break;
        }
        rays.push_back(r);
    }
    return rays;
}

/// Rays every structure must answer with a miss, mixed with ordinary ones.
std::vector<Ray> untraceable_rays(const Scene& s) {
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = INFINITY;
    std::vector<Ray> bad = {
        {{nan, 0, 0}, 0, {0, 0, 1}},    {{0, nan, 0}, 0, {1, 0, 0}},      {{0, 0, 0}, 0, {nan, 0, 1}},
        {{0, 0, 0}, 0, {0, 0, nan}},    {{0, 0, 0}, 0, {0, 0, 0}},        {{0, 0, 0}, 0, {-0.0f, 0, -0.0f}},
        {{inf, 0, 0}, 0, {-1, 0, 0}},   {{0, -inf, 0}, 0, {0, 1, 0}},     {{0, 0, 0}, 0, {inf, 0, 0}},
        {{0, 0, 0}, 0, {1, -inf, 0}},   {{0, 0, 0}, 2, {0, 0, 1}, 1},     {{0, 0, 0}, nan, {0, 0, 1}},
        {{0, 0, 0}, 0, {0, 0, 1}, nan}, {{0, 0, 0}, inf, {0, 0, 1}, inf}, {{0, 0, 0}, -inf, {0, 0, 1}, inf},
        {{0, 0, 0}, 0, {0, 0, 1}, -1}};
    std::vector<Ray> good = mixed_rays(s, 3 * bad.size(), 99);
    std::vector<Ray> rays;
    for (size_t i = 0; i < bad.size(); ++i)
        rays.insert(rays.end(), {good[3 * i], bad[i], good[3 * i + 1], good[3 * i + 2]});
    return rays;
}

/// A pinhole camera's rays: coherent, the case packet kernels are for.
std::vector<Ray> camera_rays(const Scene& s, size_t side) {
    const BBox b = s.bounds();
    const Vec3 eye = b.center() + Vec3{0.3f, 0.4f, 1.0f} * length(b.diagonal());
    const Vec3 forward = normalize(b.center() - eye);
    const Vec3 right = normalize(cross(forward, {0, 1, 0})), up = cross(right, forward);
    std::vector<Ray> rays;
    for (size_t y = 0; y < side; ++y)
        for (size_t x = 0; x < side; ++x) {
            const float px = (float(x) + 0.5f) / float(side) - 0.5f, py = (float(y) + 0.5f) / float(side) - 0.5f;
            rays.push_back({eye, 0.0f, forward + right * (0.8f * px) + up * (0.8f * py)});
        }
    return rays;
}

// ----------------------------------------------------------- workloads --

Workload make(std::string name, Scene scene, std::vector<Ray> rays, bool sensitive = false) {
    Workload w{std::move(name), std::move(scene), std::move(rays), sensitive, {}, {}};
    BruteForce reference(w.scene);
    w.closest.resize(w.rays.size()), w.any.resize(w.rays.size());
    reference.intersect(w.rays, w.closest);
    reference.occluded(w.rays, w.any);
    return w;
}

Scene clustered_scene() {
    Scene s = random_triangles(800, 81, -100, 100, 3);
    s.append(random_triangles(800, 82, -0.1f, 0.1f, 0.01f));  // a dense cluster in the middle
    s.append(random_triangles(400, 83, 40, 41, 0.2f));        // and one off to the side
    return s;
}

const std::map<std::string, std::function<Workload()>>& factories() {
    static const std::map<std::string, std::function<Workload()>> f = {
        {"random-1",
         [] { return make("random-1", random_triangles(1, 1), mixed_rays(random_triangles(1, 1), scaled(500), 2)); }},
        {"random-2",
         [] { return make("random-2", random_triangles(2, 3), mixed_rays(random_triangles(2, 3), scaled(500), 4)); }},
        {"random-17",
         [] {
             return make("random-17", random_triangles(17, 5), mixed_rays(random_triangles(17, 5), scaled(1000), 6));
         }},
        {"random-300",
         [] {
             return make("random-300", random_triangles(300, 7), mixed_rays(random_triangles(300, 7), scaled(2000), 8));
         }},
        {"random-3000",
         [] {
             auto s = random_triangles(3000, 9, -1, 1, 0.1f);
             auto r = mixed_rays(s, scaled(3000), 10);
             return make("random-3000", std::move(s), std::move(r));
         }},
        {"clustered",
         [] {
             auto s = clustered_scene();
             auto r = mixed_rays(s, scaled(2000), 12);
             return make("clustered", std::move(s), std::move(r));
         }},
        {"surface-origins",
         [] {
             auto s = random_triangles(500, 13);
             auto r = surface_rays(s, scaled(2000), 14);
             return make("surface-origins", std::move(s), std::move(r), true);
         }},
        {"axis-rays",
         [] {
             auto s = boxes_scene();
             s.append(random_triangles(600, 15));
             auto r = axis_rays(s, scaled(3000), 16);
             return make("axis-rays", std::move(s), std::move(r), true);
         }},
        {"box-faces",
         [] {
             auto s = boxes_scene();
             auto r = box_face_rays(s, scaled(3000), 17);
             return make("box-faces", std::move(s), std::move(r), true);
         }},
        {"windows",
         [] {
             auto s = random_triangles(500, 18);
             auto r = window_rays(s, scaled(2000), 19);
             return make("windows", std::move(s), std::move(r), true);
         }},
        {"one-triangle",
         [] {
             Scene s;
             s.add_triangle({-1, -1, 0.5f}, {1, -0.5f, 0}, {0, 1, -0.5f});
             auto r = mixed_rays(s, scaled(1000), 20);
             return make("one-triangle", std::move(s), std::move(r));
         }},
        {"untraceable",
         [] {
             auto s = random_triangles(100, 21);
             auto r = untraceable_rays(s);
             return make("untraceable", std::move(s), std::move(r));
         }},
        {"camera",
         [] {
             auto s = random_triangles(2000, 22, -1, 1, 0.15f);
             auto r = camera_rays(s, scaled(64));
             return make("camera", std::move(s), std::move(r));
         }},
    };
    return f;
}

/// The workload, built on first use and then shared by every structure.
const Workload& workload(const std::string& name) {
    static std::map<std::string, std::unique_ptr<Workload>> cache;
    static std::mutex mutex;
    std::lock_guard lock(mutex);
    auto& slot = cache[name];
    if (!slot) slot = std::make_unique<Workload>(factories().at(name)());
    return *slot;
}

// ---------------------------------------------------------- judgement --

const char* to_string(Query q) {
    return q == Query::closest ? "closest" : "occlusion";
}

/// Why a reported hit is not a real one, or "" when it is: its triangle,
/// intersected alone, must be hit inside the window at the same t (and, for
/// closest hits of a structure using the watertight test, the same barycentrics).
std::string hit_problem(const Scene& scene, const Ray& ray, const Hit& hit, Query query, bool check_barycentrics) {
    if (!hit.is_hit()) return "";
    if (hit.prim >= scene.size()) return "prim out of range";
    if (!(hit.t >= ray.tmin && hit.t <= ray.tmax) && query == Query::closest) return "t outside the window";
    TriangleHit again;
    if (!intersect_triangle(WatertightRay(ray), scene.triangle(hit.prim), ray.tmin, ray.tmax, again))
        return "its triangle alone is not hit in the window";
    if (query == Query::any) return "";  // the occluder's t and barycentrics may be any
    if (std::fabs(again.t - hit.t) > 1e-4f * std::max(1.0f, std::fabs(hit.t)))
        return "its triangle alone is hit at t = " + std::to_string(again.t);
    if (check_barycentrics && (std::fabs(again.u - hit.u) > 1e-3f || std::fabs(again.v - hit.v) > 1e-3f))
        return "barycentrics differ from its triangle's (" + std::to_string(again.u) + ", " + std::to_string(again.v) +
               ")";
    return "";
}

/// The recorded shortfall of the structures that are not watertight (today
/// embree, every preset of it, with its own float triangle test): the least
/// share of rays each must agree with brute force on, per workload, closest
/// hits and occlusion, single rays and packets. Each bound sits a little
/// below the lowest share measured (docs/testing.md), so that a regression
/// in the backend's wrapper fails. Watertight structures must agree on all.
const std::map<std::string, double>& not_watertight_minimum() {
    // Measured with Embree 3.13.5, lowest of the three presets (docs/testing.md).
    static const std::map<std::string, double> minimum = {
        {"random-1", 0.995},        // 100 %
        {"random-2", 0.995},        // 99.8 %: one hit at a t the watertight test does not reproduce
        {"random-17", 0.995},       // 99.9 %: the same
        {"random-300", 0.995},      // 100 %
        {"random-3000", 0.995},     // 100 %
        {"clustered", 0.99},        // 99.8 %; 99.4 % on the sanitizer build's quarter sample
        {"surface-origins", 0.75},  // 77.1 %, 76.4 % at half the rays: origins on surfaces re-hit their own triangle or
                                    // not by a rounding of t
        {"axis-rays", 0.995},       // 99.9 %
        {"box-faces", 0.965},       // 97.0 %
        {"windows", 0.79},          // 81.3 %, 79.8 % on the sanitizer build's quarter sample: windows ending at a hit
        {"one-triangle", 0.995},    // 100 %
        {"untraceable", 0.995},     // 100 %
        {"camera", 0.995},          // 100 %
    };
    return minimum;
}

/// The share of rays a structure must agree on.
double required_fraction(const AccelInfo& info, const Workload& w) {
    if (info.watertight) return 1.0;
    const auto it = not_watertight_minimum().find(w.name);
    if (it == not_watertight_minimum().end()) ADD_FAILURE() << "no recorded agreement bound for workload " << w.name;
    return it == not_watertight_minimum().end() ? 1.0 : it->second;
}

/// Compares a structure's answers with the reference's, and checks every hit is real.
void expect_agreement(const RegistryVariant& accel, const Workload& w, Query query, std::span<const Hit> got,
                      const std::string& how) {
    const AccelInfo& info = *accel.info;
    const auto& ref = query == Query::closest ? w.closest : w.any;
    ASSERT_EQ(got.size(), ref.size());
    const Agreement a = compare_hits(ref, got, query);
    std::string examples;
    size_t fake = 0, shown = 0;
    // A reference backend may not know its occluder (Embree's rtcOccluded does
    // not say), so only raysift's own structures must name a real one.
    const bool check_occluder = query == Query::closest || !info.reference;
    for (size_t i = 0; i < got.size(); ++i) {
        const std::string problem =
            check_occluder ? hit_problem(w.scene, w.rays[i], got[i], query, info.watertight) : "";
        const bool agree = hits_agree(ref[i], got[i], query);
        if (!problem.empty()) ++fake;
        if ((!agree || !problem.empty()) && shown++ < 5)
            examples += "\n  ray " + std::to_string(i) + ": " + describe(w.rays[i]) +
                        "\n    brute-force: " + describe(ref[i]) + "\n    " + accel.label() + ": " + describe(got[i]) +
                        (problem.empty() ? "" : " -- not a real hit: " + problem);
    }
    const double need = required_fraction(info, w);
    const std::string where = w.name + " (" + to_string(query) + ", " + how + ")";
    if (!info.watertight)
        std::cout << "[ measured ] " << accel.label() << " on " << where << ": agrees on " << a.fraction() * 100
                  << " % of " << a.rays << " rays, "
                  << 100 - 100 * double(fake) / double(std::max<size_t>(1, got.size()))
                  << " % of them reproduced by the watertight test (bound " << need * 100 << " %)\n";
    EXPECT_GE(a.fraction(), need) << accel.label() << " agrees with brute-force on " << a.agree << " of " << a.rays
                                  << " rays of " << where << ": " << a.only_a_hits << " missed, " << a.only_b_hits
                                  << " extra hits, " << a.t_differs << " nearer/farther" << examples;
    EXPECT_LE(double(fake), (1 - need) * double(got.size()))
        << accel.label() << " reports " << fake << " hits that are not real on " << where << examples;
}

/// The first ray whose two answers differ in any bit, or -1.
long first_difference(std::span<const Hit> a, std::span<const Hit> b) {
    if (a.size() != b.size()) return 0;
    for (size_t i = 0; i < a.size(); ++i)
        if (std::memcmp(&a[i], &b[i], sizeof(Hit)) != 0) return long(i);
    return -1;
}

const char* mode_name(TraceMode mode) {
    return mode == TraceMode::packet    ? "packet"
           : mode == TraceMode::frustum ? "frustum"
           : mode == TraceMode::stream  ? "stream"
                                        : "single";
}

std::vector<Hit> trace(const Accel& accel, Query q, std::span<const Ray> rays, TraceMode mode = TraceMode::single,
                       std::span<TraversalCounters> counters = {}) {
    std::vector<Hit> hits(rays.size());
    accel.trace(q, rays, hits, counters, mode);
    return hits;
}

// -------------------------------------------------------------- suite --

class Conformance : public ::testing::TestWithParam<RegistryVariant> {
protected:
    const AccelInfo& info() const { return *GetParam().info; }
    const AccelCapabilities& capabilities() const { return GetParam().variant->capabilities; }
    std::unique_ptr<Accel> build(const Scene& scene) const { return GetParam().build(scene); }

    /// Whether this entry builds the brute force the workloads were answered
    /// with: comparing it with itself proves nothing.
    bool is_the_reference() const {
        const auto accel = build(Scene{});
        return dynamic_cast<const BruteForce*>(accel.get()) != nullptr;
    }

    /// A coherent mode against single rays and the reference, closest and any hits.
    void expect_mode_gives_single_ray_hits(TraceMode mode) const {
        for (const char* name : {"camera", "random-3000", "box-faces"}) {
            const Workload& w = workload(name);
            const auto accel = build(w.scene);
            for (Query q : {Query::closest, Query::any}) {
                const auto single = trace(*accel, q, w.rays, TraceMode::single);
                const auto coherent = trace(*accel, q, w.rays, mode);
                const Agreement a = compare_hits(single, coherent, q);
                EXPECT_GE(a.fraction(), required_fraction(info(), w))
                    << name << " " << to_string(q) << ": " << mode_name(mode) << " and single differ on "
                    << a.rays - a.agree << " rays";
                expect_agreement(GetParam(), w, q, coherent, mode_name(mode));
            }
        }
    }

    /// Builds on the workload's scene and checks closest and any hits against the reference.
    void expect_workload(const std::string& name, TraceMode mode = TraceMode::single) const {
        const Workload& w = workload(name);
        SCOPED_TRACE("workload " + name);
        const auto accel = build(w.scene);
        for (Query q : {Query::closest, Query::any})
            expect_agreement(GetParam(), w, q, trace(*accel, q, w.rays, mode), mode_name(mode));
    }
};

#define SKIP_FOR_THE_REFERENCE() \
    if (is_the_reference()) GTEST_SKIP() << "brute-force answered the workloads: it would be compared with itself"

#define REQUIRE_FRUSTUM()                                                                          \
    if (!capabilities().has_frustum)                                                               \
    GTEST_SKIP() << GetParam().label() << " has no frustum kernel, so frustum mode runs its packets " \
                 << "(PacketModeGivesTheSingleRayHits) or single rays"

#define REQUIRE_STREAM()                                                                     \
    if (!capabilities().has_stream)                                                          \
    GTEST_SKIP() << GetParam().label() << " has no stream kernel, so stream mode runs its frustum " \
                 << "or packet kernel, or single rays"

#define REQUIRE_PACKETS()                                                                                  \
    if (!capabilities().has_packets)                                                                       \
    GTEST_SKIP() << GetParam().label() << " has no packet kernel in this build, so packet mode would run " \
                 << "the single rays again"

TEST_P(Conformance, RandomScenesAgreeWithBruteForce) {
    SKIP_FOR_THE_REFERENCE();
    // The default configuration meets every size; the others a tiny, a deep and a clustered tree.
    const std::vector<const char*> all = {"random-1",   "random-2",    "random-17",
                                          "random-300", "random-3000", "clustered"};
    const std::vector<const char*> some = {"random-17", "random-3000", "clustered"};
    for (const char* w : GetParam().is_default() ? all : some) expect_workload(w);
}

TEST_P(Conformance, RaysStartingOnSurfacesAgree) {
    SKIP_FOR_THE_REFERENCE();
    expect_workload("surface-origins");
}

TEST_P(Conformance, AxisAlignedAndOneZeroComponentRaysAgree) {
    SKIP_FOR_THE_REFERENCE();
    expect_workload("axis-rays");
}

TEST_P(Conformance, RaysParallelToAndInBoxFacesAgree) {
    SKIP_FOR_THE_REFERENCE();
    expect_workload("box-faces");
}

TEST_P(Conformance, WindowsAreHonouredInclusively) {
    SKIP_FOR_THE_REFERENCE();
    expect_workload("windows");
    // tmin = tmax = t of a hit must still find a hit there.
    const Workload& w = workload("windows");
    const auto accel = build(w.scene);
    const auto hits = trace(*accel, Query::closest, w.rays);
    size_t exact_windows = 0;
    for (size_t i = 1; i < w.rays.size(); i += 7)
        if (w.closest[i].is_hit()) {
            ++exact_windows;
            EXPECT_TRUE(hits[i].is_hit() || !info().watertight) << "tmin = tmax at a hit: " << describe(w.rays[i]);
        }
    EXPECT_GT(exact_windows, 10u);
}

TEST_P(Conformance, EmptySceneMissesEverything) {
    const Scene empty;
    const auto accel = build(empty);
    const auto rays = mixed_rays(random_triangles(10, 1), 300, 30);
    std::vector<TraversalCounters> counters(rays.size());
    for (Query q : {Query::closest, Query::any})
        for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::frustum}) {
            for (const Hit& h : trace(*accel, q, rays, mode)) ASSERT_FALSE(h.is_hit());
            for (const Hit& h : trace(*accel, q, rays, mode, counters)) ASSERT_FALSE(h.is_hit());
        }
    EXPECT_TRUE(trace(*accel, Query::closest, {}).empty());
}

TEST_P(Conformance, OneTriangleSceneAgrees) {
    SKIP_FOR_THE_REFERENCE();
    expect_workload("one-triangle");
}

TEST_P(Conformance, UntraceableRaysMissInEveryMode) {
    const Workload& w = workload("untraceable");
    const auto accel = build(w.scene);
    const bool compare = !is_the_reference();
    std::vector<TraversalCounters> counters(w.rays.size());
    for (Query q : {Query::closest, Query::any})
        for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::frustum}) {
            if (compare) {
                expect_agreement(GetParam(), w, q, trace(*accel, q, w.rays, mode), "plain");
                expect_agreement(GetParam(), w, q, trace(*accel, q, w.rays, mode, counters), "counted");
            }
            const auto hits = trace(*accel, q, w.rays, mode);
            for (size_t i = 1; i < w.rays.size(); i += 4) {
                ASSERT_FALSE(is_traceable(w.rays[i]));
                EXPECT_FALSE(hits[i].is_hit()) << describe(w.rays[i]) << " gave " << describe(hits[i]);
                EXPECT_EQ(hits[i].t, INFINITY);
            }
        }
}

TEST_P(Conformance, HitsAreIdenticalForOneAndTwoThreads) {
    for (const char* name : {"random-3000", "clustered"}) {
        const Workload& w = workload(name);
        std::vector<Hit> by_threads[2][2];  // [build threads][trace threads]
        for (unsigned bt : {1u, 2u}) {
            std::unique_ptr<Accel> accel;
            with_threads(bt, [&] { accel = build(w.scene); });
            for (unsigned tt : {1u, 2u})
                with_threads(tt, [&] { by_threads[bt - 1][tt - 1] = trace(*accel, Query::closest, w.rays); });
        }
        for (int b = 0; b < 2; ++b)
            for (int t = 0; t < 2; ++t) {
                const long i = first_difference(by_threads[0][0], by_threads[b][t]);
                EXPECT_EQ(i, -1) << name << ": built with " << b + 1 << " and traced with " << t + 1
                                 << " threads differs from 1 and 1 at ray " << i << ": "
                                 << (i >= 0 ? describe(w.rays[i]) + ": " + describe(by_threads[0][0][i]) + " vs " +
                                                  describe(by_threads[b][t][i])
                                            : "");
            }
        if (!is_the_reference()) expect_agreement(GetParam(), w, Query::closest, by_threads[1][1], "two threads");
    }
}

TEST_P(Conformance, CountersPathGivesTheFastPathsHits) {
    const Workload& w = workload("random-300");
    const auto accel = build(w.scene);
    std::vector<TraversalCounters> counters(w.rays.size());
    for (Query q : {Query::closest, Query::any})
        for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::frustum}) {
            const auto fast = trace(*accel, q, w.rays, mode);
            const auto counted = trace(*accel, q, w.rays, mode, counters);
            const std::string how = std::string(to_string(q)) + ", " + mode_name(mode);
            if (q == Query::any && mode != TraceMode::single &&
                (capabilities().has_packets || capabilities().has_frustum)) {
                // Counted packet and frustum modes finish rays with the single-ray
                // kernel, and an occlusion query may name any occluder: the two
                // must occlude the same rays.
                const Agreement a = compare_hits(fast, counted, q);
                EXPECT_EQ(a.agree, a.rays) << how << ": the counted path occludes other rays";
            } else {
                const long i = first_difference(fast, counted);
                EXPECT_EQ(i, -1) << how << ": the counted path differs at ray " << i << ": "
                                 << (i >= 0 ? describe(w.rays[i]) + ": " + describe(fast[i]) + " vs counted " +
                                                  describe(counted[i])
                                            : "");
            }
            if (!capabilities().counts_traversal) continue;
            uint64_t total = 0;
            for (size_t r = 0; r < counters.size(); ++r) {
                total += counters[r].total();
                if (counted[r].is_hit()) {
                    ASSERT_GE(counters[r].triangles, 1u) << "a hit without a triangle test: " << describe(w.rays[r]);
                }
            }
            EXPECT_GT(total, 0u);
        }
}

TEST_P(Conformance, PacketModeGivesTheSingleRayHits) {
    REQUIRE_PACKETS();
    expect_mode_gives_single_ray_hits(TraceMode::packet);
}

TEST_P(Conformance, FrustumModeGivesTheSingleRayHits) {
    REQUIRE_FRUSTUM();
    expect_mode_gives_single_ray_hits(TraceMode::frustum);
}

TEST_P(Conformance, StreamModeGivesTheSingleRayHits) {
    REQUIRE_STREAM();
    expect_mode_gives_single_ray_hits(TraceMode::stream);
}

TEST_P(Conformance, BatchesOfAnySizeGiveTheSameHits) {
    SKIP_FOR_THE_REFERENCE();
    const Workload& w = workload("random-3000");
    const auto accel = build(w.scene);
    const auto whole = trace(*accel, Query::closest, w.rays);
    const std::span<const Ray> rays(w.rays);
    for (size_t size : {size_t(1), size_t(7), Accel::kChunk - 1, Accel::kChunk, Accel::kChunk + 1, size_t(1000),
                        6 * Accel::kChunk + 17}) {
        const size_t offset = std::min<size_t>(3, rays.size() - std::min(rays.size(), size));
        const size_t n = std::min(size, rays.size() - offset);
        for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::frustum, TraceMode::stream}) {
            const auto part = trace(*accel, Query::closest, rays.subspan(offset, n), mode);
            if (mode == TraceMode::single) {
                const long i = first_difference(part, std::span<const Hit>(whole).subspan(offset, n));
                EXPECT_EQ(i, -1) << "a batch of " << n << " differs from the whole batch at its ray " << i;
            } else {
                const Agreement a = compare_hits(std::span<const Hit>(whole).subspan(offset, n), part, Query::closest);
                EXPECT_EQ(a.agree, a.rays) << mode_name(mode) << " batch of " << n;
            }
        }
    }
}

INSTANTIATE_TEST_SUITE_P(Registry, Conformance, ::testing::ValuesIn(test::registry_variants()),
                         test::variant_param_name);

// The suite's own premises.
TEST(ConformanceWorkloads, ProbeGeometryAndEdgeCases) {
    for (const auto& [name, make_it] : factories()) {
        const Workload& w = workload(name);
        size_t hits = 0;
        for (const Hit& h : w.closest) hits += h.is_hit();
        EXPECT_GT(hits, w.rays.size() / 10) << name << " hits too little to test anything";
        for (size_t i = 0; i < w.rays.size(); ++i)
            ASSERT_EQ(w.any[i].is_hit(), w.closest[i].is_hit()) << name << " ray " << i;
    }
}

TEST(ConformanceWorkloads, EveryWorkloadHasARecordedBoundForStructuresThatAreNotWatertight) {
    for (const auto& [name, make_it] : factories()) {
        ASSERT_TRUE(not_watertight_minimum().contains(name)) << name;
        const double bound = not_watertight_minimum().at(name);
        EXPECT_GT(bound, 0.0) << name;
        EXPECT_LE(bound, 1.0) << name;
    }
    EXPECT_EQ(not_watertight_minimum().size(), factories().size()) << "a bound for a workload that does not exist";
}

TEST(ConformanceWorkloads, RegistryHasTheReference) {
    const AccelInfo& bf = find_accel("brute-force");
    EXPECT_TRUE(bf.reference);
    EXPECT_TRUE(bf.watertight);
}

}  // namespace
