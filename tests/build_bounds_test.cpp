// Build bounds: every registered structure, at every quality preset, builds
// every adversarial scene and a few pathological ones (1,000 copies of one
// triangle, 2,000 overlapping triangles in one plane, a 100,000-triangle
// flat grid of tiny triangles, a scene of zero-area triangles only) within
// a bound on time and on memory. The bounds are generous on purpose: they
// catch a build that never stops subdividing (references multiplying with
// depth, gigabytes for a few hundred triangles), not a slow one.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "adversarial_scenes.h"
#include "raysift/accel/accel.h"
#include "accel/grid/grid_frame.h"
#include "accel/grid/irregular_grid.h"
#include "accel/grid/two_level_grid.h"
#include "accel/grid/uniform_grid.h"
#include "accel/kdtree/sah_builder.h"
#include "accel/kdtree/simple_builder.h"
#include "accel/octree/octree.h"
#include "test_support.h"
#include "geometry/watertight.h"

using namespace raysift;
using namespace raysift::grid;
using raysift::octree::Octree;
using namespace raysift::test;

namespace {

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
#else
constexpr bool kSanitized = false;
#endif

/// Seconds one build may take. The slowest build of a shared structure on
/// these scenes takes well under a second in release; AddressSanitizer and
/// UBSan (-O1) run five to ten times slower.
constexpr double kBuildSeconds = kSanitized ? 60.0 : 10.0;
/// memory_bytes() may be at most kBytesPerTriangle per triangle plus
/// kFixedBytes. The structures hold 50 to 150 bytes per triangle on the
/// shared scenes; a runaway build holds megabytes per triangle.
constexpr double kBytesPerTriangle = 4096;
/// A structure's fixed part: a grid's minimum cells, Embree's first allocation block.
constexpr double kFixedBytes = 4 << 20;

struct BoundScene {
    std::string name;
    Scene scene;
};

/// n copies of one triangle, each with its own vertices.
Scene identical_copies(size_t n) {
    Scene s;
    for (size_t i = 0; i < n; ++i) s.add_triangle({0.1f, 0.2f, 0.3f}, {1.3f, 0.4f, 0.2f}, {0.5f, 1.1f, 0.6f});
    return s;
}

/// n large triangles in the plane z = 0.5, overlapping each other many times over.
Scene coplanar_overlapping(size_t n) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> pos(-1, 1);
    Scene s;
    for (size_t i = 0; i < n; ++i)
        s.add_triangle({pos(rng), pos(rng), 0.5f}, {pos(rng), pos(rng), 0.5f}, {pos(rng), pos(rng), 0.5f});
    return s;
}

/// About n tiny triangles in the plane y = 0, one per cell of a square lattice.
Scene flat_dense_grid(size_t n) {
    const int side = std::max(1, int(std::sqrt(double(n))));
    Scene s;
    for (int i = 0; i < side; ++i)
        for (int j = 0; j < side; ++j) {
            const float x = float(i), z = float(j);
            s.add_triangle({x, 0, z}, {x + 0.25f, 0, z}, {x, 0, z + 0.25f});
        }
    return s;
}

/// n zero-area triangles: collinear, with two equal vertices, and single points.
Scene all_degenerate(size_t n) {
    std::mt19937 rng(8);
    std::uniform_int_distribution<int> c(-20, 20);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 p{float(c(rng)), float(c(rng)), float(c(rng))};
        const Vec3 d{float(c(rng) % 4), float(c(rng) % 4), float(c(rng) % 4)};
        if (i % 3 == 0) s.add_triangle(p, p + d, p + d * 2);
        if (i % 3 == 1) s.add_triangle(p, p, p + d);
        if (i % 3 == 2) s.add_triangle(p, p, p);
    }
    return s;
}

/// The adversarial cases' scenes and the pathological ones, made once.
const std::vector<BoundScene>& bound_scenes() {
    static const std::vector<BoundScene> scenes = [] {
        std::vector<BoundScene> out;
        for (auto& c : adversarial_cases()) out.push_back({c.name, std::move(c.scene)});
        out.push_back({"1000-identical", identical_copies(1000)});
        out.push_back({"2000-coplanar-overlapping", coplanar_overlapping(2000)});
        out.push_back({"flat-dense-grid", flat_dense_grid(scaled(100000))});
        out.push_back({"2000-degenerate", all_degenerate(2000)});
        return out;
    }();
    return scenes;
}

/// The costliest build seen: its figure, scene and preset.
struct Costliest {
    double value = 0;
    std::string where;

    void offer(double v, const std::string& scene, Quality q) {
        if (v > value) value = v, where = scene + " " + to_string(q);
    }
};

class BuildBounds : public ::testing::TestWithParam<RegistryVariant> {};

/// Every variant of every structure; a default configuration at every quality preset.
TEST_P(BuildBounds, EveryPresetBuildsEveryHardSceneWithinTimeAndMemory) {
    const AccelInfo& info = *GetParam().info;
    std::vector<Quality> qualities{GetParam().variant->config.quality};
    if (GetParam().is_default()) qualities = {Quality::low, Quality::medium, Quality::high};
    Costliest slowest, largest;
    for (const BoundScene& bs : bound_scenes())
        for (Quality q : qualities) {
            SCOPED_TRACE(bs.name + ", quality " + to_string(q));
            const auto start = std::chrono::steady_clock::now();
            AccelConfig config = GetParam().variant->config;
            config.quality = q;
            const auto accel = build_accel(info.name, bs.scene, config);
            const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            const double n = double(bs.scene.size()), bytes = double(accel->memory_bytes());
            EXPECT_LE(seconds, kBuildSeconds) << info.name << " builds " << bs.name << " (" << n << " triangles)";
            EXPECT_LE(bytes, kBytesPerTriangle * n + kFixedBytes)
                << info.name << " holds " << bytes / n << " bytes per triangle on " << bs.name;
            slowest.offer(seconds, bs.name, q);
            largest.offer(bytes / n, bs.name, q);
        }
    std::printf("[ bounds   ] %s: slowest build %.3f s (%s), most memory %.0f bytes per triangle (%s)\n",
                GetParam().label().c_str(), slowest.value, slowest.where.c_str(), largest.value, largest.where.c_str());
    RecordProperty("slowest_build_s", std::to_string(slowest.value));
    RecordProperty("most_bytes_per_triangle", std::to_string(largest.value));
}

INSTANTIATE_TEST_SUITE_P(Registry, BuildBounds, ::testing::ValuesIn(registry_variants()), variant_param_name);

const Scene& bound_scene(const std::string& name) {
    for (const BoundScene& bs : bound_scenes())
        if (bs.name == name) return bs.scene;
    throw std::invalid_argument("no bound scene " + name);
}

// The reference budgets that keep the builds bounded: each holds, and it is
// what stops the build on the scenes that broke it.
TEST(ReferenceBudget, OctreeHoldsAtMostItsBudgetAndTheBudgetDecides) {
    for (const char* name : {"pow2-stacked-quads", "far-sphere-poles", "fans", "lane-stress"}) {
        const Scene& scene = bound_scene(name);
        std::vector<size_t> refs;
        for (double budget : {4.0, 32.0}) {
            Octree::Config c;
            c.reference_budget = budget;
            const Octree tree(scene, c);
            EXPECT_LE(double(tree.refs().size()), budget * double(scene.size())) << name << " budget " << budget;
            refs.push_back(tree.refs().size());
        }
        EXPECT_LT(refs[0], refs[1]) << name << ": a smaller budget must stop the build earlier";
    }
}

TEST(ReferenceBudget, OctreeLeavesStacksOfCoplanarQuadsUnsplit) {
    // Sixteen copies of the unit square in z = 0 and sixteen in z = 1, the
    // bounds' faces: every split puts each quad into the four children along
    // its face, four references per triangle, which the surface area
    // heuristic refuses (the children would do the same forever).
    Scene scene;
    for (float z : {0.0f, 1.0f})
        for (int k = 0; k < 16; ++k) {
            scene.add_triangle({0, 0, z}, {1, 0, z}, {1, 1, z});
            scene.add_triangle({0, 0, z}, {1, 1, z}, {0, 1, z});
        }
    const Octree tree(scene, {});
    EXPECT_EQ(tree.nodes().size(), 1u);
    EXPECT_EQ(tree.refs().size(), scene.size());
}

TEST(ReferenceBudget, KdTreesHoldAtMostTheirBudget) {
    for (const char* name : {"slivers", "pow2-stacked-quads", "2000-coplanar-overlapping", "lane-stress"}) {
        const Scene& scene = bound_scene(name);
        const double n = double(scene.size());
        for (auto split : {kdtree::SimpleBuildConfig::Split::median, kdtree::SimpleBuildConfig::Split::middle}) {
            kdtree::SimpleBuildConfig c;
            c.split = split;
            c.reference_budget = 8;
            EXPECT_LE(double(kdtree::build_simple(scene, c).refs.size()), 8 * n) << name;
        }
        kdtree::SahBuildConfig sah;
        sah.reference_budget = 8;
        EXPECT_LE(double(kdtree::build_sah(scene, sah).refs.size()), 8 * n) << name;
    }
}

TEST(ReferenceBudget, GridResolutionShrinksOnlyWhereTheBudgetIsExceeded) {
    std::vector<Triangle> copies(1000, Triangle{{0.1f, 0.2f, 0.3f}, {1.3f, 0.4f, 0.2f}, {0.5f, 1.1f, 0.6f}});
    const BBox box = grid_bounds(copies[0].bbox());
    const auto res = grid_resolution(box, 1000, 4);
    const double budget = 16 * 1000;
    EXPECT_GT(double(bounding_box_references(GridFrame::over(box, res), copies)), budget);
    const auto fitted = fit_resolution_to_budget(box, res, budget, copies);
    EXPECT_LE(double(bounding_box_references(GridFrame::over(box, fitted), copies)), budget);
    EXPECT_LT(size_t(fitted[0]) * fitted[1] * fitted[2], size_t(res[0]) * res[1] * res[2]);
    // Small triangles spread out: the density rule's resolution stands.
    const Scene spread = random_triangles(5000, 3, -1, 1, 0.02f);
    std::vector<Triangle> small(spread.size());
    for (size_t i = 0; i < spread.size(); ++i) small[i] = spread.triangle(i);
    const BBox b = grid_bounds(spread.bounds());
    const auto r = grid_resolution(b, 5000, 4);
    EXPECT_EQ(fit_resolution_to_budget(b, r, 16 * 5000, small), r);
}

TEST(ReferenceBudget, GridsHoldAtMostTheirBudget) {
    for (const char* name : {"1000-identical", "2000-coplanar-overlapping", "pow2-stacked-quads"}) {
        const Scene& scene = bound_scene(name);
        const double n = double(scene.size());
        UniformGrid::Config u;
        u.reference_budget = 4;
        EXPECT_LE(double(UniformGrid(scene, u).refs().size()), 4 * n) << name;
        TwoLevelGrid::Config t;
        t.reference_budget = 4;
        EXPECT_LE(double(TwoLevelGrid(scene, t).refs().size()), 4 * n) << name;
        IrregularGrid::Config g;
        g.reference_budget = 4;
        EXPECT_LE(double(IrregularGrid(scene, g).refs().size()), 4 * n) << name;
    }
}

// The pathological scenes are what their names say.
TEST(BuildBoundsScenes, PathologicalScenesAreAsNamed) {
    for (const BoundScene& bs : bound_scenes()) {
        size_t zero_area = 0;
        for (size_t i = 0; i < bs.scene.size(); ++i) {
            const Triangle t = bs.scene.triangle(i);
            zero_area += is_degenerate(t.v0, t.v1, t.v2);
        }
        const BBox b = bs.scene.bounds();
        if (bs.name == "2000-degenerate") {
            EXPECT_EQ(zero_area, bs.scene.size());
        } else if (bs.name == "1000-identical") {
            EXPECT_EQ(b, bs.scene.triangle(0).bbox());
        } else if (bs.name == "2000-coplanar-overlapping") {
            EXPECT_EQ(b.lo.z, b.hi.z);
        } else if (bs.name == "flat-dense-grid") {
            EXPECT_EQ(b.lo.y, b.hi.y);
            EXPECT_GE(double(bs.scene.size()), 0.99 * double(scaled(100000)));
        }
    }
}

}  // namespace
