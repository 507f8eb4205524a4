// A render cut into work: the work queue hands units out on demand and
// takes back a unit whose worker fell silent; tiles rendered apart and
// joined are the image rendered whole, bit for bit; an animation's frames
// see their slices of time and a restarted animation renders only what is
// missing; and, in a build with MPI, `mpirun -np N raysift render` gives
// the single process's image for 1, 2 and 4 ranks, survives a rank that
// hangs and reports one that dies.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "command_runner.h"
#include "raysift/accel/accel.h"
#include "raysift/render/integrator.h"
#include "raysift/render/render_job.h"
#include "raysift/render/world.h"

using namespace raysift;
namespace fs = std::filesystem;

namespace {

TEST(WorkQueue, HandsOutEveryUnitOnceInOrder) {
    WorkQueue queue(3, 10);
    EXPECT_EQ(queue.next(0, 0), 0u);
    EXPECT_EQ(queue.next(1, 0), 1u);
    EXPECT_EQ(queue.next(0, 0), 2u);
    EXPECT_FALSE(queue.next(1, 0));  // all handed out: ask again later
    EXPECT_FALSE(queue.done());
    EXPECT_TRUE(queue.complete(1));
    EXPECT_TRUE(queue.complete(0));
    EXPECT_TRUE(queue.complete(2));
    EXPECT_TRUE(queue.done());
    EXPECT_TRUE(queue.expire(1e9).empty());
}

TEST(WorkQueue, ASilentWorkersUnitGoesToTheNextAndItGetsNoMore) {
    WorkQueue queue(2, 5);
    EXPECT_EQ(queue.next(1, 0), 0u);
    EXPECT_EQ(queue.next(2, 1), 1u);
    EXPECT_TRUE(queue.expire(4.9).empty());
    EXPECT_TRUE(queue.complete(1));
    const auto lost = queue.expire(5.0);
    ASSERT_EQ(lost.size(), 1u);
    EXPECT_EQ(lost[0].worker, 1);
    EXPECT_EQ(lost[0].unit, 0u);
    EXPECT_TRUE(queue.lost(1));
    EXPECT_FALSE(queue.next(1, 6));  // a lost worker is handed nothing
    EXPECT_EQ(queue.next(2, 6), 0u);
    // The lost worker's late answer counts when it is the first; the second does not.
    EXPECT_TRUE(queue.complete(0));
    EXPECT_FALSE(queue.complete(0));
    EXPECT_TRUE(queue.done());
    EXPECT_EQ(queue.lost_workers(), std::vector<int>{1});
}

TEST(WorkQueue, ALateResultTakesItsUnitOutOfTheQueue) {
    WorkQueue queue(2, 1);
    EXPECT_EQ(queue.next(1, 0), 0u);
    EXPECT_EQ(queue.expire(2).size(), 1u);  // unit 0 is queued again
    EXPECT_TRUE(queue.complete(0));         // ... and then its answer arrives
    EXPECT_EQ(queue.next(2, 2), 1u);        // so unit 1 is next, not 0 again
    EXPECT_FALSE(queue.next(2, 2));
}

TEST(WorkQueue, UnitsHandedOutWithoutExpiryNeverTimeOut) {
    WorkQueue queue(1, 1);
    EXPECT_EQ(queue.next(0, 0, /*expires=*/false), 0u);
    EXPECT_TRUE(queue.expire(1e12).empty());
    EXPECT_FALSE(queue.lost(0));
}

TEST(RenderJob, TilesCoverTheFilmOnce) {
    const auto tiles = split_tiles(70, 33, 16);
    EXPECT_EQ(tiles.size(), 5u * 3u);
    std::vector<int> covered(70 * 33, 0);
    for (const PixelRect& t : tiles)
        for (int y = t.y0; y < t.y1; ++y)
            for (int x = t.x0; x < t.x1; ++x) ++covered[size_t(y * 70 + x)];
    for (int c : covered) EXPECT_EQ(c, 1);
    EXPECT_THROW(split_tiles(8, 8, 0), std::invalid_argument);
}

TEST(RenderJob, FramesSliceTheShutterAndNumberTheirPaths) {
    Camera camera;
    camera.shutter_open = 0.25f;
    camera.shutter_close = 0.75f;
    const auto frames = animation_frames("out/f-###.exr", 4, 1, 3, camera);
    ASSERT_EQ(frames.size(), 3u);
    EXPECT_EQ(frames[0].index, 1);
    EXPECT_EQ(frames[0].path, "out/f-001.exr");
    EXPECT_EQ(frames[2].path, "out/f-003.exr");
    EXPECT_FLOAT_EQ(frames[0].shutter_open, 0.25f + 0.0625f);
    EXPECT_FLOAT_EQ(frames[0].shutter_close, 0.25f + 0.1875f);
    EXPECT_EQ(animation_frames("one.png", 1, 0, 0, camera)[0].path, "one.png");
    EXPECT_EQ(animation_frames("f-#.png", 12, 11, 11, camera)[0].path, "f-11.png");  // wider than its run
    EXPECT_THROW(animation_frames("no-number.png", 2, 0, 1, camera), std::invalid_argument);
    EXPECT_THROW(animation_frames("f-#.png", 4, 2, 4, camera), std::invalid_argument);
    EXPECT_THROW(animation_frames("f-#.png", 4, 3, 2, camera), std::invalid_argument);
}

// The property every distributed render rests on: a pixel's value depends on
// the pixel, the seed and the options only.
TEST(RenderJob, TilesRenderedApartJoinIntoTheWholeImage) {
    for (const char* name : {"builtin:cornell-glossy", "builtin:motion"}) {
        SCOPED_TRACE(name);
        World world = load_world(name);
        world.camera.width = 45;
        world.camera.height = 31;
        const auto accel = build_accel(world.scene.moving() ? "motion-bvh" : "bvh8", world.scene);
        IntegratorOptions options;
        options.integrator = IntegratorKind::path;
        options.spp = 2;
        const FloatImage whole = render_world(world, *accel, options).image;
        FloatImage joined(45, 31);
        for (const PixelRect& tile : split_tiles(45, 31, 16)) {
            options.region = tile;
            const FloatImage part = render_world(world, *accel, options).image;
            ASSERT_EQ(part.width, tile.width());
            ASSERT_EQ(part.height, tile.height());
            place_tile(joined, tile, part);
        }
        ASSERT_EQ(joined.pixels.size(), whole.pixels.size());
        EXPECT_EQ(0, std::memcmp(joined.pixels.data(), whole.pixels.data(), whole.pixels.size() * sizeof(Vec3)));
        options.region = {40, 0, 46, 8};  // past the film's right edge
        EXPECT_THROW(render_world(world, *accel, options), std::invalid_argument);
    }
}

/// A scratch folder per test and the command line, run directly or under mpirun.
class RenderFarm : public ::testing::Test {
protected:
    void SetUp() override {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        dir_ =
            fs::temp_directory_path() / ("raysift_farm_" + std::string(info->name()) + "_" + std::to_string(getpid()));
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    test::Outcome raysift(const std::string& args) const {
        return test::run_captured(std::string("'") + RAYSIFT_CLI_PATH + "' " + args, dir_);
    }

#ifdef RAYSIFT_MPIEXEC
    /// `raysift ARGS` on `ranks` ranks of one thread each; `environment` goes before mpirun.
    test::Outcome over_ranks(int ranks, const std::string& args, const std::string& environment = "") const {
        // Open MPI refuses root without these; leak checking would report MPI's own allocations.
        const std::string env =
            "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
            "ASAN_OPTIONS=detect_leaks=0 " +
            environment;
        // Open MPI 4.1's launcher has been seen to hang at its own teardown after a rank was ended
        // (every rank gone): the timeout bounds that, the assertions judge raysift.
        return test::run_captured(env + " timeout -k 5 60 '" + RAYSIFT_MPIEXEC + "' --oversubscribe -np " +
                                      std::to_string(ranks) + " '" + RAYSIFT_CLI_PATH + "' " + args + " --threads 1",
                                  dir_);
    }
#endif

    fs::path dir_;
};

const std::string kRender = "render builtin:cornell-glossy --integrator path --spp 2 --res 48x36 ";
const std::string kAnimation = "render builtin:motion --integrator path --spp 2 --res 40x30 --frames 4 ";

TEST_F(RenderFarm, AnAnimationWritesEachFrameAndARestartRendersOnlyTheMissing) {
    const test::Outcome first = raysift(kAnimation + "-o '" + path("f-##.exr") + "'");
    ASSERT_EQ(first.code, 0) << first.err;
    std::set<std::string> distinct;
    for (int f = 0; f < 4; ++f) distinct.insert(test::slurp(path("f-0" + std::to_string(f) + ".exr")));
    EXPECT_EQ(distinct.size(), 4u) << "each frame sees its own slice of the motion";
    const std::string kept = test::slurp(path("f-01.exr"));
    fs::remove(path("f-02.exr"));
    const test::Outcome again = raysift(kAnimation + "-o '" + path("f-##.exr") + "'");
    ASSERT_EQ(again.code, 0) << again.err;
    const auto record = nlohmann::json::parse(again.out);
    EXPECT_EQ(record["frames_written"], 1);
    EXPECT_EQ(record["frames_skipped"], 3);
    EXPECT_TRUE(distinct.count(test::slurp(path("f-02.exr")))) << "the redone frame is the frame it was";
    EXPECT_EQ(test::slurp(path("f-01.exr")), kept);
}

TEST_F(RenderFarm, BadAnimationFlagsAreOneLineErrors) {
    for (const std::string& flags :
         {std::string("--frames 3 -o '" + path("no-number.png") + "'"),
          std::string("--frames 3 --frame-range 2:7 -o '" + path("f-#.png") + "'"),
          std::string("--frames 3 --frame-range two -o '" + path("f-#.png") + "'"),
          std::string("--frames 3 --dump-rays '" + path("rays") + "' -o '" + path("f-#.png") + "'")}) {
        SCOPED_TRACE(flags);
        const test::Outcome r = raysift(kRender + flags);
        EXPECT_NE(r.code, 0);
        EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;
        EXPECT_EQ(r.err.rfind("raysift render: error: ", 0), 0u) << r.err;
    }
}

/// Whether `raysift compare A B` finds every ray agreeing.
void expect_same_hits(const test::Outcome& compare) {
    ASSERT_EQ(compare.code, 0) << compare.err;
    const auto record = nlohmann::json::parse(compare.out);
    EXPECT_EQ(record["agree"], record["rays"]) << compare.out;
}

TEST_F(RenderFarm, APartitionedTraceInOneProcessGivesTheWholeScenesHits) {
    ASSERT_EQ(raysift("rays builtin:random-2000 --res 40x30 -o '" + path("rays") + "'").code, 0);
    for (const char* kind : {"primary", "diffuse"}) {
        const std::string rays = "'" + path("rays/" + std::string(kind) + ".rays") + "'";
        ASSERT_EQ(
            raysift("trace builtin:random-2000 " + rays + " --accel brute-force -o '" + path("whole.hits") + "'").code,
            0);
        const test::Outcome parts = raysift("trace builtin:random-2000 " + rays + " --accel bvh8 --partitions 5 -o '" +
                                            path("parts.hits") + "'");
        ASSERT_EQ(parts.code, 0) << parts.err;
        const auto record = nlohmann::json::parse(parts.out);
        EXPECT_EQ(record["parts"].size(), 5u);
        // Every ray that hits was traced in at least one region; one that meets no region's box in none.
        const double rays_traced = record["rays"].get<double>();
        EXPECT_GE(record["visits_per_ray"].get<double>() * rays_traced + 0.5, record["hits"].get<double>());
        expect_same_hits(raysift("compare '" + path("whole.hits") + "' '" + path("parts.hits") + "'"));
    }
}

#ifdef RAYSIFT_MPIEXEC

TEST_F(RenderFarm, ADataParallelTraceOverTwoAndFourRanksGivesTheWholeScenesHits) {
    ASSERT_EQ(raysift("rays builtin:random-2000 --res 40x30 -o '" + path("rays") + "'").code, 0);
    const std::string rays = "'" + path("rays/diffuse.rays") + "'";
    ASSERT_EQ(
        raysift("trace builtin:random-2000 " + rays + " --accel brute-force -o '" + path("whole.hits") + "'").code, 0);
    for (int ranks : {2, 4}) {
        SCOPED_TRACE(ranks);
        const test::Outcome r =
            over_ranks(ranks, "trace builtin:random-2000 " + rays + " --accel bvh8 -o '" + path("ranks.hits") + "'");
        ASSERT_EQ(r.code, 0) << r.err;
        const auto record = nlohmann::json::parse(r.out);  // one record, from rank 0
        ASSERT_EQ(record["ranks"].size(), size_t(ranks));
        uint64_t triangles = 0;
        for (const auto& rank : record["ranks"]) triangles += rank["triangles"].get<uint64_t>();
        EXPECT_GE(triangles, 2000u);  // each rank holds its region's triangles only
        EXPECT_LT(record["ranks"][0]["triangles"].get<uint64_t>(), 2000u);
        expect_same_hits(raysift("compare '" + path("whole.hits") + "' '" + path("ranks.hits") + "'"));
    }
}

TEST_F(RenderFarm, OneTwoAndFourRanksGiveTheSingleProcessImage) {
    const test::Outcome alone = raysift(kRender + "-o '" + path("alone.exr") + "'");
    ASSERT_EQ(alone.code, 0) << alone.err;
    const std::string expected = test::slurp(path("alone.exr"));
    for (int ranks : {1, 2, 4}) {
        SCOPED_TRACE(ranks);
        const std::string out = path("ranks" + std::to_string(ranks) + ".exr");
        const test::Outcome r = over_ranks(ranks, kRender + "--tile 8 -o '" + out + "'");
        ASSERT_EQ(r.code, 0) << r.err;
        EXPECT_EQ(test::slurp(out), expected);
        const auto record = nlohmann::json::parse(r.out);  // one summary, from rank 0
        ASSERT_EQ(record["ranks"].size(), size_t(ranks));
        uint64_t units = 0;
        for (const auto& rank : record["ranks"]) units += rank["units"].get<uint64_t>();
        EXPECT_EQ(units, 6u * 5u);  // 48x36 in 8x8 tiles, each rendered once
        EXPECT_EQ(record["rays"], nlohmann::json::parse(alone.out)["rays"]);
    }
}

TEST_F(RenderFarm, AHungRankIsReportedAndItsTilesAreRedone) {
    const test::Outcome alone = raysift(kRender + "-o '" + path("alone.exr") + "'");
    ASSERT_EQ(alone.code, 0) << alone.err;
    const test::Outcome r =
        over_ranks(3, kRender + "--tile 8 --rank-timeout 1 -o '" + path("hung.exr") + "'", "RAYSIFT_FAULT=hang:1:0");
    EXPECT_NE(r.code, 0) << "a lost rank is an error";  // the launcher's status for the rank it ended
    EXPECT_NE(r.err.find("rank 1 held tile"), std::string::npos) << r.err;
    EXPECT_EQ(test::slurp(path("hung.exr")), test::slurp(path("alone.exr"))) << "the others finished the image";
}

TEST_F(RenderFarm, ADeadRankStopsTheJobLeavingOnlyWholeFramesAndARestartFinishes) {
    const test::Outcome alone = raysift(kAnimation + "-o '" + path("alone-##.exr") + "'");
    ASSERT_EQ(alone.code, 0) << alone.err;
    const std::string frames = "--tile 8 -o '" + path("f-##.exr") + "'";
    const test::Outcome died = over_ranks(2, kAnimation + frames, "RAYSIFT_FAULT=die:1:0");
    EXPECT_NE(died.code, 0);
    EXPECT_NE(died.err.find("frames already written are whole"), std::string::npos) << died.err;
    for (const auto& entry : fs::directory_iterator(dir_))
        EXPECT_EQ(entry.path().filename().string().find(".partial"), std::string::npos) << entry.path();
    int kept = 0;
    for (int f = 0; f < 4; ++f) {
        const std::string name = "f-0" + std::to_string(f) + ".exr";
        if (!fs::exists(path(name))) continue;
        ++kept;
        EXPECT_EQ(test::slurp(path(name)), test::slurp(path("alone-0" + std::to_string(f) + ".exr"))) << name;
    }
    EXPECT_LT(kept, 4) << "the job was stopped before the end";
    const test::Outcome again = over_ranks(2, kAnimation + frames);
    ASSERT_EQ(again.code, 0) << again.err;
    EXPECT_EQ(nlohmann::json::parse(again.out)["frames_skipped"], kept);
    for (int f = 0; f < 4; ++f)
        EXPECT_EQ(test::slurp(path("f-0" + std::to_string(f) + ".exr")),
                  test::slurp(path("alone-0" + std::to_string(f) + ".exr")));
}

#endif

}  // namespace
