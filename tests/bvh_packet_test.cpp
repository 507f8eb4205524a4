// Packet traversal of the wide BVHs (bvh4, bvh8): a packet's hits are those
// of single-ray traversal (the same t bit for bit, the same triangle unless
// two are hit at exactly that t) and of brute force, on camera rays, on
// packets mixing direction signs, with untraceable lanes, with rays in slab
// planes, for shadow rays, and for any thread count; with full and with
// quantised nodes.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"
#include "single_ray_agreement.h"
#include "test_support.h"

using namespace raysift;

namespace {

const char* const kWideBvhs[] = {"bvh4", "bvh8"};
const char* const kNodeLayouts[] = {"full", "quantised"};

AccelConfig with_nodes(const char* layout) {
    AccelConfig c;
    c.params["nodes"] = layout;
    return c;
}

std::vector<Hit> trace(const Accel& accel, Query q, std::span<const Ray> rays, TraceMode mode) {
    return test::trace_in_mode(accel, q, rays, mode);
}

/// Closest hits as single rays' (test::expect_single_ray_hits), exact ties rare.
void expect_same_closest(const Scene& s, std::span<const Ray> rays, std::span<const Hit> single,
                         std::span<const Hit> packet, const std::string& where) {
    const size_t ties = test::expect_single_ray_hits(s, Query::closest, rays, single, packet, where);
    EXPECT_LE(ties, rays.size() / 100 + 1) << where << ": exact ties should be rare";
}

void expect_same_occlusion(const Scene& s, std::span<const Ray> rays, std::span<const Hit> single,
                           std::span<const Hit> packet, const std::string& where) {
    test::expect_single_ray_hits(s, Query::any, rays, single, packet, where);
}

std::vector<Hit> brute_force(const Scene& s, Query q, std::span<const Ray> rays) {
    BruteForce reference(s);
    std::vector<Hit> expected(rays.size());
    reference.trace(q, rays, expected);
    return expected;
}

void expect_agreement(std::span<const Hit> expected, std::span<const Hit> packet, Query q, const std::string& where) {
    const Agreement a = compare_hits(expected, packet, q);
    EXPECT_EQ(a.agree, a.rays) << where << ": " << a.only_a_hits << " lost, " << a.only_b_hits << " extra, "
                               << a.t_differs << " nearer/farther";
}

/// Packet against single rays and brute force, closest and any hit, for both wide BVHs.
void expect_packets_match(const Scene& s, std::span<const Ray> rays, const std::string& what) {
    const auto closest = brute_force(s, Query::closest, rays), any = brute_force(s, Query::any, rays);
    for (const char* name : kWideBvhs)
        for (const char* layout : kNodeLayouts) {
            const auto accel = build_accel(name, s, with_nodes(layout));
            ASSERT_TRUE(accel->has_packets()) << name;
            const std::string where = std::string(name) + " nodes=" + layout + " " + what;
            const auto single = trace(*accel, Query::closest, rays, TraceMode::single);
            const auto packet = trace(*accel, Query::closest, rays, TraceMode::packet);
            expect_same_closest(s, rays, single, packet, where);
            expect_agreement(closest, packet, Query::closest, where);
            const auto single_any = trace(*accel, Query::any, rays, TraceMode::single);
            const auto packet_any = trace(*accel, Query::any, rays, TraceMode::packet);
            expect_same_occlusion(s, rays, single_any, packet_any, where + " any");
            expect_agreement(any, packet_any, Query::any, where + " any");
        }
}

int side(int n) {
    return std::max(8, int(std::sqrt(double(test::scaled(size_t(n) * size_t(n))))));
}

/// Row-major primary rays from the scene's own view (or one framed from outside), as `raysift bench` makes them.
std::vector<Ray> camera_rays_of(const Scene& s, int n) {
    return primary_rays(Camera{default_view(s), side(n), side(n) * 3 / 4});
}

/// Whether the kernel level the registry runs (docs/isa.md) has the packet kernel.
bool packets_compiled() {
    return find_accel("bvh8").capabilities.has_packets;
}

#define REQUIRE_PACKETS() \
    if (!packets_compiled()) GTEST_SKIP() << "this build has no packet kernel (no AVX2)"

}  // namespace

TEST(BvhPacket, HasPacketsExactlyWhenTheKernelIsCompiled) {
    const Scene s = test::random_triangles(100, 1);
    for (const char* name : kWideBvhs) {
        EXPECT_EQ(build_accel(name, s)->has_packets(), packets_compiled()) << name;
        AccelConfig scalar;
        scalar.params["kernel"] = "scalar";
        EXPECT_FALSE(build_accel(name, s, scalar)->has_packets()) << name << " kernel=scalar";
    }
}

TEST(BvhPacket, CameraRaysOnRandomTrianglesMatchSingleRays) {
    REQUIRE_PACKETS();
    const Scene s = test::random_triangles(test::scaled(3000), 7);
    expect_packets_match(s, camera_rays_of(s, 96), "random");
}

TEST(BvhPacket, CameraRaysOnTeapotStadiumMatchSingleRays) {
    REQUIRE_PACKETS();
    const Scene s = load_scene("builtin:teapot-stadium");
    expect_packets_match(s, camera_rays_of(s, 128), "teapot-stadium");
}

TEST(BvhPacket, CameraRaysOnCornellBoxMatchSingleRays) {
    REQUIRE_PACKETS();
    const Scene s = load_scene("builtin:cornell");
    expect_packets_match(s, camera_rays_of(s, 96), "cornell");
}

TEST(BvhPacket, PacketsMixingDirectionSignsMatchSingleRays) {
    REQUIRE_PACKETS();
    const Scene s = test::random_triangles(test::scaled(2000), 11);
    std::vector<Ray> rays = camera_rays_of(s, 64);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> d(-1, 1);
    for (size_t i = 0; i < rays.size(); i += 5) {  // every fifth lane goes anywhere
        rays[i].org = s.bounds().center();
        rays[i].dir = {d(rng), d(rng), d(rng)};
    }
    expect_packets_match(s, rays, "mixed signs");
}

TEST(BvhPacket, UntraceableLanesMissAndLeaveTheOthersExact) {
    REQUIRE_PACKETS();
    const Scene s = test::random_triangles(test::scaled(2000), 13);
    std::vector<Ray> rays = camera_rays_of(s, 64);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<size_t> bad;
    for (size_t i = 3; i < rays.size(); i += 7) {
        switch (bad.size() % 5) {
            case 0:
                rays[i].dir = {0, 0, 0};
                break;
            case 1:
                rays[i].org.x = nan;
                break;
            case 2:
                rays[i].tmin = 2, rays[i].tmax = 1;
                break;
            case 3:
                rays[i].tmax = nan;
                break;
            case 4:
                rays[i].dir.y = INFINITY;
                break;
        }
        bad.push_back(i);
    }
    for (size_t i = 0; i < 16 && i < rays.size(); ++i) rays[i].dir = {0, 0, 0};  // one packet with no lane at all
    expect_packets_match(s, rays, "untraceable lanes");
    const auto accel = build_accel("bvh8", s);
    for (Query q : {Query::closest, Query::any}) {
        const auto packet = trace(*accel, q, rays, TraceMode::packet);
        for (size_t i : bad) EXPECT_FALSE(packet[i].is_hit()) << "ray " << i;
        for (size_t i = 0; i < 16 && i < rays.size(); ++i) EXPECT_FALSE(packet[i].is_hit()) << "ray " << i;
    }
}

TEST(BvhPacket, AxisAlignedRaysInSlabPlanesMatchSingleRays) {
    REQUIRE_PACKETS();
    // Rays along -z with zero x and y components (1/dir = +-inf), their
    // origins on the triangles' vertex coordinates, so many lie exactly in
    // the planes of the boxes; and rays with one negative-zero component.
    const Scene s = test::random_triangles(test::scaled(1500), 17, -1, 1, 0.2f);
    std::vector<Ray> rays;
    for (size_t i = 0; i < s.size() && rays.size() < test::scaled(4096); ++i) {
        const Triangle t = s.triangle(i);
        for (const Vec3& v : {t.v0, t.v1, t.v2}) {
            rays.push_back({{v.x, v.y, 5.0f}, 0.0f, {0.0f, 0.0f, -1.0f}});
            rays.push_back({{v.x, 5.0f, v.z}, 0.0f, {-0.0f, -1.0f, 0.0f}});
        }
    }
    expect_packets_match(s, rays, "slab planes");
}

TEST(BvhPacket, ShadowRaysAgreeOnOcclusion) {
    REQUIRE_PACKETS();
    const Scene s = load_scene("builtin:teapot-stadium");
    const std::vector<Ray> primary = camera_rays_of(s, 96);
    const auto accel = build_accel("bvh8", s);
    const auto hits = trace(*accel, Query::closest, primary, TraceMode::single);
    expect_packets_match(s, test::shadow_rays_to_point_light(s, primary, hits), "shadow");
}

TEST(BvhPacket, SameHitsForOneAndTwoThreads) {
    REQUIRE_PACKETS();
    const Scene s = load_scene("builtin:teapot-stadium");
    const std::vector<Ray> rays = camera_rays_of(s, 96);
    for (const char* name : kWideBvhs)
        for (const char* layout : kNodeLayouts) {
            const auto accel = build_accel(name, s, with_nodes(layout));
            std::vector<Hit> by_threads[2];
            for (unsigned t : {1u, 2u})
                with_threads(t, [&] { by_threads[t - 1] = trace(*accel, Query::closest, rays, TraceMode::packet); });
            ASSERT_EQ(by_threads[0].size(), by_threads[1].size());
            EXPECT_EQ(std::memcmp(by_threads[0].data(), by_threads[1].data(), rays.size() * sizeof(Hit)), 0)
                << name << " nodes=" << layout;
        }
}

TEST(BvhPacket, PartialPacketsAtTheEndOfABatch) {
    REQUIRE_PACKETS();
    const Scene s = test::random_triangles(test::scaled(1000), 19);
    const std::vector<Ray> all = camera_rays_of(s, 32);
    for (size_t n : {size_t(1), size_t(5), size_t(17), size_t(255), size_t(257)}) {
        const std::span<const Ray> rays(all.data(), std::min(n, all.size()));
        expect_packets_match(s, rays, "batch of " + std::to_string(rays.size()));
    }
}

TEST(BvhPacket, CrytekSponzaCameraRaysMatchSingleRays) {
    RAYSIFT_REQUIRE_SHARED_SCENE(path, "crytek-sponza/crytek-sponza.obj");
    REQUIRE_PACKETS();
    const Scene s = load_scene(path);
    const std::vector<Ray> rays = camera_rays_of(s, 64);
    for (const char* name : kWideBvhs)
        for (const char* layout : kNodeLayouts) {
            const auto accel = build_accel(name, s, with_nodes(layout));
            const auto single = trace(*accel, Query::closest, rays, TraceMode::single);
            const auto packet = trace(*accel, Query::closest, rays, TraceMode::packet);
            expect_same_closest(s, rays, single, packet, std::string(name) + " nodes=" + layout + " crytek-sponza");
        }
}
