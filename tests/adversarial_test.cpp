// Adversarial conformance: every structure in the registry, in every
// configuration it offers (its variants), against the exact reference
// (tests/exact_reference.h) on the scenes of adversarial_scenes.h. A
// structure whose AccelInfo says it is watertight must agree on every ray
// (agreement as shared/spec/ray-files.md defines it); one that is not
// (embree) must agree on at least its recorded share of each case.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include "adversarial_scenes.h"
#include "exact_reference.h"
#include "raysift/accel/accel.h"
#include "raysift/accel/agreement.h"
#include "test_support.h"
#include "geometry/watertight.h"

using namespace raysift;
using namespace raysift::test;

namespace {

struct PreparedCase {
    AdversarialCase c;
    std::vector<Hit> exact;
};

/// FNV-1a over bytes, continuing from `h`.
uint64_t fnv1a(const void* data, size_t n, uint64_t h) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 0x100000001b3ull;
    return h;
}

/// What the exact answers depend on: every case's triangles and rays, and
/// the reference's code (this test binary, by its modification time).
uint64_t cases_hash(const std::vector<AdversarialCase>& cases) {
    uint64_t h = 0xcbf29ce484222325ull;
    std::error_code ec;
    const auto built = std::filesystem::last_write_time("/proc/self/exe", ec).time_since_epoch().count();
    h = fnv1a(&built, sizeof built, h);
    for (const auto& c : cases) {
        h = fnv1a(c.scene.positions.data(), c.scene.positions.size() * sizeof(Vec3), h);
        h = fnv1a(c.scene.indices.data(), c.scene.indices.size() * sizeof(c.scene.indices[0]), h);
        h = fnv1a(c.rays.data(), c.rays.size() * sizeof(Ray), h);
    }
    return h;
}

/// The exact answers of every case. They take seconds to compute and ctest
/// runs every structure's tests in a process of its own, so the first
/// process of a build leaves them in a file named by the hash of the cases
/// and the binary (written whole, then renamed) and the others read it.
std::vector<std::vector<Hit>> exact_answers(const std::vector<AdversarialCase>& cases) {
    size_t total = 0;
    for (const auto& c : cases) total += c.rays.size();
    char name[64];
    std::snprintf(name, sizeof name, "raysift-adversarial-exact-%016llx.bin", (unsigned long long)cases_hash(cases));
    const std::filesystem::path cache = std::filesystem::temp_directory_path() / name;
    std::vector<Hit> all(total);
    std::ifstream in(cache, std::ios::binary);
    const bool cached = in && in.read(reinterpret_cast<char*>(all.data()), std::streamsize(total * sizeof(Hit))) &&
                        in.peek() == std::ifstream::traits_type::eof();
    std::vector<std::vector<Hit>> out;
    size_t at = 0;
    for (const auto& c : cases) {
        out.push_back(cached ? std::vector<Hit>(all.begin() + ptrdiff_t(at), all.begin() + ptrdiff_t(at + c.rays.size()))
                             : exact_trace(c.scene, c.rays));
        at += c.rays.size();
    }
    if (!cached) {
        const std::filesystem::path partial = cache.string() + "." + std::to_string(::getpid());
        {
            std::ofstream file(partial, std::ios::binary);
            for (const auto& hits : out) file.write(reinterpret_cast<const char*>(hits.data()), std::streamsize(hits.size() * sizeof(Hit)));
        }
        std::error_code ec;
        std::filesystem::rename(partial, cache, ec);
        if (ec) std::filesystem::remove(partial, ec);
    }
    return out;
}

/// The cases and their exact answers, computed once for every structure.
const std::vector<PreparedCase>& prepared_cases() {
    static const std::vector<PreparedCase> cases = [] {
        std::vector<AdversarialCase> all = adversarial_cases();
        std::vector<std::vector<Hit>> exact = exact_answers(all);
        std::vector<PreparedCase> out;
        for (size_t i = 0; i < all.size(); ++i) out.push_back({std::move(all[i]), std::move(exact[i])});
        return out;
    }();
    return cases;
}

/// A ray whose exact answer stays the same (by the agreement rule) when its
/// origin moves across the ray by up to a few times float resolution. A float
/// tracer may answer an ill-posed ray (one grazing an open edge, or a sliver
/// seen edge-on) either way. Moves shrink from 2^-20 of the hit distance by
/// halves, so that thin geometry is not jumped over.
bool well_posed(const Scene& scene, const Ray& ray, const Hit& exact, const Hit& got) {
    float dist = 0;
    for (const Hit* h : {&exact, &got})
        if (h->is_hit())
            dist = std::max(dist, h->t * std::max({std::fabs(ray.dir.x), std::fabs(ray.dir.y), std::fabs(ray.dir.z)}));
    const int major = max_abs_axis(ray.dir), a1 = (major + 1) % 3, a2 = (major + 2) % 3;
    const float steps[8][2] = {{1, 0},       {-1, 0},       {0, 1},        {0, -1},
                               {0.7f, 0.7f}, {-0.7f, 0.7f}, {0.7f, -0.7f}, {-0.7f, -0.7f}};
    for (int k = 0; k < 10; ++k) {
        const float delta = std::ldexp(dist, -20 - k);
        for (const auto& step : steps) {
            Ray moved = ray;
            for (int i = 0; i < 2; ++i) {
                float& c = moved.org[i == 0 ? a1 : a2];
                const float target = c + step[i] * delta;
                if (step[i] != 0) c = target != c ? target : std::nextafter(c, step[i] * INFINITY);
            }
            if (!hits_agree(exact_closest_hit(scene, moved), exact, Query::closest)) return false;
        }
    }
    return true;
}

struct Verdict {
    size_t failures = 0, excused = 0, agree = 0;
    std::string first_failures;
};

/// Judges one batch of answers against the exact reference.
Verdict judge(const PreparedCase& pc, std::span<const Hit> got, Query query, const std::string& accel) {
    Verdict v;
    for (size_t i = 0; i < got.size(); ++i) {
        const Hit& exact = pc.exact[i];
        if (hits_agree(exact, got[i], query)) {
            ++v.agree;
            continue;
        }
        // Past a hundred disagreements the verdict is clear: skip the costly well-posedness probe.
        const bool probe = !pc.c.float_exact[i] && v.failures + v.excused < 100;
        if (probe && !well_posed(pc.c.scene, pc.c.rays[i], exact, got[i])) {
            ++v.excused;
            continue;
        }
        if (++v.failures <= 5)
            v.first_failures += "\n  ray " + std::to_string(i) + ": " + describe(pc.c.rays[i]) +
                                "\n    exact reference: " + describe(exact) + "\n    " + accel + ": " +
                                describe(got[i]);
    }
    return v;
}

/// The recorded shortfall of the structures that are not watertight (today
/// embree, every preset of it): the least share of a case's rays each must
/// agree with the exact reference on, closest hits and occlusion, single rays
/// and packets. Each bound sits a little below the lowest share measured
/// (docs/testing.md), so that a regression in the backend's wrapper fails.
const std::map<std::string, double>& not_watertight_minimum() {
    // Measured with Embree 3.13.5, lowest of the three presets (docs/testing.md).
    static const std::map<std::string, double> minimum = {
        {"far-from-origin", 0.992},          // 99.5 %
        {"closed-meshes-on-axes", 0.95},     // 95.5 % (packets at low), 96.8 % single
        {"coplanar-on-split-planes", 0.96},  // 96.4 %
        {"slivers", 0.998},                  // 100 %
        {"size-decades", 0.998},             // 100 %
        {"fans", 0.65},                      // 67.3 % (low), 68.0 % at medium; 66.9 % on a quarter sample
        {"power-of-two-grid", 0.97},         // 97.6 %
        {"degenerate", 0.99},                // 99.7 % (low)
        {"collinear-3000", 0.998},           // 100 %: Embree never hits a zero-area triangle either
        {"lane-stress", 0.97},               // 98.3 %
        {"pow2-stacked-quads", 0.94},        // 95.3 %
        {"far-sphere-poles", 0.985},         // 99.5 %
    };
    return minimum;
}

class Adversarial : public ::testing::TestWithParam<RegistryVariant> {};

/// Checks one batch of answers: every well-posed ray for a watertight structure, the recorded share otherwise.
void expect_verdict(const AccelInfo& info, const std::string& label, const PreparedCase& pc, const Verdict& v,
                    const std::string& what) {
    const size_t rays = pc.c.rays.size();
    if (info.watertight) {
        EXPECT_EQ(v.failures, 0u) << label << " disagrees with the exact reference on " << v.failures << " of " << rays
                                  << " rays (" << what << "):" << v.first_failures;
        // Ill-posed rays are excused, but they must stay rare or the excuse hides a defect.
        EXPECT_LE(v.excused, std::max<size_t>(3, rays / 1000)) << what;
        return;
    }
    const auto bound = not_watertight_minimum().find(pc.c.name);
    ASSERT_NE(bound, not_watertight_minimum().end()) << "no recorded agreement bound for case " << pc.c.name;
    const double fraction = double(v.agree) / double(rays);
    std::cout << "[ measured ] " << label << " " << what << ": agrees on " << fraction * 100 << " % of " << rays
              << " rays (bound " << bound->second * 100 << " %, " << v.failures << " well-posed misses)\n";
    ::testing::Test::RecordProperty(label + "." + what, std::to_string(fraction));
    EXPECT_GE(fraction, bound->second) << label << " " << what << ": " << v.failures << " well-posed misses"
                                       << v.first_failures;
}

TEST_P(Adversarial, AgreesWithExactReferenceOnEveryRay) {
    const AccelInfo& info = *GetParam().info;
    const std::string label = GetParam().label();
    for (const auto& pc : prepared_cases()) {
        SCOPED_TRACE(pc.c.name + ": " + pc.c.what);
        auto accel = GetParam().build(pc.c.scene);
        std::vector<Hit> hits(pc.c.rays.size());
        for (Query query : {Query::closest, Query::any})
            for (TraceMode mode : {TraceMode::single, TraceMode::packet, TraceMode::frustum, TraceMode::stream}) {
                if (mode == TraceMode::packet && !GetParam().variant->capabilities.has_packets) continue;
                if (mode == TraceMode::frustum && !GetParam().variant->capabilities.has_frustum) continue;
                if (mode == TraceMode::stream && !GetParam().variant->capabilities.has_stream) continue;
                accel->trace(query, pc.c.rays, hits, {}, mode);
                const std::string what = pc.c.name + (query == Query::closest ? " closest" : " occlusion") +
                                         (mode == TraceMode::packet    ? " packet"
                                          : mode == TraceMode::frustum ? " frustum"
                                          : mode == TraceMode::stream  ? " stream"
                                                                       : "");
                expect_verdict(info, label, pc, judge(pc, hits, query, label), what);
            }
    }
}

INSTANTIATE_TEST_SUITE_P(Registry, Adversarial, ::testing::ValuesIn(test::registry_variants()),
                         test::variant_param_name);

TEST(AdversarialScenes, EveryCaseHasARecordedBoundForStructuresThatAreNotWatertight) {
    for (const auto& pc : prepared_cases()) {
        ASSERT_TRUE(not_watertight_minimum().contains(pc.c.name)) << pc.c.name;
        EXPECT_GT(not_watertight_minimum().at(pc.c.name), 0.0) << pc.c.name;
        EXPECT_LE(not_watertight_minimum().at(pc.c.name), 1.0) << pc.c.name;
    }
}

// The cases themselves: they must probe geometry, not empty space.
TEST(AdversarialScenes, EveryCaseHasRaysThatHit) {
    for (const auto& pc : prepared_cases()) {
        ASSERT_EQ(pc.c.rays.size(), pc.c.float_exact.size()) << pc.c.name;
        ASSERT_FALSE(pc.c.scene.empty()) << pc.c.name;
        size_t hits = 0;
        for (const Hit& h : pc.exact) hits += h.is_hit();
        if (pc.c.expect_no_hits) {
            EXPECT_EQ(hits, 0u) << pc.c.name << ": the exact reference hits a zero-area triangle";
            continue;
        }
        EXPECT_GT(double(hits), 0.3 * double(pc.c.rays.size())) << pc.c.name << " has too few hitting rays";
    }
}

TEST(AdversarialScenes, FarCaseLiesFarFromTheOrigin) {
    for (const auto& pc : prepared_cases())
        if (pc.c.name == "far-from-origin") {
            const BBox b = pc.c.scene.bounds();
            EXPECT_GT(std::min({std::fabs(b.lo.x), std::fabs(b.lo.y), std::fabs(b.lo.z)}), 4e4f);
            return;
        }
    FAIL() << "no far-from-origin case";
}

TEST(AdversarialScenes, SizeDecadesSpanSevenDecades) {
    for (const auto& pc : prepared_cases())
        if (pc.c.name == "size-decades") {
            float lo = INFINITY, hi = 0;
            for (size_t i = 0; i < pc.c.scene.size(); ++i) {
                const float e = length(pc.c.scene.triangle(i).bbox().diagonal());
                lo = std::min(lo, e), hi = std::max(hi, e);
            }
            EXPECT_LT(lo, 1e-3f);
            EXPECT_GT(hi, 1e2f);
            return;
        }
    FAIL() << "no size-decades case";
}

// The exact reference itself.
TEST(ExactReference, RayThroughSharedEdgeTouchesBothNeighbours) {
    const Triangle a{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, b{{1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    const Ray r{{0.5f, 0.5f, -1}, 0, {0, 0, 1}};
    EXPECT_EQ(exact_intersect(r, a).contact, Contact::boundary);
    EXPECT_EQ(exact_intersect(r, b).contact, Contact::boundary);
    EXPECT_DOUBLE_EQ(exact_intersect(r, a).t, 1.0);
    const Ray off{{0.5f, std::nextafter(0.5f, 0.0f), -1}, 0, {0, 0, 1}};
    EXPECT_EQ(exact_intersect(off, a).contact, Contact::interior);
    EXPECT_EQ(exact_intersect(off, b).contact, Contact::miss);
}

TEST(ExactReference, RayThroughFanVertexTouchesEveryFanTriangle) {
    const Scene ico = icosphere(2, {0.1f, 0.2f, 0.3f}, 1);
    for (uint32_t vertex = 0; vertex < 12; ++vertex) {
        const Ray r = axis_ray_through(ico.positions[vertex], 2, false, 5);
        size_t fan = 0, touched = 0;
        for (size_t f = 0; f < ico.size(); ++f) {
            const auto& idx = ico.indices[f];
            const bool in_fan = idx[0] == vertex || idx[1] == vertex || idx[2] == vertex;
            const Contact c = exact_intersect(r, ico.triangle(f)).contact;
            fan += in_fan;
            if (in_fan && c != Contact::miss) ++touched;
            if (in_fan) {
                EXPECT_NE(c, Contact::interior);
            }
        }
        EXPECT_EQ(fan, 5u);  // the icosahedron's own vertices have five neighbours
        EXPECT_GE(touched, 1u);
    }
}

TEST(ExactReference, DegenerateTrianglesAndRaysInThePlaneNeverHit) {
    const Ray r{{0.25f, 0.25f, -1}, 0, {0, 0, 1}};
    EXPECT_EQ(exact_intersect(r, {{0, 0, 0}, {1, 1, 0}, {2, 2, 0}}).contact, Contact::miss);
    EXPECT_EQ(exact_intersect(r, {{0.25f, 0.25f, 0}, {0.25f, 0.25f, 0}, {0.25f, 0.25f, 0}}).contact, Contact::miss);
    EXPECT_EQ(exact_intersect({{-1, 0.25f, 0}, 0, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}).contact,
              Contact::miss);
}

TEST(ExactReference, MatchesTheFloatTestAwayFromEdges) {
    const Scene s = random_triangles(200, 5);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(-1, 1);
    size_t compared = 0;
    for (int i = 0; i < 2000; ++i) {
        const Vec3 org{u(rng) * 3, u(rng) * 3, u(rng) * 3};
        const Ray r{org, 0, point_on(s.triangle(size_t(i) % s.size()), rng) - org};
        for (size_t p = 0; p < s.size(); ++p) {
            TriangleHit fh;
            const bool fhit = intersect_triangle(WatertightRay(r), s.triangle(p), 0, INFINITY, fh);
            const ExactTriangleHit e = exact_intersect(r, s.triangle(p));
            const bool ehit = e.contact != Contact::miss && e.t >= 0;
            const bool clear = ehit && std::min({e.u, e.v, 1 - e.u - e.v}) > 1e-4;
            if (clear) {
                ++compared;
                ASSERT_TRUE(fhit) << describe(r) << " prim " << p;
                EXPECT_NEAR(fh.t, e.t, 1e-5 * std::max(1.0, std::fabs(e.t)));
                EXPECT_NEAR(fh.u, e.u, 2e-3);  // float barycentrics of random, sometimes grazing, hits
                EXPECT_NEAR(fh.v, e.v, 2e-3);
            }
        }
    }
    EXPECT_GT(compared, 1000u);
}

}  // namespace
