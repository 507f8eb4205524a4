// Frustum traversal (TraceMode::frustum) of the wide BVHs and the kd-trees:
// its hits are those of single-ray traversal (the same t bit for bit, the
// same triangle unless two are hit at exactly that t) on coherent tiles,
// incoherent rays, tiles mixing octants, rays with zero direction
// components, shadow rays from different origins, partial chunks, closest
// and any hit, for one and two threads; the frustum never culls a node one
// outlying ray of a tile needs; the kd-tree's entry point (Reshetov et al.
// 2005) lies above every leaf a ray of its group visits; counted frustum
// traversal reports per-ray figures.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "accel/frustum_groups.h"
#include "accel/kdtree/frustum.h"
#include "accel/kdtree/kdtree.h"
#include "adversarial_scenes.h"
#include "geometry/watertight.h"
#include "single_ray_agreement.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"
#include "test_support.h"

using namespace raysift;

namespace {

/// The structures with a frustum kernel that the tests cover.
const char* const kFrustumAccels[] = {"bvh4", "bvh8", "kdtree-sah", "kdtree-median"};

using test::exact_hit;

std::vector<Hit> trace(const Accel& accel, Query q, std::span<const Ray> rays, TraceMode mode) {
    return test::trace_in_mode(accel, q, rays, mode);
}

/// Hits as single rays' (test::expect_single_ray_hits).
void expect_same_hits(const Scene& s, Query q, std::span<const Ray> rays, std::span<const Hit> single,
                      std::span<const Hit> frustum, const std::string& where) {
    test::expect_single_ray_hits(s, q, rays, single, frustum, where);
}

/// Frustum against single rays, closest and any hit, for every structure with a frustum kernel.
void expect_frustum_matches(const Scene& s, std::span<const Ray> rays, const std::string& what) {
    for (const char* name : kFrustumAccels) {
        const auto accel = build_accel(name, s);
        ASSERT_TRUE(accel->has_frustum()) << name;
        for (Query q : {Query::closest, Query::any}) {
            const std::string where = std::string(name) + " " + what + (q == Query::any ? " any" : "");
            expect_same_hits(s, q, rays, trace(*accel, q, rays, TraceMode::single),
                             trace(*accel, q, rays, TraceMode::frustum), where);
        }
    }
}

int side(int n) {
    return std::max(16, int(std::sqrt(double(test::scaled(size_t(n) * size_t(n))))));
}

Camera camera_of(const Scene& s, int n) {
    return Camera{default_view(s), side(n), side(n) * 3 / 4};
}

/// Primary rays in 16x16 tiles, a chunk each, as `raysift bench --ray-order tiles` makes them.
std::vector<Ray> tiled_rays(const Scene& s, int n) {
    return primary_rays(camera_of(s, n), RayOrder::tiles);
}

/// Shadow rays from the closest single-ray hits towards one point light above the scene.
std::vector<Ray> shadow_rays(const Scene& s, std::span<const Ray> primary) {
    const auto accel = build_accel("bvh8", s);
    return test::shadow_rays_to_point_light(s, primary, trace(*accel, Query::closest, primary, TraceMode::single));
}

}  // namespace

TEST(Frustum, CapabilitiesSayWhichStructuresHaveTheKernel) {
    const Scene s = test::random_triangles(100, 1);
    for (const auto& v : test::registry_variants()) {
        if (v.info->name == "embree" || v.variant->capabilities.motion) continue;
        EXPECT_EQ(v.build(s)->has_frustum(), v.variant->capabilities.has_frustum) << v.label();
    }
    for (const char* name : kFrustumAccels) EXPECT_TRUE(find_accel(name).capabilities.has_frustum) << name;
    AccelConfig scalar;
    scalar.params["kernel"] = "scalar";
    EXPECT_FALSE(build_accel("bvh8", s, scalar)->has_frustum());
}

TEST(Frustum, StructuresWithoutTheKernelRunTheirPacketsOrSingleRays) {
    const Scene s = test::random_triangles(test::scaled(1000), 2);
    const std::vector<Ray> rays = tiled_rays(s, 48);
    for (const char* name : {"bvh2", "grid"}) {
        const auto accel = build_accel(name, s);
        ASSERT_FALSE(accel->has_frustum()) << name;
        for (TraceMode mode : {TraceMode::frustum, TraceMode::stream})
            expect_same_hits(s, Query::closest, rays, trace(*accel, Query::closest, rays, TraceMode::single),
                             trace(*accel, Query::closest, rays, mode), name);
    }
}

TEST(Frustum, CoherentTilesOnTeapotStadiumMatchSingleRays) {
    const Scene s = load_scene("builtin:teapot-stadium");
    expect_frustum_matches(s, tiled_rays(s, 128), "teapot-stadium tiles");
}

TEST(Frustum, CoherentTilesInsideTheCornellBoxMatchSingleRays) {
    const Scene s = load_scene("builtin:cornell");
    expect_frustum_matches(s, tiled_rays(s, 96), "cornell tiles");
}

TEST(Frustum, RowMajorStripsMatchSingleRays) {
    const Scene s = test::random_triangles(test::scaled(3000), 7);
    expect_frustum_matches(s, primary_rays(camera_of(s, 96)), "random rows");
}

TEST(Frustum, IncoherentRandomRaysMatchSingleRays) {
    const Scene s = test::random_triangles(test::scaled(3000), 5);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-1.5f, 1.5f);
    std::vector<Ray> rays;
    for (size_t i = 0; i < test::scaled(3000); ++i)
        rays.push_back({{u(rng), u(rng), u(rng)}, 0.0f, test::random_unit(rng)});
    expect_frustum_matches(s, rays, "random rays");
}

TEST(Frustum, TilesMixingOctantsMatchSingleRays) {
    const Scene s = test::random_triangles(test::scaled(2000), 11);
    std::vector<Ray> rays = tiled_rays(s, 64);
    std::mt19937 rng(3);
    for (size_t i = 0; i < rays.size(); i += 5) {  // every fifth ray goes anywhere from the centre
        rays[i].org = s.bounds().center();
        rays[i].dir = test::random_unit(rng);
    }
    expect_frustum_matches(s, rays, "mixed octants");
}

TEST(Frustum, RaysWithZeroDirectionComponentsMatchSingleRays) {
    // Axis-aligned rays (1/dir = +-inf on two axes) with origins on the
    // triangles' vertex coordinates, so many lie in box and split planes;
    // -0 components; and a tile mixing them with ordinary rays of one octant.
    const Scene s = test::random_triangles(test::scaled(1500), 17, -1, 1, 0.2f);
    std::vector<Ray> rays;
    for (size_t i = 0; i < s.size() && rays.size() < test::scaled(4096); ++i) {
        const Triangle t = s.triangle(i);
        for (const Vec3& v : {t.v0, t.v1, t.v2}) {
            rays.push_back({{v.x, v.y, 5.0f}, 0.0f, {0.0f, 0.0f, -1.0f}});
            rays.push_back({{v.x, 5.0f, v.z}, 0.0f, {-0.0f, -1.0f, 0.0f}});
            rays.push_back({{v.x, 5.0f, 5.0f}, 0.0f, {0.25f, -1.0f, -1.0f}});
            rays.push_back({{v.x, v.y, 5.0f}, 0.0f, {0.0f, 0.125f, -1.0f}});
        }
    }
    expect_frustum_matches(s, rays, "zero components");
}

TEST(Frustum, CoherentGroupsAcrossTheWatertightAxisMatchSingleRays) {
    // Tiles of 256 rays within a few degrees of a diagonal (|dir.x| = |dir.z|,
    // or |dir.x| = |dir.y| = |dir.z|): one octant and one coherent group, but
    // the watertight test's axis permutation differs between its rays, so the
    // group's leaf batches hold only some of them. Dense small triangles put
    // many rays of several lane packets into the same leaves.
    const Scene s = test::random_triangles(test::scaled(4000), 23, -1, 1, 0.1f);
    std::vector<Ray> rays;
    for (const Vec3 axis : {Vec3{1, 0.2f, 1}, Vec3{-1, 1, -1}, Vec3{0.3f, -1, 1}})
        for (int tile = 0; tile < 4; ++tile)
            for (int i = 0; i < 16; ++i)
                for (int j = 0; j < 16; ++j) {
                    const Vec3 d = axis + Vec3{(i - 7.5f) * 0.004f, (j - 7.5f) * 0.004f, (i - j) * 0.002f};
                    rays.push_back({axis * -3.0f + Vec3{0.1f * tile, -0.1f * tile, 0.05f * tile}, 0.0f, d});
                }
    expect_frustum_matches(s, rays, "diagonal groups");
}

TEST(Frustum, ShadowRaysFromSurfacePointsToOneLightMatchSingleRays) {
    const Scene s = load_scene("builtin:teapot-stadium");
    expect_frustum_matches(s, shadow_rays(s, tiled_rays(s, 96)), "shadow rays");
}

TEST(Frustum, OctantSortAgreesWithIsTraceableOnEveryKindOfFloat) {
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    const float values[] = {0.0f, -0.0f, 1.0f, -2.5f, 1e-40f, -1e-40f, std::numeric_limits<float>::max(),
                            -std::numeric_limits<float>::max(), inf, -inf, nan};
    std::mt19937 rng(29);
    std::uniform_int_distribution<int> pick(0, int(std::size(values)) - 1);
    for (int i = 0; i < 20000; ++i) {
        Ray r;
        float* f[8] = {&r.org.x, &r.org.y, &r.org.z, &r.tmin, &r.dir.x, &r.dir.y, &r.dir.z, &r.tmax};
        for (float* x : f) *x = values[pick(rng)];
        const int expected = is_traceable(r) ? direction_octant(r.dir) : 8;
        ASSERT_EQ(octant_or_untraceable(r), expected) << i;
    }
}

TEST(Frustum, UntraceableRaysMissAndLeaveTheOthersExact) {
    const Scene s = test::random_triangles(test::scaled(2000), 13);
    std::vector<Ray> rays = tiled_rays(s, 64);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<size_t> bad;
    for (size_t i = 3; i < rays.size(); i += 7) {
        if (bad.size() % 3 == 0) rays[i].dir = {0, 0, 0};
        if (bad.size() % 3 == 1) rays[i].org.x = nan;
        if (bad.size() % 3 == 2) rays[i].tmin = 2, rays[i].tmax = 1;
        bad.push_back(i);
    }
    expect_frustum_matches(s, rays, "untraceable rays");
    for (const char* name : kFrustumAccels) {
        const auto hits = trace(*build_accel(name, s), Query::closest, rays, TraceMode::frustum);
        for (size_t i : bad) EXPECT_FALSE(hits[i].is_hit()) << name << " ray " << i;
    }
}

TEST(Frustum, PartialChunksMatchSingleRays) {
    const Scene s = test::random_triangles(test::scaled(1000), 19);
    const std::vector<Ray> all = tiled_rays(s, 32);
    for (size_t n : {size_t(1), size_t(5), size_t(17), size_t(255), size_t(257), size_t(300)}) {
        const std::span<const Ray> rays(all.data(), std::min(n, all.size()));
        expect_frustum_matches(s, rays, "batch of " + std::to_string(rays.size()));
    }
}

TEST(Frustum, SameHitsForOneAndTwoThreads) {
    const Scene s = load_scene("builtin:teapot-stadium");
    const std::vector<Ray> rays = tiled_rays(s, 96);
    for (const char* name : kFrustumAccels) {
        const auto accel = build_accel(name, s);
        std::vector<Hit> by_threads[2];
        for (unsigned t : {1u, 2u})
            with_threads(t, [&] { by_threads[t - 1] = trace(*accel, Query::closest, rays, TraceMode::frustum); });
        EXPECT_EQ(std::memcmp(by_threads[0].data(), by_threads[1].data(), rays.size() * sizeof(Hit)), 0) << name;
    }
}

// A tile of 256 rays of one octant that all pass far from a small cluster
// of triangles but one in the middle of the tile (not a corner), which
// turns towards it: a frustum bounded by the tile's corner rays, or a cull
// that forgot a ray, would lose that ray's hit.
TEST(Frustum, AnOutlyingRayInsideATileKeepsItsHit) {
    Scene s = test::random_triangles(200, 23, 4.0f, 4.5f, 0.1f);  // the cluster, around (4.25, 4.25, 4.25)
    const Scene wall = test::random_triangles(200, 29, -1.0f, 1.0f, 0.3f);
    for (size_t i = 0; i < wall.size(); ++i) {
        const Triangle t = wall.triangle(i);
        s.add_triangle(t.v0 + Vec3{0, 0, -6}, t.v1 + Vec3{0, 0, -6}, t.v2 + Vec3{0, 0, -6});
    }
    const auto closest = [&](const Ray& r) {
        float best = INFINITY;
        uint32_t prim = kInvalidPrim;
        for (uint32_t p = 0; p < s.size(); ++p) {
            TriangleHit th{};
            if (exact_hit(s, r, p, th) && precedes(th.t, p, best, prim)) best = th.t, prim = p;
        }
        return prim;
    };
    std::vector<Ray> rays;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x)
            rays.push_back({{0, 0, 0}, 0.0f, {0.01f + 0.002f * float(x), 0.01f + 0.002f * float(y), -1.0f}});
    // The outlier, in the middle of the tile and in its octant (+x +y -z), aims at a cluster triangle's centroid.
    const size_t outlier = 7 * 16 + 8;
    const Triangle target = s.triangle(0);
    const Vec3 c = (target.v0 + target.v1 + target.v2) * (1.0f / 3.0f);
    rays[outlier].org = {c.x - 0.5f, c.y - 0.5f, c.z + 8.0f};
    rays[outlier].dir = Vec3{0.5f, 0.5f, -8.0f};
    const uint32_t expected = closest(rays[outlier]);
    ASSERT_NE(expected, kInvalidPrim);
    for (const char* name : kFrustumAccels) {
        const auto accel = build_accel(name, s);
        for (Query q : {Query::closest, Query::any}) {
            const auto hits = trace(*accel, q, rays, TraceMode::frustum);
            ASSERT_TRUE(hits[outlier].is_hit()) << name;
            if (q == Query::closest) {
                EXPECT_EQ(hits[outlier].prim, expected) << name;
            }
            expect_same_hits(s, q, rays, trace(*accel, q, rays, TraceMode::single), hits, name + std::string(" tile"));
        }
    }
}

// The kd-trees start each ray where single-ray traversal would be, so their
// frustum hits are single-ray hits on every adversarial case. The BVHs' group
// visits leaves in another order and some leaves a ray's own box test would
// skip, so on the degenerate cases (stacked quads, fans, lane stress) a ray
// may report another real hit a rounding away (a triangle hit computed just
// before its leaf's box entry); the adversarial suite judges those against
// the exact answers, and here they must be real, rare and a few ulps apart.
TEST(Frustum, AdversarialScenesMatchSingleRays) {
    for (const auto& c : test::adversarial_cases()) {
        for (const char* name : kFrustumAccels) {
            const auto accel = build_accel(name, c.scene);
            const bool kd = std::string(name).starts_with("kdtree");
            for (Query q : {Query::closest, Query::any}) {
                const auto single = trace(*accel, q, c.rays, TraceMode::single);
                const auto frustum = trace(*accel, q, c.rays, TraceMode::frustum);
                const std::string where = c.name + " " + name + (q == Query::any ? " any" : "");
                if (kd || q == Query::any) {
                    expect_same_hits(c.scene, q, c.rays, single, frustum, where);
                    continue;
                }
                size_t apart = 0;
                for (size_t i = 0; i < c.rays.size(); ++i) {
                    const Hit &a = single[i], &b = frustum[i];
                    if (a.t == b.t || (!a.is_hit() && !b.is_hit())) continue;
                    ++apart;
                    TriangleHit th{};
                    ASSERT_TRUE(a.is_hit() && b.is_hit()) << where << ": ray " << i << " lost or gained a hit";
                    EXPECT_TRUE(exact_hit(c.scene, c.rays[i], b.prim, th) && th.t == b.t) << where << ": ray " << i;
                    EXPECT_LE(std::fabs(a.t - b.t), 1e-4f * std::max(1.0f, a.t)) << where << ": ray " << i;
                }
                EXPECT_LE(apart, c.rays.size() / 100 + 1) << where;
            }
        }
    }
}

namespace {

/// The non-empty leaves (first reference, count) a ray's single-ray traversal visits from node `start`, in order.
std::vector<std::pair<uint32_t, uint32_t>> leaves_visited(const kdtree::KdTree& tree, const kdtree::TraversalRay& tr,
                                                          uint32_t start) {
    std::vector<std::pair<uint32_t, uint32_t>> leaves;
    kdtree::traverse(
        tree.nodes().data(), tr, CounterSink<false>{},
        [&](kdtree::KdNode leaf, float, float) {
            if (leaf.ref_count() > 0) leaves.emplace_back(leaf.first_ref(), leaf.ref_count());
            return INFINITY;  // no hit: every leaf along the ray
        },
        start);
    return leaves;
}

/// For every octant group of every chunk of `rays`: each ray visits the same
/// leaves from the group's entry point as from the root. Returns the mean
/// depth of the entry points.
double expect_entry_points_keep_every_leaf(const kdtree::KdTree& tree, std::span<const Ray> rays,
                                           const std::string& where) {
    double levels = 0;
    size_t groups = 0, lost = 0;
    for (size_t lo = 0; lo < rays.size(); lo += Accel::kChunk) {
        const std::span<const Ray> chunk = rays.subspan(lo, std::min(Accel::kChunk, rays.size() - lo));
        for (int oct = 0; oct < 8; ++oct) {
            kdtree::KdFrustum f;
            std::vector<kdtree::TraversalRay> group;
            for (const Ray& r : chunk) {
                kdtree::TraversalRay tr;
                if (!is_traceable(r) || direction_octant(r.dir) != oct || !tr.setup(r, tree.bounds())) continue;
                f.add(r, tr);
                group.push_back(tr);
            }
            if (group.empty()) continue;
            const kdtree::EntryPoint entry = kdtree::find_entry_point(tree.nodes().data(), f);
            levels += entry.levels, ++groups;
            for (const auto& tr : group)
                if (leaves_visited(tree, tr, 0) != leaves_visited(tree, tr, entry.node) && lost++ < 5)
                    ADD_FAILURE() << where << ": a ray of chunk " << lo / Accel::kChunk << " octant " << oct
                                  << " visits other leaves from entry node " << entry.node;
        }
    }
    EXPECT_EQ(lost, 0u) << where;
    return groups ? levels / double(groups) : 0;
}

const kdtree::KdTree& as_kdtree(const Accel& accel) {
    return dynamic_cast<const kdtree::KdTree&>(accel);
}

}  // namespace

TEST(FrustumKdTree, EntryPointsKeepEveryLeafOfTheirRays) {
    const Scene s = load_scene("builtin:teapot-stadium");
    const auto accel = build_accel("kdtree-sah", s);
    const std::vector<Ray> primary = tiled_rays(s, 96);
    const double depth = expect_entry_points_keep_every_leaf(as_kdtree(*accel), primary, "teapot-stadium tiles");
    EXPECT_GT(depth, 0.25) << "coherent tiles should often share more than the root";
    expect_entry_points_keep_every_leaf(as_kdtree(*accel), shadow_rays(s, primary), "teapot-stadium shadow rays");
}

TEST(FrustumKdTree, EntryPointsKeepEveryLeafOnAdversarialScenes) {
    for (const auto& c : test::adversarial_cases()) {
        const auto accel = build_accel("kdtree-sah", c.scene);
        expect_entry_points_keep_every_leaf(as_kdtree(*accel), c.rays, c.name);
    }
}

TEST(Frustum, CountedTraversalReportsPerRayFiguresAndTheSameHits) {
    const Scene s = load_scene("builtin:teapot-stadium");
    const std::vector<Ray> rays = tiled_rays(s, 64);
    for (const char* name : kFrustumAccels) {
        const auto accel = build_accel(name, s);
        std::vector<Hit> hits(rays.size());
        std::vector<TraversalCounters> counters(rays.size());
        accel->trace(Query::closest, rays, hits, counters, TraceMode::frustum);
        expect_same_hits(s, Query::closest, rays, trace(*accel, Query::closest, rays, TraceMode::single), hits,
                         std::string(name) + " counted");
        size_t hit_rays = 0, counted = 0, tested = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            if (!hits[i].is_hit()) continue;
            ++hit_rays;
            counted += counters[i].nodes > 0;
            tested += counters[i].triangles > 0;
        }
        ASSERT_GT(hit_rays, 0u) << name;
        EXPECT_EQ(counted, hit_rays) << name << ": every ray that hits visited nodes";
        EXPECT_EQ(tested, hit_rays) << name << ": every ray that hits tested triangles";
    }
}
