// The nested grid (Jevans and Wyvill 1989; Klimaszewski and Sederberg 1997)
// and the stadium scenes it is made for: levels that follow a small object
// at any density ratio, the stopping rules that bound the build, the same
// structure for any thread count, parameters, and brute-force agreement in
// the stadium; the irregular grid's base refined in octants there; the
// two-level grid's leaf_bounds choice.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "accel/grid/irregular_grid.h"
#include "accel/grid/nested_grid.h"
#include "accel/grid/two_level_grid.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "test_support.h"

using namespace raysift;
using namespace raysift::grid;

namespace {

/// n rays from the stadium's eye towards random points of the object's box (extent 1 on the floor).
std::vector<Ray> rays_at_object(const Scene& scene, size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-0.6f, 0.6f), h(0.0f, 1.1f);
    std::vector<Ray> rays(n);
    for (auto& r : rays) {
        const Vec3 target{u(rng), h(rng), u(rng)};
        r = {scene.view->eye, 0, target - scene.view->eye, 1e30f};
    }
    return rays;
}

/// Mean triangle tests per ray.
double triangles_per_ray(const Accel& accel, std::span<const Ray> rays) {
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalCounters> c(rays.size());
    accel.trace(Query::closest, rays, hits, c);
    double sum = 0;
    for (const auto& k : c) sum += k.triangles;
    return sum / double(rays.size());
}

uint32_t deepest_level(const NestedGrid& g) {
    uint32_t d = 0;
    for (const auto& grid : g.grids()) d = std::max(d, grid.depth);
    return d;
}

/// A figure of an AccelStats, by name.
double stat_figure(const AccelStats& s, const std::string& key) {
    for (const auto& [name, v] : s.figures)
        if (name == key) return v;
    ADD_FAILURE() << key;
    return 0.0;
}

}  // namespace

TEST(StadiumScene, IsAnObjectOfExtentOneInAnOpenBoxSTimesItsSize) {
    for (const char* name : {"stadium-1000", "stadium-10-teapot", "stadium-10-bunny"}) {
        const Scene s = builtin_scene(name);
        const float size = name == std::string("stadium-1000") ? 1000.0f : 10.0f;
        const BBox b = s.bounds();
        EXPECT_EQ(b.lo, Vec3(-size / 2, 0, -size / 2)) << name;
        EXPECT_EQ(b.hi, Vec3(size / 2, size, size / 2)) << name;
        Scene object = s;
        object.indices.resize(s.indices.size() - 10);  // the box: floor and four walls, 10 triangles
        const Vec3 d = object.bounds().diagonal();
        EXPECT_FLOAT_EQ(std::max({d.x, d.y, d.z}), 1.0f) << name;
        EXPECT_EQ(object.bounds().lo.y, 0.0f) << name;
    }
    EXPECT_EQ(builtin_scene("stadium-10").size(), 20480u + 10u);
    for (const char* bad : {"stadium-", "stadium-0", "stadium-2000000", "stadium-x", "stadium-10-cow", "stadium-+5"})
        EXPECT_THROW(builtin_scene(bad), InputError) << bad;
}

TEST(NestedGrid, LevelsFollowASmallObjectSoItsCellsStayFineAtAnyRoomSize) {
    // root=scene: the triangles tested per ray aimed at the sphere stay about
    // the same from a room 10 times its size to one 100,000 times, the
    // hierarchy growing deeper instead.
    std::vector<double> tested;
    uint32_t previous_depth = 0;
    NestedGrid::Config config;
    config.root_over_small = false;
    for (const char* name : {"stadium-10", "stadium-1000", "stadium-100000"}) {
        const Scene scene = builtin_scene(name);
        const NestedGrid grid(scene, config);
        EXPECT_EQ(grid.grids().front().large_count, 0u);
        const auto rays = rays_at_object(scene, test::scaled(2000), 1);
        tested.push_back(triangles_per_ray(grid, rays));
        EXPECT_GE(deepest_level(grid), previous_depth) << name;
        previous_depth = deepest_level(grid);
        EXPECT_LT(tested.back(), 100.0) << name << ": of " << scene.size() << " triangles";
    }
    EXPECT_GE(previous_depth, 2u);
    EXPECT_LT(tested.back(), 3 * tested.front());
}

TEST(NestedGrid, ARootOverTheSmallTrianglesIsTheSameAtAnyRoomSize) {
    // root=small: the room's floor and walls (10 triangles, each spanning the
    // scene on two axes) are the root's large triangles and the root grid
    // lies over the sphere, so the hierarchy and the triangles tested per
    // ray aimed at the sphere do not change with the room's size.
    std::vector<double> tested;
    std::vector<uint32_t> depth;
    for (const char* name : {"stadium-10", "stadium-1000", "stadium-100000"}) {
        const Scene scene = builtin_scene(name);
        const NestedGrid grid(scene, {});
        const auto& root = grid.grids().front();
        EXPECT_EQ(root.large_count, 10u) << name;
        const Vec3 d = root.frame.hi() - root.frame.lo;
        EXPECT_LT(std::max({d.x, d.y, d.z}), 1.1f) << name << ": the root grid is not over the sphere";
        const auto rays = rays_at_object(scene, test::scaled(2000), 1);
        tested.push_back(triangles_per_ray(grid, rays));
        depth.push_back(deepest_level(grid));
        EXPECT_LT(tested.back(), 100.0) << name;
    }
    EXPECT_EQ(depth.front(), depth.back());
    EXPECT_LT(tested.back(), 1.1 * tested.front());
    EXPECT_GT(tested.back(), 0.9 * tested.front());
}

TEST(NestedGrid, AgreesWithBruteForceInAHugeRoom) {
    const Scene scene = builtin_scene("stadium-100000-teapot");
    const NestedGrid grid(scene, {});
    auto rays = rays_at_object(scene, test::scaled(3000), 2);
    // Rays grazing the floor and running along the walls, from far away.
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-1, 1);
    for (size_t i = 0; i < test::scaled(1000); ++i)
        rays.push_back({{50000.0f * u(rng), 0.0f, -49999.0f}, 0, {0.001f * u(rng), 0.0f, 1.0f}, 1e30f});
    test::expect_agrees_with_brute_force(grid, scene, rays, "stadium-100000-teapot");
}

TEST(NestedGrid, CellsThatALevelCannotSeparateStayLeaves) {
    // 1,000 copies of one triangle: every cell any copy overlaps holds them all, at every level.
    Scene copies;
    for (int i = 0; i < 1000; ++i) copies.add_triangle({0.1f, 0.2f, 0.3f}, {1.3f, 0.4f, 0.2f}, {0.5f, 1.1f, 0.6f});
    const NestedGrid grid(copies, {});
    EXPECT_EQ(grid.grids().size(), 1u);
    for (const auto& c : grid.cells()) EXPECT_TRUE(c.count == 0 || c.count == 1000);
    EXPECT_LE(double(grid.refs().size()), NestedGrid::Config{}.reference_budget * 1000);
}

TEST(NestedGrid, MaxDepthAndMaxLeafBoundTheHierarchy) {
    const Scene scene = builtin_scene("stadium-1000");
    NestedGrid::Config flat;
    flat.max_depth = 0;
    EXPECT_EQ(NestedGrid(scene, flat).grids().size(), 1u);
    NestedGrid::Config two;
    two.max_depth = 2;
    const NestedGrid capped(scene, two);
    EXPECT_LE(deepest_level(capped), 2u);
    // Below the cap, every leaf holds at most max_leaf triangles unless its grid would not separate them.
    const NestedGrid deep(scene, {});
    size_t crowded = 0;
    for (const auto& c : deep.cells()) crowded += !c.is_grid() && c.count > NestedGrid::Config{}.max_leaf;
    EXPECT_LT(double(crowded), 0.01 * double(deep.cells().size()));
}

TEST(NestedGrid, SameStructureForOneAndTwoThreads) {
    const Scene scene = builtin_scene("stadium-100");
    std::unique_ptr<NestedGrid> one, two;
    with_threads(1, [&] { one = std::make_unique<NestedGrid>(scene, NestedGrid::Config{}); });
    with_threads(2, [&] { two = std::make_unique<NestedGrid>(scene, NestedGrid::Config{}); });
    ASSERT_EQ(one->grids().size(), two->grids().size());
    ASSERT_EQ(one->cells().size(), two->cells().size());
    for (size_t i = 0; i < one->cells().size(); ++i)
        ASSERT_TRUE(one->cells()[i].first == two->cells()[i].first && one->cells()[i].count == two->cells()[i].count);
    EXPECT_EQ(one->refs(), two->refs());
}

TEST(NestedGrid, StatsAreConsistent) {
    const Scene scene = builtin_scene("stadium-100");
    const NestedGrid grid(scene, {});
    const AccelStats s = grid.stats();
    auto figure = [&](const std::string& k) {
        for (const auto& [name, v] : s.figures)
            if (name == k) return v;
        ADD_FAILURE() << k;
        return 0.0;
    };
    EXPECT_EQ(figure("grids"), double(grid.grids().size()));
    EXPECT_EQ(figure("cells"), double(grid.cells().size()));
    EXPECT_EQ(figure("leaf_cells") + figure("grids") - 1, figure("cells"));
    EXPECT_EQ(figure("levels"), double(deepest_level(grid) + 1));
    EXPECT_GE(figure("refs_per_triangle"), 1.0);
}

TEST(NestedGrid, RejectsUnknownAndBadParameters) {
    const Scene scene = test::random_triangles(10, 1);
    for (auto [key, value] : std::vector<std::pair<std::string, std::string>>{{"lambda", "0"},
                                                                              {"lambda", "nan"},
                                                                              {"max_leaf", "0"},
                                                                              {"max_depth", "11"},
                                                                              {"max_depth", "-1"},
                                                                              {"maxdepth", "2"},
                                                                              {"mailbox", "maybe"}}) {
        AccelConfig c;
        c.params[key] = value;
        EXPECT_THROW(build_accel("grid-nested", scene, c), std::invalid_argument) << key << "=" << value;
    }
}

TEST(IrregularGrid, RefinedBaseFollowsASmallObjectInAHugeRoom) {
    // Without octants the sphere at S = 1,000 falls into a few base cells of
    // one top cell and a ray tests thousands of triangles; with them the
    // base cells fit the sphere and a ray tests a few dozen. (With the
    // room's floor and walls in the cells, large=cells: set apart, the top
    // grid lies over the sphere alone; the last lines check that too.)
    const Scene scene = builtin_scene("stadium-1000");
    const auto rays = rays_at_object(scene, test::scaled(1000), 4);
    IrregularGrid::Config uniform, octants;
    uniform.refine_depth = 0;
    uniform.large_apart = octants.large_apart = false;
    const IrregularGrid flat(scene, uniform), refined(scene, octants);
    EXPECT_EQ(stat_figure(flat.stats(), "octant_splits"), 0.0);
    EXPECT_GT(stat_figure(refined.stats(), "octant_splits"), 0.0);
    const double before = triangles_per_ray(flat, rays), after = triangles_per_ray(refined, rays);
    EXPECT_GT(before, 1000.0);
    EXPECT_LT(after, 100.0);
    test::expect_agrees_with_brute_force(refined, scene, rays, "stadium-1000");
    uniform.large_apart = true;
    const IrregularGrid apart(scene, uniform);
    EXPECT_LT(triangles_per_ray(apart, rays), 100.0);
    test::expect_agrees_with_brute_force(apart, scene, rays, "stadium-1000");
}

TEST(IrregularGrid, RefinedBaseAgreesWithBruteForceInAHugeRoom) {
    const Scene scene = builtin_scene("stadium-100000-teapot");
    const IrregularGrid grid(scene, {});
    EXPECT_GT(stat_figure(grid.stats(), "octant_splits"), 0.0);
    auto rays = rays_at_object(scene, test::scaled(3000), 5);
    std::mt19937 rng(6);
    std::uniform_real_distribution<float> u(-1, 1);
    for (size_t i = 0; i < test::scaled(1000); ++i)
        rays.push_back({{50000.0f * u(rng), 0.0f, -49999.0f}, 0, {0.001f * u(rng), 0.0f, 1.0f}, 1e30f});
    test::expect_agrees_with_brute_force(grid, scene, rays, "stadium-100000-teapot");
}

TEST(IrregularGrid, RefinedBaseIsTheSameForOneAndTwoThreads) {
    const Scene scene = builtin_scene("stadium-1000-bunny");
    std::unique_ptr<IrregularGrid> one, two;
    with_threads(1, [&] { one = std::make_unique<IrregularGrid>(scene, IrregularGrid::Config{}); });
    with_threads(2, [&] { two = std::make_unique<IrregularGrid>(scene, IrregularGrid::Config{}); });
    ASSERT_GT(stat_figure(one->stats(), "octant_splits"), 0.0);
    ASSERT_EQ(one->cells().size(), two->cells().size());
    for (size_t i = 0; i < one->cells().size(); ++i) {
        const auto &a = one->cells()[i], &b = two->cells()[i];
        ASSERT_TRUE(a.lo == b.lo && a.hi == b.hi && a.begin == b.begin && a.end == b.end) << "cell " << i;
    }
    EXPECT_EQ(one->refs(), two->refs());
}

TEST(IrregularGrid, OctantsStopWhereTheyDoNotSeparateTriangles) {
    // 1,000 copies of one small triangle: every octant that holds one holds
    // all, so splitting never reduces a cell's count; the refinement stops
    // at the precision and level caps with its references bounded.
    Scene copies;
    for (int i = 0; i < 1000; ++i) copies.add_triangle({0.1f, 0.2f, 0.3f}, {0.13f, 0.24f, 0.32f}, {0.15f, 0.21f, 0.36f});
    copies.add_triangle({-100, -100, -100}, {100, -100, -100}, {0, 100, 100});
    const IrregularGrid grid(copies, {});
    EXPECT_LE(double(grid.refs().size()), IrregularGrid::Config{}.reference_budget * double(copies.size()));
    EXPECT_LE(double(grid.memory_bytes()), 4096.0 * double(copies.size()));
}

TEST(IrregularGrid, RejectsBadRefinementParameters) {
    const Scene scene = test::random_triangles(10, 1);
    for (auto [key, value] : std::vector<std::pair<std::string, std::string>>{
             {"refine_depth", "21"}, {"refine_depth", "-1"}, {"refine_leaf", "0"}, {"refine_leaf", "nan"}}) {
        AccelConfig c;
        c.params[key] = value;
        EXPECT_THROW(build_accel("grid-irregular", scene, c), std::invalid_argument) << key << "=" << value;
    }
}

TEST(StadiumScene, EveryGridBuildsWithinTheBuildBoundsAtEveryRoomSize) {
    // The bounds of build_bounds_test.cpp: 4 kB per triangle and 4 MB, 10 s a build (release).
    for (const char* name : {"stadium-10", "stadium-1000", "stadium-100000"}) {
        const Scene scene = builtin_scene(name);
        for (const char* grid : {"grid", "grid2", "grid-irregular", "grid-nested"}) {
            const auto accel = build_accel(grid, scene);
            EXPECT_LE(double(accel->memory_bytes()), 4096.0 * double(scene.size()) + double(4 << 20))
                << grid << " " << name;
            EXPECT_LE(accel->stats().build_ms, 10e3) << grid << " " << name;
        }
    }
}

TEST(TwoLevelGrid, LeafGridsOverTheirTrianglesOrOverTheWholeCell) {
    // A sphere on the floor of a room 1,000 times its size: over the whole
    // top cell (the paper) the sphere falls into a few leaf cells; over the
    // part the cell's triangles occupy it gets the cell's resolution.
    const Scene scene = builtin_scene("stadium-1000");
    TwoLevelGrid::Config paper;
    paper.fit_leaf_bounds = false;
    const TwoLevelGrid fitted(scene, {}), whole(scene, paper);
    for (size_t c = 0; c < whole.top_cells().size(); ++c) {
        const GridFrame& f = whole.top_cells()[c].frame;
        const int x = int(c % size_t(whole.top_frame().res[0])),
                  y = int(c / size_t(whole.top_frame().res[0]) % size_t(whole.top_frame().res[1])),
                  z = int(c / (size_t(whole.top_frame().res[0]) * size_t(whole.top_frame().res[1])));
        ASSERT_EQ(f.lo, whole.top_frame().cell_box(x, y, z).lo);
    }
    const auto rays = rays_at_object(scene, test::scaled(2000), 4);
    EXPECT_LT(2 * triangles_per_ray(fitted, rays), triangles_per_ray(whole, rays));
}
