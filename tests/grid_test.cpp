// The grid family and the octree: the triangle/box test, the density rule,
// and agreement with brute force on the rays that break grids (along axes,
// in cell planes, starting inside, through shared vertices), plus each
// structure's own properties (determinism, stats, mailboxing, params).
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "adversarial_scenes.h"
#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/grid_frame.h"
#include "accel/grid/irregular_grid.h"
#include "accel/grid/two_level_grid.h"
#include "geometry/triangle_box_overlap.h"
#include "accel/grid/uniform_grid.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::grid;

namespace {

bool overlaps_unit_box(const Vec3& a, const Vec3& b, const Vec3& c, double margin = 0) {
    return triangle_overlaps_box(a, b, c, {0.5, 0.5, 0.5}, {0.5 + margin, 0.5 + margin, 0.5 + margin});
}

/// A bumpy height field of n x n quads (2 n^2 triangles) over [-1, 1]^2: every
/// inner edge and vertex is shared, so rays through them must still hit.
Scene height_field(int n) {
    Scene s;
    s.name = "height-field";
    auto h = [](float x, float y) { return 0.2f * std::sin(3 * x) * std::cos(2 * y); };
    auto p = [&](int i, int j) {
        float x = -1 + 2.0f * i / n, y = -1 + 2.0f * j / n;
        return Vec3{x, y, h(x, y)};
    };
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            s.add_triangle(p(i, j), p(i + 1, j), p(i + 1, j + 1));
            s.add_triangle(p(i, j), p(i + 1, j + 1), p(i, j + 1));
        }
    return s;
}

std::vector<Ray> random_rays(size_t n, uint32_t seed, float extent = 1.5f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-extent, extent), d(-1, 1);
    std::vector<Ray> rays(n);
    for (auto& r : rays) r = {{pos(rng), pos(rng), pos(rng)}, 0, {d(rng), d(rng), d(rng)}, 1e30f};
    return rays;
}

/// Rays along +-x, +-y, +-z from random origins.
std::vector<Ray> axis_rays(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f);
    std::vector<Ray> rays(n);
    for (size_t i = 0; i < n; ++i) {
        Vec3 dir{0, 0, 0};
        dir[int(i % 3)] = (i / 3) % 2 ? 1.0f : -1.0f;
        rays[i] = {{pos(rng), pos(rng), pos(rng)}, 0, dir, std::numeric_limits<float>::infinity()};
    }
    return rays;
}

/// Rays lying in the cell planes of a grid built over the scene: one
/// coordinate of the origin on a plane, that direction component zero.
std::vector<Ray> cell_plane_rays(const Scene& scene, size_t n, uint32_t seed) {
    UniformGrid grid(scene, {});
    const GridFrame& f = grid.frame();
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f), d(-1, 1);
    std::vector<Ray> rays(n);
    for (size_t i = 0; i < n; ++i) {
        const int axis = int(i % 3);
        Ray r{{pos(rng), pos(rng), pos(rng)}, 0, {d(rng), d(rng), d(rng)}, 1e30f};
        if (i % 2) {
            // A plane of the uniform grid (and of the top grids, whose planes it shares where resolutions divide).
            const int k = int(rng() % uint32_t(f.res[axis] + 1));
            r.org[axis] = f.lo[axis] + float(k) * f.cell[axis];
        } else {
            // A dyadic plane of the padded bounds: where the octree and the irregular grid's voxels split.
            const float lo = f.lo[axis], hi = f.hi()[axis];
            const int level = int(rng() % 6), k = int(rng() % uint32_t((1 << level) + 1));
            r.org[axis] = lo + (hi - lo) * float(k) / float(1 << level);
        }
        r.dir[axis] = 0;
        if (i % 7 == 0) r.dir[(axis + 1) % 3] = 0;  // along a cell edge line
        rays[i] = r;
    }
    return rays;
}

/// Rays from outside aimed exactly at the scene's vertices and edge midpoints.
std::vector<Ray> vertex_rays(const Scene& scene, size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(-1, 1);
    std::vector<Ray> rays(n);
    for (size_t i = 0; i < n; ++i) {
        const Triangle t = scene.triangle(rng() % scene.size());
        const Vec3 target = i % 2 ? t.v0 : (t.v1 + t.v2) * 0.5f;
        const Vec3 org = target + Vec3{d(rng), d(rng), 2.0f + d(rng)};
        rays[i] = {org, 0, target - org, 1e30f};
    }
    return rays;
}

/// Rays starting inside the scene with tmin > 0 and a finite tmax.
std::vector<Ray> windowed_rays(size_t n, uint32_t seed) {
    auto rays = random_rays(n, seed, 1.0f);
    std::mt19937 rng(seed + 1);
    std::uniform_real_distribution<float> u(0, 1);
    for (auto& r : rays) {
        r.tmin = 0.5f * u(rng);
        r.tmax = r.tmin + 2 * u(rng);
    }
    return rays;
}

void expect_agreement(const std::string& name, const Scene& scene, const std::vector<Ray>& rays,
                      const AccelConfig& config = {}) {
    auto accel = build_accel(name, scene, config);
    BruteForce reference(scene);
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> a(rays.size()), b(rays.size());
        accel->trace(q, rays, a);
        reference.trace(q, rays, b);
        Agreement r = compare_hits(a, b, q);
        EXPECT_EQ(r.agree, r.rays) << name << (q == Query::any ? " any" : " closest") << ": " << r.only_a_hits
                                   << " only " << name << ", " << r.only_b_hits << " only brute force, " << r.t_differs
                                   << " t differs";
    }
}

}  // namespace

TEST(TriangleBoxOverlap, TriangleTouchingAFaceOverlapsTheBox) {
    // In the plane x = 1, the face shared with the next cell: it belongs to both.
    EXPECT_TRUE(overlaps_unit_box({1, 0.2f, 0.2f}, {1, 0.8f, 0.2f}, {1, 0.5f, 0.8f}));
    EXPECT_TRUE(
        triangle_overlaps_box({1, 0.2f, 0.2f}, {1, 0.8f, 0.2f}, {1, 0.5f, 0.8f}, {1.5, 0.5, 0.5}, {0.5, 0.5, 0.5}));
}

TEST(TriangleBoxOverlap, TriangleTouchingOnlyACornerOverlapsTheBox) {
    EXPECT_TRUE(overlaps_unit_box({1, 1, 1}, {2, 1, 1}, {1, 2, 1.5f}));
}

TEST(TriangleBoxOverlap, TriangleWhoseBoundsCoverTheBoxCornerButPassesByIsOut) {
    // The bounds contain the corner (1, 1, 1), the triangle itself stays beyond x + y + z = 3.2.
    const Vec3 a{2.2f, 0.5f, 0.5f}, b{0.5f, 2.2f, 0.5f}, c{0.5f, 0.5f, 2.2f};
    EXPECT_FALSE(overlaps_unit_box(a, b, c));
    EXPECT_TRUE(overlaps_unit_box(a, b, c, 0.1));  // the margin pulls it in
}

TEST(TriangleBoxOverlap, TriangleBeyondABoxEdgeIsOutAndOneTouchingItIsIn) {
    // Both stand in a plane x + y = c across the box edge x = y = 1 (whose bounds they all cover).
    EXPECT_FALSE(overlaps_unit_box({1.6f, 0.9f, -1}, {0.9f, 1.6f, -1}, {1.25f, 1.25f, 2}));  // c = 2.5
    EXPECT_TRUE(overlaps_unit_box({1.5f, 0.5f, -1}, {0.5f, 1.5f, -1}, {1, 1, 2}));           // c = 2
}

TEST(TriangleBoxOverlap, TriangleInsideOrCuttingThroughOverlaps) {
    EXPECT_TRUE(overlaps_unit_box({0.4f, 0.4f, 0.4f}, {0.6f, 0.4f, 0.4f}, {0.5f, 0.6f, 0.5f}));
    EXPECT_TRUE(overlaps_unit_box({-5, -5, 0.5f}, {10, -5, 0.5f}, {-5, 10, 0.5f}));
}

TEST(GridResolution, CellsFollowTheDensityRule) {
    const BBox cube{Vec3(0), Vec3(1)};
    for (double lambda : {1.0, 4.0}) {
        auto r = grid_resolution(cube, 100000, lambda);
        EXPECT_EQ(r[0], r[1]);
        EXPECT_EQ(r[1], r[2]);
        const double cells = double(r[0]) * r[1] * r[2];
        EXPECT_NEAR(cells / (lambda * 100000), 1.0, 0.1);
    }
    auto flat = grid_resolution({Vec3(0), Vec3{4, 1, 1}}, 4000, 1);
    EXPECT_EQ(flat[0], 4 * flat[1]);  // resolution follows the extent
}

TEST(GridResolution, FlatSceneGetsOneCellAcrossItsThinAxis) {
    auto r = grid_resolution({Vec3{0, 0, 0}, Vec3{1, 1, 1e-6f}}, 10000, 1);
    EXPECT_EQ(r[2], 1);
    EXPECT_NEAR(double(r[0]) * r[1], 10000, 300);
}

TEST(UniformGrid, EveryTriangleIsInTheCellsItsCentroidLiesIn) {
    Scene scene = test::random_triangles(2000, 7);
    UniformGrid grid(scene, {});
    const GridFrame& f = grid.frame();
    for (size_t i = 0; i < scene.size(); ++i) {
        const Vec3 c = scene.triangle(i).centroid();
        const size_t cell = f.index(f.clamp_index(0, c.x), f.clamp_index(1, c.y), f.clamp_index(2, c.z));
        const auto* b = grid.refs().data() + grid.offsets()[cell];
        const auto* e = grid.refs().data() + grid.offsets()[cell + 1];
        EXPECT_NE(std::find(b, e, uint32_t(i)), e) << "triangle " << i;
    }
}

TEST(UniformGrid, InsertsFewerReferencesThanBoundingBoxesWould) {
    Scene scene = test::random_triangles(5000, 3, -1, 1, 0.3f);
    UniformGrid grid(scene, {});
    const GridFrame& f = grid.frame();
    size_t bbox_refs = 0;
    for (size_t i = 0; i < scene.size(); ++i) {
        BBox b = scene.triangle(i).bbox();
        size_t cells = 1;
        for (int a = 0; a < 3; ++a) cells *= size_t(f.clamp_index(a, b.hi[a]) - f.clamp_index(a, b.lo[a]) + 1);
        bbox_refs += cells;
    }
    EXPECT_LT(grid.refs().size(), bbox_refs);
    EXPECT_GE(grid.refs().size(), scene.size());
}

TEST(UniformGrid, SameStructureForOneAndTwoThreads) {
    Scene scene = test::random_triangles(20000, 11);
    std::unique_ptr<UniformGrid> one, two;
    with_threads(1, [&] { one = std::make_unique<UniformGrid>(scene, UniformGrid::Config{}); });
    with_threads(2, [&] { two = std::make_unique<UniformGrid>(scene, UniformGrid::Config{}); });
    EXPECT_EQ(one->offsets(), two->offsets());
    EXPECT_EQ(one->refs(), two->refs());
}

TEST(UniformGrid, StatsAreConsistent) {
    Scene scene = test::random_triangles(3000, 5);
    auto grid = build_accel("grid", scene);
    AccelStats s = grid->stats();
    auto figure = [&](const std::string& k) {
        for (auto& [name, v] : s.figures)
            if (name == k) return v;
        ADD_FAILURE() << "no figure " << k;
        return 0.0;
    };
    EXPECT_EQ(figure("cells"), figure("resolution_x") * figure("resolution_y") * figure("resolution_z"));
    EXPECT_LE(figure("empty_cells"), figure("cells"));
    EXPECT_GE(figure("refs_per_triangle"), 1.0);
    EXPECT_GT(s.memory_bytes, scene.size() * sizeof(Triangle));
    EXPECT_NEAR(figure("bytes_per_triangle"), double(s.memory_bytes) / scene.size(), 1e-9);
}

TEST(UniformGrid, MailboxingTestsFewerTrianglesForTheSameHits) {
    Scene scene = test::random_triangles(3000, 9, -1, 1, 0.5f);
    auto rays = random_rays(4000, 2);
    AccelConfig off;
    off.params["mailbox"] = "0";
    auto with = build_accel("grid", scene), without = build_accel("grid", scene, off);
    std::vector<Hit> a(rays.size()), b(rays.size());
    std::vector<TraversalCounters> ca(rays.size()), cb(rays.size());
    with->trace(Query::closest, rays, a, ca);
    without->trace(Query::closest, rays, b, cb);
    uint64_t ta = 0, tb = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(a[i].prim, b[i].prim);
        EXPECT_EQ(ca[i].nodes, cb[i].nodes);
        ta += ca[i].triangles;
        tb += cb[i].triangles;
    }
    EXPECT_LT(ta, tb);
}

TEST(UniformGrid, RejectsUnknownAndBadParameters) {
    Scene scene = test::random_triangles(10, 1);
    AccelConfig typo, negative, flag;
    typo.params["lamda"] = "2";
    negative.params["lambda"] = "-1";
    flag.params["mailbox"] = "maybe";
    EXPECT_THROW(build_accel("grid", scene, typo), std::invalid_argument);
    EXPECT_THROW(build_accel("grid", scene, negative), std::invalid_argument);
    EXPECT_THROW(build_accel("grid", scene, flag), std::invalid_argument);
}

TEST(UniformGrid, CountsCellsAndTriangles) {
    Scene scene = test::random_triangles(1000, 4);
    auto grid = build_accel("grid", scene);
    std::vector<Ray> rays{{{-5, 0.01f, 0.02f}, 0, {1, 0, 0}, 1e30f}};
    std::vector<Hit> hits(1);
    std::vector<TraversalCounters> c(1);
    grid->trace(Query::closest, rays, hits, c);
    EXPECT_GE(c[0].nodes, 1u);
    EXPECT_GE(c[0].triangles, 1u);
}

TEST(UniformGrid, EmptySceneMissesEverything) {
    Scene scene;
    auto grid = build_accel("grid", scene);
    auto rays = random_rays(10, 1);
    std::vector<Hit> hits(rays.size());
    grid->intersect(rays, hits);
    for (auto& h : hits) EXPECT_FALSE(h.is_hit());
}

namespace {

template <Query kQuery, class Box>
Hit cell_hit(const std::vector<uint32_t>& refs, const Scene& scene, const std::vector<Triangle>& tris, const Ray& r,
             bool lanes, TraversalCounters& c) {
    CellRayState<Box> s(r, true);
    const CounterSink<true> sink{&c};
    // Two runs, as from two cells: the second sees the first's mailbox and closest hit.
    const size_t half = refs.size() / 2;
    for (auto [first, count] : {std::pair{size_t(0), half}, std::pair{half, refs.size() - half}}) {
        const bool stop =
            lanes
                ? test_cell_triangles<kQuery, true>(refs.data() + first, uint32_t(count), tris.data(), s, sink)
                : test_cell_triangles_scalar<kQuery, true>(refs.data() + first, uint32_t(count), tris.data(), s, sink);
        if (stop) break;
    }
    return s.best;
}

}  // namespace

TEST(CellTriangles, LanesGiveTheScalarLoopsHitsBitForBit) {
    if (!simd::kHave8) GTEST_SKIP() << "this build has no triangle lanes (no AVX2): both loops are the scalar one";
    const Scene scene = test::lane_stress_scene();  // also an adversarial case, for every structure
    std::vector<Triangle> tris(scene.size());
    for (size_t i = 0; i < scene.size(); ++i) tris[i] = scene.triangle(i);
    make_degenerate_unhittable(tris);  // as every structure's copy is
    std::mt19937 rng(41);
    auto rays = vertex_rays(scene, test::scaled(3000), 42);
    const auto more = random_rays(test::scaled(2000), 43, 1.2f);
    rays.insert(rays.end(), more.begin(), more.end());
    for (const Ray& r : rays) {
        // A random run of references, with repeats for the mailbox to skip.
        std::vector<uint32_t> refs(3 + rng() % 30);
        for (uint32_t& id : refs) id = uint32_t(rng() % scene.size());
        std::sort(refs.begin(), refs.begin() + refs.size() / 2);
        for (int variant = 0; variant < 4; ++variant) {
            TraversalCounters ca, cb;
            Hit a, b;
            if (variant == 0) {
                a = cell_hit<Query::closest, Mailbox>(refs, scene, tris, r, true, ca);
                b = cell_hit<Query::closest, Mailbox>(refs, scene, tris, r, false, cb);
            } else if (variant == 1) {
                a = cell_hit<Query::closest, NoMailbox>(refs, scene, tris, r, true, ca);
                b = cell_hit<Query::closest, NoMailbox>(refs, scene, tris, r, false, cb);
            } else if (variant == 2) {
                a = cell_hit<Query::any, Mailbox>(refs, scene, tris, r, true, ca);
                b = cell_hit<Query::any, Mailbox>(refs, scene, tris, r, false, cb);
            } else {
                a = cell_hit<Query::any, NoMailbox>(refs, scene, tris, r, true, ca);
                b = cell_hit<Query::any, NoMailbox>(refs, scene, tris, r, false, cb);
            }
            ASSERT_EQ(a.prim, b.prim) << "variant " << variant;
            ASSERT_EQ(std::bit_cast<uint32_t>(a.t), std::bit_cast<uint32_t>(b.t));
            ASSERT_EQ(std::bit_cast<uint32_t>(a.u), std::bit_cast<uint32_t>(b.u));
            ASSERT_EQ(std::bit_cast<uint32_t>(a.v), std::bit_cast<uint32_t>(b.v));
            if (variant < 2) {
                ASSERT_EQ(ca.triangles, cb.triangles);  // an any query may stop in another batch
            }
        }
    }
}

TEST(TwoLevelGrid, SameStructureForOneAndTwoThreads) {
    Scene scene = test::random_triangles(test::scaled(20000), 12);
    std::unique_ptr<TwoLevelGrid> one, two;
    with_threads(1, [&] { one = std::make_unique<TwoLevelGrid>(scene, TwoLevelGrid::Config{}); });
    with_threads(2, [&] { two = std::make_unique<TwoLevelGrid>(scene, TwoLevelGrid::Config{}); });
    EXPECT_EQ(one->leaf_offsets(), two->leaf_offsets());
    EXPECT_EQ(one->refs(), two->refs());
}

TEST(IrregularGrid, SameStructureForOneAndTwoThreads) {
    Scene scene = test::random_triangles(test::scaled(20000), 13);
    std::unique_ptr<IrregularGrid> one, two;
    with_threads(1, [&] { one = std::make_unique<IrregularGrid>(scene, IrregularGrid::Config{}); });
    with_threads(2, [&] { two = std::make_unique<IrregularGrid>(scene, IrregularGrid::Config{}); });
    ASSERT_EQ(one->cells().size(), two->cells().size());
    for (size_t i = 0; i < one->cells().size(); ++i) {
        const auto &a = one->cells()[i], &b = two->cells()[i];
        EXPECT_TRUE(a.lo == b.lo && a.hi == b.hi && a.begin == b.begin && a.end == b.end) << "cell " << i;
    }
}

TEST(IrregularGrid, EveryVoxelLiesInTheGrownBoxOfItsCellAndHoldsNoOtherTriangle) {
    // The expansion's invariant: a cell's grown box covers only voxels whose
    // own cell's triangles are a subset of the cell's.
    Scene scene = test::random_triangles(test::scaled(5000), 14, -1, 1, 0.1f);
    IrregularGrid grid(scene, {});
    const auto& refs = grid.refs();
    std::mt19937 rng(15);
    for (size_t i = 0; i < grid.cells().size(); i += 1 + rng() % 7) {
        const auto& cell = grid.cells()[i];
        const std::vector<uint32_t> own(refs.begin() + cell.begin, refs.begin() + cell.end);
        for (int k = 0; k < 4; ++k) {
            std::array<int32_t, 3> v;
            for (int a = 0; a < 3; ++a) v[a] = cell.lo[a] + int32_t(rng() % uint32_t(cell.hi[a] - cell.lo[a]));
            const auto& at = grid.cells()[grid.lookup(v)];
            for (int a = 0; a < 3; ++a) ASSERT_TRUE(at.lo[a] <= v[a] && v[a] < at.hi[a]);
            ASSERT_TRUE(std::includes(own.begin(), own.end(), refs.begin() + at.begin, refs.begin() + at.end))
                << "cell " << i;
        }
    }
}

TEST(IrregularGrid, CellBlocksGiveTheHitsOfTheReferences) {
    // triangles=blocks tests each cell's own copies without the mailbox:
    // the same closest hit, bit for bit, as the references through the
    // mailbox, for the lanes and the scalar test, and any-hit rays agree on
    // whether they hit.
    Scene scene = test::random_triangles(test::scaled(4000), 29, -0.05f, 0.05f, 0.01f);
    scene.append(test::random_triangles(20, 30, -50, 50, 20));
    auto rays = random_rays(test::scaled(4000), 31, 0.1f);
    auto far = random_rays(test::scaled(4000), 32, 60);
    rays.insert(rays.end(), far.begin(), far.end());
    for (bool simd : {true, false}) {
        IrregularGrid::Config refs_config, blocks_config;
        refs_config.blocks = false;
        blocks_config.blocks = true;
        refs_config.simd = blocks_config.simd = simd;
        const IrregularGrid refs(scene, refs_config), blocks(scene, blocks_config);
        EXPECT_EQ(refs.refs(), blocks.refs());
        EXPECT_GT(blocks.memory_bytes(), refs.memory_bytes());
        std::vector<Hit> a(rays.size()), b(rays.size());
        refs.intersect(rays, a);
        blocks.intersect(rays, b);
        size_t hit = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            hit += a[i].is_hit();
            ASSERT_EQ(a[i].prim, b[i].prim) << "ray " << i;
            ASSERT_EQ(a[i].t, b[i].t) << "ray " << i;
            ASSERT_EQ(a[i].u, b[i].u) << "ray " << i;
            ASSERT_EQ(a[i].v, b[i].v) << "ray " << i;
        }
        EXPECT_GT(hit, rays.size() / 10);
        refs.occluded(rays, a);
        blocks.occluded(rays, b);
        for (size_t i = 0; i < rays.size(); ++i) ASSERT_EQ(a[i].is_hit(), b[i].is_hit()) << "ray " << i;
    }
}

TEST(IrregularGrid, TrianglesAreNumberedInTheOrderTheCellsNameThem) {
    // The grid's own numbering is a permutation of the scene's, in which
    // every triangle's number is below that of any triangle first named by a
    // later cell; the hits still name scene triangles (the conformance suites).
    Scene scene = test::random_triangles(test::scaled(3000), 21, -1, 1, 0.1f);
    const IrregularGrid grid(scene, {});
    std::vector<bool> taken(scene.size(), false);
    for (uint32_t i = 0; i < scene.size(); ++i) {
        const uint32_t id = grid.scene_id(i);
        ASSERT_LT(id, scene.size());
        ASSERT_FALSE(taken[id]) << "scene triangle " << id << " numbered twice";
        taken[id] = true;
    }
    uint32_t next = 0;  // the first number no cell has named yet
    for (const auto& cell : grid.cells())
        for (uint32_t k = cell.begin; k < cell.end; ++k) {
            ASSERT_LE(grid.refs()[k], next) << "cell names triangle " << grid.refs()[k] << " before " << next;
            if (grid.refs()[k] == next) ++next;
        }
}

TEST(IrregularGrid, ResumedLookupsGiveTheFullLookup) {
    // A ray's walk looks each voxel up from the octant node it shares with
    // the last one. On stadium-100000, whose sphere is refined some twelve
    // octant levels deep, walks of neighbouring voxels, of steps across a
    // cell's face and of random jumps must find the cell the full lookup finds.
    const IrregularGrid grid(builtin_scene("stadium-100000"), {});
    std::array<int32_t, 3> vres{0, 0, 0};
    size_t smallest = 0;
    for (size_t i = 0; i < grid.cells().size(); ++i) {
        const auto& c = grid.cells()[i];
        for (int a = 0; a < 3; ++a) vres[a] = std::max(vres[a], c.hi[a]);
        if (c.hi[0] - c.lo[0] < grid.cells()[smallest].hi[0] - grid.cells()[smallest].lo[0]) smallest = i;
    }
    std::mt19937 rng(16);
    IrregularGrid::LookupPath path;
    std::array<int32_t, 3> v = grid.cells()[smallest].lo;
    for (int step = 0; step < 20000; ++step) {
        const uint32_t c = grid.lookup(v, path);
        ASSERT_EQ(c, grid.lookup(v)) << "step " << step;
        const auto& cell = grid.cells()[c];
        const int a = int(rng() % 3);
        const uint32_t kind = rng() % 16;
        if (kind == 0) {
            for (int k = 0; k < 3; ++k) v[k] = int32_t(rng() % uint32_t(vres[k]));
        } else if (kind < 8) {
            v[a] = rng() % 2 ? cell.hi[a] : cell.lo[a] - 1;  // across a face, as a ray steps
        } else {
            v[a] += rng() % 2 ? 1 : -1;
        }
        v[a] = std::clamp(v[a], 0, vres[a] - 1);
    }
}

// Agreement with brute force, for every member of the family.
class GridFamily : public ::testing::TestWithParam<std::string> {};

TEST_P(GridFamily, RandomRaysAgreeWithBruteForce) {
    Scene scene = test::random_triangles(test::scaled(3000), 21);
    expect_agreement(GetParam(), scene, random_rays(test::scaled(5000), 1));
}

TEST_P(GridFamily, RaysAlongAxesAgreeWithBruteForce) {
    Scene scene = test::random_triangles(test::scaled(3000), 22);
    expect_agreement(GetParam(), scene, axis_rays(test::scaled(5000), 2));
}

TEST_P(GridFamily, RaysInCellPlanesAgreeWithBruteForce) {
    Scene scene = test::random_triangles(test::scaled(3000), 23);
    expect_agreement(GetParam(), scene, cell_plane_rays(scene, test::scaled(5000), 3));
}

TEST_P(GridFamily, RaysThroughSharedVerticesAndEdgesHit) {
    Scene scene = height_field(40);
    expect_agreement(GetParam(), scene, vertex_rays(scene, test::scaled(5000), 4));
    expect_agreement(GetParam(), scene, cell_plane_rays(scene, test::scaled(5000), 5));
}

TEST_P(GridFamily, RaysStartingInsideWithAWindowAgreeWithBruteForce) {
    Scene scene = test::random_triangles(test::scaled(3000), 24);
    expect_agreement(GetParam(), scene, windowed_rays(test::scaled(5000), 6));
}

TEST_P(GridFamily, DenseClusterInASparseSceneAgreesWithBruteForce) {
    // A teapot-in-a-stadium in miniature: a dense ball of small triangles and a few huge ones.
    Scene scene = test::random_triangles(test::scaled(4000), 25, -0.05f, 0.05f, 0.01f);
    scene.append(test::random_triangles(20, 26, -50, 50, 20));
    auto rays = random_rays(test::scaled(4000), 7, 0.1f);
    auto far = random_rays(test::scaled(4000), 8, 60);
    rays.insert(rays.end(), far.begin(), far.end());
    expect_agreement(GetParam(), scene, rays);
}

TEST_P(GridFamily, FlatSceneAgreesWithBruteForce) {
    Scene scene;
    for (int i = 0; i < 200; ++i) {
        float x = float(i % 20) * 0.1f, y = float(i / 20) * 0.1f;
        scene.add_triangle({x, y, 0}, {x + 0.1f, y, 0}, {x, y + 0.1f, 0});
    }
    expect_agreement(GetParam(), scene, random_rays(test::scaled(10000), 9));
    expect_agreement(GetParam(), scene, axis_rays(test::scaled(10000), 10));
}

TEST_P(GridFamily, SameHitsForOneAndTwoThreads) {
    Scene scene = test::random_triangles(test::scaled(5000), 27);
    auto rays = random_rays(test::scaled(10000), 11);
    std::vector<Hit> a(rays.size()), b(rays.size());
    with_threads(1, [&] { build_accel(GetParam(), scene)->intersect(rays, a); });
    with_threads(2, [&] { build_accel(GetParam(), scene)->intersect(rays, b); });
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(a[i].prim, b[i].prim);
        EXPECT_EQ(a[i].t, b[i].t);
    }
}

TEST_P(GridFamily, UntraceableRaysMiss) {
    Scene scene = test::random_triangles(100, 28);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<Ray> rays{
        {{0, 0, -5}, 0, {0, 0, 0}, 1e30f}, {{nan, 0, -5}, 0, {0, 0, 1}, 1e30f}, {{0, 0, -5}, 2, {0, 0, 1}, 1}};
    std::vector<Hit> hits(rays.size());
    build_accel(GetParam(), scene)->intersect(rays, hits);
    for (auto& h : hits) EXPECT_FALSE(h.is_hit());
}

INSTANTIATE_TEST_SUITE_P(Grids, GridFamily, ::testing::Values("grid", "grid2", "grid-irregular", "grid-nested", "octree"),
                         [](const auto& info) {
                             std::string s = info.param;
                             for (char& c : s)
                                 if (c == '-') c = '_';
                             return s;
                         });
