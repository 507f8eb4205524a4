// The watertight ray/triangle test (geometry/triangle.h, after Woop, Benthin
// and Wald 2013) as a specification: closed meshes never leak and never
// count a crossing twice, degenerate triangles and rays in a triangle's plane
// never hit, barycentrics reproduce the hit point, windows are inclusive.
#include "geometry/watertight.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>

#include "adversarial_scenes.h"
#include "raysift/accel/brute_force.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::test;

namespace {

struct RayHit {
    float t;
    uint32_t prim;
};

/// Every hit of the ray in [tmin, tmax] over all triangles, nearest first.
std::vector<RayHit> all_hits(const Scene& s, const Ray& r) {
    std::vector<RayHit> hits;
    const WatertightRay wr(r);
    TriangleHit h;
    for (size_t i = 0; i < s.size(); ++i)
        if (intersect_triangle(wr, s.triangle(i), r.tmin, r.tmax, h)) hits.push_back({h.t, uint32_t(i)});
    std::sort(hits.begin(), hits.end(), [](const RayHit& a, const RayHit& b) { return a.t < b.t; });
    return hits;
}

/// Hits grouped into crossings of the surface: hits at the same t (a shared
/// edge or vertex hit by each of its triangles) are one crossing.
std::vector<std::vector<RayHit>> crossings(const std::vector<RayHit>& hits) {
    std::vector<std::vector<RayHit>> out;
    for (const RayHit& h : hits) {
        if (out.empty() || h.t - out.back().front().t > 1e-5f * std::max(1.0f, std::fabs(h.t))) out.emplace_back();
        out.back().push_back(h);
    }
    return out;
}

std::string describe(const Ray& r) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "ray org (%.9g, %.9g, %.9g) dir (%.9g, %.9g, %.9g) window [%.9g, %.9g]", r.org.x,
                  r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax);
    return buf;
}

std::string describe(const std::vector<RayHit>& hits) {
    std::string s = std::to_string(hits.size()) + " hits:";
    for (const auto& h : hits) s += " prim " + std::to_string(h.prim) + " t=" + std::to_string(h.t);
    return s;
}

/// Two unit vectors perpendicular to d and to each other.
std::pair<Vec3, Vec3> basis(const Vec3& d) {
    const Vec3 n = normalize(d);
    const Vec3 a = std::fabs(n.x) < 0.9f ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    const Vec3 e1 = normalize(cross(n, a));
    return {e1, cross(n, e1)};
}

bool hit(const Ray& r, const Triangle& t, TriangleHit* out = nullptr) {
    TriangleHit h;
    const bool ok = intersect_triangle(WatertightRay(r), t, r.tmin, r.tmax, h);
    if (ok && out) *out = h;
    return ok;
}

const Triangle kUnit{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};

TEST(Triangle, CentreHitGivesDistanceAndBarycentrics) {
    TriangleHit h;
    ASSERT_TRUE(hit({{0.25f, 0.25f, -1}, 0, {0, 0, 1}, 10}, kUnit, &h));
    EXPECT_FLOAT_EQ(h.t, 1.0f);
    EXPECT_FLOAT_EQ(h.u, 0.25f);
    EXPECT_FLOAT_EQ(h.v, 0.25f);
}

TEST(Triangle, BothSidesAreHitWhateverTheSignOfTheMajorAxis) {
    for (float s : {1.0f, -1.0f}) {
        TriangleHit h;
        ASSERT_TRUE(hit({{0.25f, 0.5f, -s}, 0, {0, 0, s}}, kUnit, &h)) << s;
        EXPECT_FLOAT_EQ(h.t, 1.0f);
        EXPECT_FLOAT_EQ(h.u, 0.25f);
        EXPECT_FLOAT_EQ(h.v, 0.5f);
    }
}

// A dense grid of rays through the interior of closed icospheres: every ray
// crosses the surface exactly twice. A gap between neighbours shows as one
// hit, a crossing counted by two triangles as three.
TEST(Triangle, GridRaysThroughClosedIcosphereHitExactlyTwice) {
    const Vec3 centre{0.1f, -0.2f, 0.3f};
    const Vec3 dirs[] = {{0, 0, 1}, {1, 0, 0}, {0.3f, 0.5f, 1}, {-1, 0.7f, -0.2f}};
    for (int sub : {0, 1, 2, 3, 4}) {
        const float radius = 1.5f;
        const Scene ico = icosphere(sub, centre, radius);
        const size_t n = scaled(sub == 4 ? 24 : 48);
        size_t inside = 0, outside = 0;
        for (const Vec3& d : dirs) {
            const auto [e1, e2] = basis(d);
            for (size_t i = 0; i < n; ++i)
                for (size_t j = 0; j < n; ++j) {
                    // An irrational offset keeps the grid off the coordinate planes the mesh is symmetric in.
                    const float x = radius * (-1.05f + 2.1f * (float(i) + 0.5f + 0.1234567f) / float(n));
                    const float y = radius * (-1.05f + 2.1f * (float(j) + 0.5f + 0.3141592f) / float(n));
                    const Ray r{centre + e1 * x + e2 * y - d * (3 * radius), 0, d};
                    const float rho2 = (x * x + y * y) / (radius * radius);
                    const auto hits = all_hits(ico, r);
                    if (rho2 < 0.7f * 0.7f) {  // inside the inscribed sphere of every subdivision level
                        ++inside;
                        ASSERT_EQ(hits.size(), 2u)
                            << "subdivision " << sub << ": " << describe(r) << ": " << describe(hits);
                        EXPECT_LT(hits[0].t, hits[1].t);
                    } else if (rho2 > 1.0001f) {
                        ++outside;
                        ASSERT_TRUE(hits.empty()) << describe(r) << ": " << describe(hits);
                    }
                }
        }
        EXPECT_GT(inside, n * n);  // about 1.4 n^2 of the 4 n^2 rays pass inside
        EXPECT_GT(outside, 0u);
    }
}

/// The triangles of the mesh that have every one of `vertices` as a vertex.
std::set<uint32_t> triangles_with(const Scene& mesh, std::initializer_list<uint32_t> vertices) {
    std::set<uint32_t> out;
    for (size_t f = 0; f < mesh.size(); ++f) {
        const auto& idx = mesh.indices[f];
        if (std::all_of(vertices.begin(), vertices.end(),
                        [&](uint32_t v) { return idx[0] == v || idx[1] == v || idx[2] == v; }))
            out.insert(uint32_t(f));
    }
    return out;
}

/// Checks a ray aimed through `point` (a vertex or edge midpoint of the closed
/// mesh): it crosses the surface twice, and where it crosses at `point` only
/// the triangles around that feature (`allowed`) are hit.
void expect_crossing_at_feature(const Scene& mesh, const Ray& r, const Vec3& point, const std::set<uint32_t>& allowed) {
    const auto hits = all_hits(mesh, r);
    const auto xs = crossings(hits);
    ASSERT_EQ(xs.size(), 2u) << describe(r) << ": " << describe(hits);
    const float t_point = length(point - r.org) / length(r.dir);
    const auto& at = std::fabs(xs[0].front().t - t_point) < std::fabs(xs[1].front().t - t_point) ? xs[0] : xs[1];
    EXPECT_NEAR(at.front().t, t_point, 1e-4f * std::max(1.0f, t_point)) << describe(r);
    for (const RayHit& h : at)
        EXPECT_TRUE(allowed.count(h.prim))
            << describe(r) << ": prim " << h.prim << " is not around the feature aimed at; " << describe(hits);
    EXPECT_LE(at.size(), allowed.size()) << describe(r);
}

// Rays aimed exactly at every vertex and every edge midpoint, along the axes
// (exact in float) and obliquely: never lost, never hit by a stranger.
TEST(Triangle, RaysThroughSharedVerticesAndEdgesAreNeverLost) {
    const Vec3 centre{-0.3f, 0.4f, 0.2f};
    for (int sub : {1, 2, 3}) {
        const Scene ico = icosphere(sub, centre, 1.0f);
        std::mt19937 rng(sub);
        std::uniform_real_distribution<float> jitter(-0.5f, 0.5f);
        auto check_point = [&](const Vec3& p, const std::set<uint32_t>& allowed) {
            const Vec3 out = normalize(p - centre);
            for (int axis = 0; axis < 3; ++axis) {
                if (std::fabs(out[axis]) < 0.3f) continue;  // grazing: the crossing count is not two
                expect_crossing_at_feature(ico, axis_ray_through(p, axis, out[axis] < 0, 4), p, allowed);
            }
            const Vec3 side = normalize(out + Vec3{jitter(rng), jitter(rng), jitter(rng)} * 0.6f);
            expect_crossing_at_feature(ico, Ray{p + side * 3, 0, p - (p + side * 3)}, p, allowed);
        };
        const size_t stride = std::max<size_t>(1, size_t(1 / test_scale()));
        for (uint32_t v = 0; v < ico.positions.size(); v += uint32_t(stride))
            check_point(ico.positions[v], triangles_with(ico, {v}));
        const auto edges = mesh_edges(ico);
        for (size_t e = 0; e < edges.size(); e += stride) {
            const auto [a, b] = edges[e];
            check_point((ico.positions[a] + ico.positions[b]) * 0.5f, triangles_with(ico, {a, b}));
        }
        if (HasFatalFailure()) return;
    }
}

TEST(Triangle, RaysFromInsideAClosedMeshAlwaysHitOnce) {
    const Vec3 centre{2, -1, 0.5f};
    const Scene ico = icosphere(3, centre, 2);
    std::mt19937 rng(7);
    std::normal_distribution<float> n(0, 1);
    std::uniform_real_distribution<float> u(0, 1);
    for (size_t i = 0; i < scaled(3000); ++i) {
        const Vec3 dir{n(rng), n(rng), n(rng)};
        const Vec3 offset = normalize(Vec3{n(rng), n(rng), n(rng)}) * (1.2f * std::cbrt(u(rng)));
        const Ray r{centre + offset, 0, dir * (0.1f + 10 * u(rng))};
        const auto hits = all_hits(ico, r);
        ASSERT_EQ(crossings(hits).size(), 1u) << describe(r) << ": " << describe(hits);
    }
}

TEST(Triangle, DegenerateTrianglesNeverHit) {
    // Power-of-two coordinates, so the points are exactly collinear in float too.
    const Vec3 p{0.25f, 0.125f, 0.0625f}, q{1.25f, 0.625f, 0.5625f};
    const Triangle degenerate[] = {
        {p, q, p + (q - p) * 0.5f},        // collinear
        {p, q, p + (q - p) * 2.0f},        // collinear, third point beyond
        {p, p, q},                         // repeated vertex
        {p, q, q},                         // repeated vertex
        {p, p, p},                         // a point
        {{0, 0, 0}, {1, 0, 0}, {3, 0, 0}}  // collinear along an axis
    };
    std::mt19937 rng(3);
    std::normal_distribution<float> n(0, 1);
    for (const Triangle& t : degenerate) {
        const Vec3 targets[] = {t.v0, t.v1, t.v2, (t.v0 + t.v1) * 0.5f, t.centroid()};
        for (const Vec3& target : targets)
            for (int k = 0; k < 50; ++k) {
                const Vec3 org = target + Vec3{n(rng), n(rng), n(rng)} * 2;
                EXPECT_FALSE(hit({org, 0, target - org}, t)) << describe({org, 0, target - org});
            }
        for (int axis = 0; axis < 3; ++axis) EXPECT_FALSE(hit(axis_ray_through(t.v0, axis, false, 1), t));
    }
}

TEST(Triangle, BarycentricsReproduceTheHitPoint) {
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-1, 1);
    size_t hits = 0;
    for (int i = 0; i < 20000; ++i) {
        const Triangle t{{u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}, {u(rng), u(rng), u(rng)}};
        const Vec3 org{u(rng) * 3, u(rng) * 3, u(rng) * 3};
        const Ray r{org, 0, point_on(t, rng) - org + Vec3{u(rng), u(rng), u(rng)} * 0.01f};
        TriangleHit h;
        if (!hit(r, t, &h)) continue;
        ++hits;
        EXPECT_GE(h.u, 0.0f);
        EXPECT_GE(h.v, 0.0f);
        EXPECT_LE(h.u + h.v, 1.0f + 1e-6f);
        const Vec3 on_triangle = t.v0 * (1 - h.u - h.v) + t.v1 * h.u + t.v2 * h.v;
        EXPECT_LT(length(on_triangle - r.at(h.t)), 1e-5f * (1 + length(r.org))) << describe(r);
    }
    EXPECT_GT(hits, 10000u);
}

TEST(Triangle, WindowBoundsAreInclusive) {
    std::mt19937 rng(10);
    std::uniform_real_distribution<float> u(0.05f, 0.45f);
    for (int i = 0; i < 200; ++i) {
        Ray r{{u(rng), u(rng), -1 - u(rng)}, 0, {u(rng) - 0.25f, u(rng) - 0.25f, 1 + u(rng)}};
        TriangleHit h;
        if (!hit(r, kUnit, &h)) continue;
        const float t = h.t;
        r.tmin = t, r.tmax = INFINITY;
        EXPECT_TRUE(hit(r, kUnit)) << "tmin = t";
        r.tmin = 0, r.tmax = t;
        EXPECT_TRUE(hit(r, kUnit)) << "tmax = t";
        r.tmin = t, r.tmax = t;
        EXPECT_TRUE(hit(r, kUnit)) << "tmin = tmax = t";
        r.tmin = std::nextafter(t, INFINITY), r.tmax = INFINITY;
        EXPECT_FALSE(hit(r, kUnit)) << "tmin just past t";
        r.tmin = 0, r.tmax = std::nextafter(t, 0.0f);
        EXPECT_FALSE(hit(r, kUnit)) << "tmax just before t";
    }
}

TEST(Triangle, RayInTheTrianglesPlaneMisses) {
    // In z = 0, through the interior, along and across the edges.
    for (const Vec3& dir : {Vec3{1, 0, 0}, Vec3{0, 1, 0}, Vec3{1, 1, 0}, Vec3{-1, 0.3f, 0}, Vec3{0.2f, -1, 0}}) {
        EXPECT_FALSE(hit({Vec3{0.25f, 0.25f, 0} - dir * 3, 0, dir}, kUnit));
        EXPECT_FALSE(hit({Vec3{0.0f, 0.0f, 0} - dir * 3, 0, dir}, kUnit));
    }
    // In the diagonal plane x = y, whatever axis the shear picks.
    const Triangle diagonal{{0, 0, 0}, {1, 1, 0}, {0.5f, 0.5f, 1}};
    for (const Vec3& dir : {Vec3{1, 1, 0.5f}, Vec3{1, 1, 3}, Vec3{-2, -2, 1}, Vec3{0, 0, 1}})
        EXPECT_FALSE(hit({Vec3{0.5f, 0.5f, 0.25f} - dir * 2, 0, dir}, diagonal));
    // Just off the plane it does hit.
    EXPECT_TRUE(hit({{0.25f, 0.25f, 1}, 0, {1e-3f, 0, -1}}, kUnit));
}

// Far from the ray origin a product of three coordinates leaves the float
// range (from about 1e12): t is taken from the barycentrics, which stay in
// [0, 1], times the vertices' distances, so a triangle is hit as far away
// as products of two coordinates stay finite. Scaling a closed mesh and the
// ray origins by 2^k scales every float operation of the test exactly, so
// the same triangles must be hit at exactly 2^k times the distance, by the
// scalar test and by brute force's lane kernel alike.
TEST(Triangle, FarTrianglesAreHitAsNearOnes) {
    const Scene near = icosphere(2, {0.1f, -0.2f, 0.3f}, 1.5f);
    const Vec3 dirs[] = {{0, 0, 1}, {0.3f, 0.5f, 1}, {-1, 0.7f, -0.2f}};
    std::vector<Ray> rays;
    for (const Vec3& d : dirs)
        for (int i = 0; i < 24; ++i)
            for (int j = 0; j < 24; ++j) {
                const auto [e1, e2] = basis(d);
                const float x = -1.6f + 3.2f * (float(i) + 0.37f) / 24.0f,
                            y = -1.6f + 3.2f * (float(j) + 0.61f) / 24.0f;
                rays.push_back({e1 * x + e2 * y - d * 4.5f, 0, d});
            }
    const BruteForce near_bf(near);
    std::vector<Hit> want(rays.size());
    near_bf.intersect(rays, want);
    size_t hits = 0;
    for (const Hit& h : want) hits += h.is_hit();
    ASSERT_GT(hits, rays.size() / 4);
    for (int k : {30, 44, 52, 60}) {
        const float scale = std::ldexp(1.0f, k);
        Scene far = near;
        for (Vec3& p : far.positions) p = p * scale;
        std::vector<Ray> far_rays = rays;
        for (Ray& r : far_rays) r.org = r.org * scale;
        const BruteForce far_bf(far);
        std::vector<Hit> got(rays.size());
        far_bf.intersect(far_rays, got);
        for (size_t i = 0; i < rays.size(); ++i) {
            ASSERT_EQ(got[i].prim, want[i].prim) << "2^" << k << ": " << describe(far_rays[i]);
            const auto scalar = all_hits(far, far_rays[i]);
            ASSERT_EQ(scalar.empty() ? kInvalidPrim : scalar[0].prim, want[i].prim) << "2^" << k;
            if (!want[i].is_hit()) continue;
            EXPECT_EQ(got[i].t, want[i].t * scale) << "2^" << k << ": " << describe(far_rays[i]);
            EXPECT_EQ(got[i].u, want[i].u) << "2^" << k;
        }
    }
}

TEST(Triangle, UntraceableRaysAreRecognisedAndMissInBruteForce) {
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = INFINITY;
    const Ray bad[] = {{{nan, 0, 0}, 0, {0, 0, 1}},
                       {{0.2f, 0.2f, -1}, 0, {nan, 0, 1}},
                       {{0.2f, 0.2f, -1}, 0, {0, 0, 0}},
                       {{inf, 0, 0}, 0, {0, 0, 1}},
                       {{0.2f, 0.2f, -1}, 0, {0, inf, 1}},
                       {{0.2f, 0.2f, -1}, 2, {0, 0, 1}, 1},
                       {{0.2f, 0.2f, -1}, nan, {0, 0, 1}},
                       {{0.2f, 0.2f, -1}, 0, {0, 0, 1}, nan},
                       {{0.2f, 0.2f, -1}, inf, {0, 0, 1}, inf},
                       {{0.2f, 0.2f, -1}, -inf, {0, 0, 1}}};
    Scene s;
    s.add_triangle(kUnit.v0, kUnit.v1, kUnit.v2);
    BruteForce bf(s);
    for (const Ray& r : bad) {
        EXPECT_FALSE(is_traceable(r)) << describe(r);
        Hit h;
        bf.intersect({&r, 1}, {&h, 1});
        EXPECT_FALSE(h.is_hit()) << describe(r);
    }
    EXPECT_TRUE(is_traceable({{0.2f, 0.2f, -1}, 0, {0, 0, 1}, inf}));
    EXPECT_TRUE(is_traceable({{0.2f, 0.2f, -1}, -5, {0, 0, 1e-30f}, 0}));
    EXPECT_TRUE(is_traceable({{0.2f, 0.2f, -1}, 1, {0, 0, 1}, 1}));
}

}  // namespace
