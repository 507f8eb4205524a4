// The renderer: images have the camera's size, every mode is deterministic
// for any thread count, misses show the background, and the heatmap shows
// the cost a structure saves: brute force is brighter than any structure.
// End to end, `raysift render --integrator` writes its image (PNG or
// OpenEXR), its ray dumps and a summary whose counts add up, and refuses
// bad flags with one line on stderr.
#include "raysift/render/render.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "raysift/accel/brute_force.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "raysift/render/image.h"
#include "test_support.h"

using namespace raysift;

namespace {

/// A wall of two triangles across z = 0 in front of a camera on the +z axis.
Scene wall(float half) {
    Scene s;
    s.name = "wall";
    s.add_triangle({-half, -half, 0}, {half, -half, 0}, {half, half, 0});
    s.add_triangle({-half, -half, 0}, {half, half, 0}, {-half, half, 0});
    return s;
}

Camera camera_on_z(int w, int h) {
    Camera c;
    c.view = View{{0, 0, 5}, {0, 0, 0}, {0, 1, 0}, 40};
    c.width = w;
    c.height = h;
    return c;
}

const uint8_t* pixel(const Image& img, int x, int y) {
    return &img.rgb[(size_t(y) * img.width + x) * 3];
}

double mean_brightness(const Image& img) {
    double sum = 0;
    for (uint8_t b : img.rgb) sum += b;
    return sum / double(img.rgb.size());
}

/// Brute force behind a structure that says it cannot count: the heatmap must time it.
class UncountedTracer final : public Accel {
public:
    explicit UncountedTracer(const Scene& scene) : inner_(scene) {}
    bool counts_traversal() const override { return false; }
    uint64_t memory_bytes() const override { return inner_.memory_bytes(); }

protected:
    void trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters*) const override {
        inner_.trace(query, rays, hits);
    }

private:
    BruteForce inner_;
};

/// The first raysift structure (not a reference) that reports traversal counters, or "".
std::string counting_structure(const Scene& scene) {
    for (const auto& info : accel_registry())
        if (!info.reference && build_accel(info.name, scene)->counts_traversal()) return info.name;
    return "";
}

}  // namespace

TEST(Render, EveryModeGivesAnImageOfTheCameraSize) {
    Scene scene = test::random_triangles(200, 7);
    BruteForce accel(scene);
    for (RenderMode mode : {RenderMode::eyelight, RenderMode::normals, RenderMode::ao, RenderMode::heatmap}) {
        RenderOptions options;
        options.mode = mode;
        RenderResult r = render(scene, accel, camera_on_z(37, 23), options);
        EXPECT_EQ(r.image.width, 37);
        EXPECT_EQ(r.image.height, 23);
        EXPECT_EQ(r.image.rgb.size(), size_t(37 * 23 * 3));
    }
}

TEST(Render, EyelightShowsTheWallBrightAndMissesDark) {
    Scene scene = wall(1.0f);
    BruteForce accel(scene);
    RenderResult r = render(scene, accel, camera_on_z(64, 48), {});
    const uint8_t* centre = pixel(r.image, 32, 24);
    const uint8_t* corner = pixel(r.image, 0, 0);
    EXPECT_GT(centre[0], 200);  // facing the camera: |cos| near 1
    EXPECT_LT(corner[0], 80);   // the wall covers only the middle of the view
    EXPECT_EQ(centre[0], centre[1]);
    EXPECT_EQ(centre[1], centre[2]);  // eye light is grey
}

TEST(Render, NormalsFaceTheViewer) {
    Scene scene = wall(1.0f);
    BruteForce accel(scene);
    RenderOptions options;
    options.mode = RenderMode::normals;
    RenderResult r = render(scene, accel, camera_on_z(32, 32), options);
    const uint8_t* centre = pixel(r.image, 16, 16);
    EXPECT_NEAR(centre[0], 128, 1);
    EXPECT_NEAR(centre[1], 128, 1);
    EXPECT_EQ(centre[2], 255);  // normal (0, 0, 1), towards the camera at +z
}

TEST(Render, AmbientOcclusionDarkensACornerMoreThanAnOpenWall) {
    Scene open = wall(1.0f);
    Scene corner = wall(1.0f);
    // A second wall at right angles, along the left edge of the first.
    corner.add_triangle({-0.2f, -1, 0}, {-0.2f, 1, 0}, {-0.2f, 1, 1});
    corner.add_triangle({-0.2f, -1, 0}, {-0.2f, 1, 1}, {-0.2f, -1, 1});
    RenderOptions options;
    options.mode = RenderMode::ao;
    options.ao_samples = 64;
    const Camera cam = camera_on_z(64, 64);
    RenderResult a = render(open, BruteForce(open), cam, options);
    RenderResult b = render(corner, BruteForce(corner), cam, options);
    EXPECT_GT(pixel(a.image, 30, 32)[0], pixel(b.image, 30, 32)[0]);  // a little right of the second wall
}

TEST(Render, IsDeterministicForAnyThreadCount) {
    Scene scene = test::random_triangles(500, 3);
    BruteForce accel(scene);
    for (RenderMode mode : {RenderMode::eyelight, RenderMode::ao, RenderMode::heatmap}) {
        RenderOptions options;
        options.mode = mode;
        RenderResult one, all;
        with_threads(1, [&] { one = render(scene, accel, camera_on_z(160, 120), options); });
        all = render(scene, accel, camera_on_z(160, 120), options);
        EXPECT_EQ(one.image.rgb, all.image.rgb) << int(mode);
        EXPECT_EQ(one.heat_mean, all.heat_mean);
    }
}

TEST(Render, BruteForceHeatmapIsBrighterThanAStructures) {
    Scene scene = test::random_triangles(3000, 11);
    const std::string name = counting_structure(scene);
    if (name.empty()) GTEST_SKIP() << "no counting structure registered";
    auto structure = build_accel(name, scene);
    BruteForce brute(scene);
    RenderOptions options;
    options.mode = RenderMode::heatmap;
    options.heat_max = 3000;  // one scale for both, so brightness compares cost
    const Camera cam = camera_on_z(160, 120);
    RenderResult b = render(scene, brute, cam, options), s = render(scene, *structure, cam, options);
    EXPECT_EQ(b.heat_unit, "nodes+triangles");
    EXPECT_DOUBLE_EQ(b.heat_mean, 3000.0);  // brute force tests every triangle for every ray
    EXPECT_LT(s.heat_mean, b.heat_mean) << name;
    EXPECT_GT(mean_brightness(b.image), mean_brightness(s.image)) << name;
}

TEST(Render, HeatmapScaleIsTheNinetyNinthPercentileUnlessGiven) {
    Scene scene = test::random_triangles(100, 5);
    BruteForce accel(scene);
    RenderOptions options;
    options.mode = RenderMode::heatmap;
    EXPECT_DOUBLE_EQ(render(scene, accel, camera_on_z(32, 32), options).heat_max, 100.0);  // every ray costs 100
    options.heat_max = 250;
    EXPECT_DOUBLE_EQ(render(scene, accel, camera_on_z(32, 32), options).heat_max, 250.0);
}

TEST(Render, HeatmapTimesStructuresThatCannotCount) {
    Scene scene = test::random_triangles(300, 9);
    UncountedTracer accel(scene);
    RenderOptions options;
    options.mode = RenderMode::heatmap;
    RenderResult r = render(scene, accel, camera_on_z(64, 48), options);
    EXPECT_EQ(r.heat_unit, "cycles");
    EXPECT_GT(r.heat_mean, 0);
}

TEST(Render, UnknownModeIsRejected) {
    EXPECT_EQ(parse_render_mode("heatmap"), RenderMode::heatmap);
    EXPECT_THROW(parse_render_mode("x-ray"), std::invalid_argument);
}

TEST(Image, WritePngToAMissingFolderNamesThePath) {
    Image img(4, 4);
    const std::string path = (std::filesystem::temp_directory_path() / "raysift-no-such-dir" / "x.png").string();
    try {
        write_png(path, img);
        FAIL() << "no error";
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
}

TEST(Image, SetAppliesGammaAndClamps) {
    Image img(2, 1);
    img.set(0, 0, {0.5f, 2.0f, -1.0f});
    EXPECT_NEAR(img.rgb[0], 186, 1);  // 0.5^(1/2.2) * 255
    EXPECT_EQ(img.rgb[1], 255);
    EXPECT_EQ(img.rgb[2], 0);
    img.set(5, 5, {1, 1, 1});  // off the image: ignored
    EXPECT_EQ(img.rgb.size(), 6u);
}

// ---- raysift render --integrator, end to end ------------------------------------

namespace {

struct CliRun {
    int code = -1;
    std::string out, err;
};

/// Runs `raysift ARGS` with stdout and stderr in files of `dir`.
CliRun run_cli(const std::filesystem::path& dir, const std::string& args) {
    const auto out = dir / "stdout.txt", err = dir / "stderr.txt";
    const std::string cmd =
        std::string("'") + RAYSIFT_CLI_PATH + "' " + args + " >'" + out.string() + "' 2>'" + err.string() + "'";
    const int status = std::system(cmd.c_str());
    CliRun r;
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    auto slurp = [](const std::filesystem::path& p) {
        std::ifstream in(p);
        std::stringstream ss;
        ss << in.rdbuf();
        return ss.str();
    };
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
}

class RenderCli : public ::testing::Test {
protected:
    void SetUp() override {
        dir_ = std::filesystem::temp_directory_path() / ("raysift_render_cli_" + std::to_string(::getpid()));
        std::filesystem::create_directories(dir_);
    }
    void TearDown() override { std::filesystem::remove_all(dir_); }
    std::filesystem::path dir_;
};

}  // namespace

TEST_F(RenderCli, WritesTheImageTheDumpsAndASummary) {
    const auto exr = dir_ / "box.exr", dumps = dir_ / "rays";
    const CliRun r = run_cli(dir_, "render builtin:cornell --integrator path --spp 2 --res 24x16 --max-depth 3 "
                                   "--area-light 278,548,279.5,130,15 --dump-rays '" + dumps.string() +
                                   "' -o '" + exr.string() + "'");
    ASSERT_EQ(r.code, 0) << r.err;
    ASSERT_TRUE(nlohmann::json::accept(r.out)) << r.out;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["integrator"], "path");
    EXPECT_EQ(j["width"], 24);
    uint64_t sum = 0;
    for (const char* kind : {"camera", "light", "glossy", "bounce"}) {
        sum += j["kinds"][kind]["rays"].get<uint64_t>();
        const TimedRays dumped = read_timed_rays((dumps / (std::string(kind) + ".rays")).string());
        EXPECT_LE(dumped.rays.size(), j["kinds"][kind]["rays"].get<uint64_t>()) << kind;
    }
    EXPECT_EQ(sum, j["rays"].get<uint64_t>());
    EXPECT_EQ(j["kinds"]["camera"]["rays"], 24 * 16 * 2);
    EXPECT_EQ(read_timed_rays((dumps / "camera.rays").string()).rays.size(), 24u * 16u);
    const FloatImage img = read_exr(exr.string());
    EXPECT_EQ(img.width, 24);
    EXPECT_EQ(img.height, 16);
    double total = 0;
    for (const Vec3& c : img.pixels) total += c.x;
    EXPECT_GT(total, 0.0);
    // The dumped bounce rays replay through `raysift trace`.
    const CliRun t = run_cli(dir_, "trace builtin:cornell '" + (dumps / "bounce.rays").string() + "' --accel bvh8");
    EXPECT_EQ(t.code, 0) << t.err;
    // ... and through `raysift bench`, one workload per file named by its stem.
    const CliRun b = run_cli(dir_, "bench builtin:cornell --accel bvh8 --repeat 1 --rays '" +
                                       (dumps / "camera.rays").string() + "' '" + (dumps / "light.rays").string() +
                                       "' --json");
    ASSERT_EQ(b.code, 0) << b.err;
    const auto bench = nlohmann::json::parse(b.out.substr(0, b.out.find('\n')));
    EXPECT_EQ(bench["camera_rays"].get<uint64_t>(), 24u * 16u);
    EXPECT_EQ(bench["light_rays"].get<uint64_t>(), read_timed_rays((dumps / "light.rays").string()).rays.size());
    EXPECT_GT(bench["camera_mrays_s"].get<double>(), 0.0);
}

TEST_F(RenderCli, RefusesBadFlagsWithOneLine) {
    const std::string base = "render builtin:cornell --integrator distribution --spp 1 --res 8x8 ";
    const std::string png = (dir_ / "x.png").string();
    for (const std::string& bad : {base + "--integrator bidirectional -o '" + png + "'",
                                   base + "--sampler halton -o '" + png + "'",
                                   base + "--filter mitchell -o '" + png + "'",
                                   base + "--shutter 0.8,0.2 -o '" + png + "'",
                                   base + "--area-light 1,2,3 -o '" + png + "'",
                                   base + "--environment 1,nan,1 -o '" + png + "'",
                                   base + "-o '" + (dir_ / "x.tiff").string() + "'"}) {
        const CliRun r = run_cli(dir_, bad);
        EXPECT_NE(r.code, 0) << bad;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << bad << ": " << r.err;
    }
    const CliRun r = run_cli(dir_, base + "-o '" + (dir_ / "x.tiff").string() + "'");
    EXPECT_NE(r.err.find("x.tiff"), std::string::npos) << r.err;
}
