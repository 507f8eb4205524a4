// The raysift command line, end to end: every subcommand runs on builtin
// scenes and prints valid JSON; rays -> trace -> compare of two tracers
// agree; every --help exits 0; every bad input exits non-zero with exactly
// one line on stderr that names the file.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command_runner.h"
#include "raysift/render/builtin_worlds.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

using raysift::test::Outcome;
using raysift::test::slurp;

/// A scratch folder per test, removed afterwards.
class Cli : public ::testing::Test {
protected:
    void SetUp() override {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        dir_ =
            fs::temp_directory_path() / ("raysift_cli_" + std::string(info->name()) + "_" + std::to_string(getpid()));
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    /// Runs `raysift ARGS` with stdout and stderr captured (both not a terminal).
    Outcome raysift(const std::string& args) const {
        return raysift::test::run_captured(std::string("'") + RAYSIFT_CLI_PATH + "' " + args, dir_);
    }

    /// Every line of stdout as a JSON object.
    static std::vector<json> json_lines(const Outcome& r) {
        std::vector<json> lines;
        std::istringstream in(r.out);
        for (std::string line; std::getline(in, line);) {
            EXPECT_TRUE(json::accept(line)) << "not JSON: " << line;
            if (json::accept(line)) lines.push_back(json::parse(line));
        }
        return lines;
    }

    /// The registered accelerator names, in display order, with whether each is a reference.
    std::vector<std::pair<std::string, bool>> accelerators() const {
        std::vector<std::pair<std::string, bool>> names;
        for (const json& j : json_lines(raysift("list --json")))
            if (j["kind"] == "accel") names.emplace_back(j["name"], j["reference"]);
        return names;
    }
    bool registered(const std::string& name) const {
        for (const auto& [n, reference] : accelerators())
            if (n == name) return true;
        return false;
    }
    /// A raysift structure (not a reference), else embree, else "".
    std::string other_tracer() const {
        for (const auto& [name, reference] : accelerators())
            if (!reference) return name;
        return registered("embree") ? "embree" : "";
    }

    fs::path dir_;
};

/// The single line a failing command must print: "raysift CMD: error: ..." naming `needle`.
void expect_one_error_line(const Outcome& r, const std::string& command, const std::string& needle) {
    EXPECT_NE(r.code, 0);
    EXPECT_LT(r.code, 128) << "crashed";
    ASSERT_FALSE(r.err.empty());
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "more than one line: " << r.err;
    EXPECT_EQ(r.err.rfind("raysift " + command + ": error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << "does not name " << needle << ": " << r.err;
}

// Every command sees a built-in world as the renderer does: its triangles
// (so trace and bench measure the ids the renderer traces), its motion.
TEST_F(Cli, CommandsLoadTheBuiltinWorldsTriangles) {
    for (const auto& [name, what] : raysift::builtin_world_names()) {
        SCOPED_TRACE(name);
        const raysift::World world = raysift::load_world("builtin:" + name);
        Outcome r = raysift("stats builtin:" + name + " --accel brute-force --json");
        ASSERT_EQ(r.code, 0) << r.err;
        const json j = json_lines(r).front();
        EXPECT_EQ(j["scene"], "builtin:" + name);
        EXPECT_EQ(j["triangles"].get<size_t>(), world.scene.size());
    }
    Outcome bad = raysift("stats builtin:no-such-world --accel brute-force");
    EXPECT_NE(bad.code, 0);
    EXPECT_NE(bad.err.find("worlds: "), std::string::npos) << bad.err;
}

TEST_F(Cli, ListNamesTheAcceleratorsAndTheBuiltinScenes) {
    Outcome r = raysift("list --json");
    ASSERT_EQ(r.code, 0) << r.err;
    bool brute_force = false, cornell = false, motion_world = false, isa = false;
    for (const json& j : json_lines(r)) {
        if (j["kind"] == "isa") {
            isa = j["name"].is_string();  // the kernel level (docs/isa.md)
        } else if (j["kind"] == "accel") {
            for (const char* key : {"reference", "watertight", "counts_traversal", "has_packets", "motion"})
                EXPECT_TRUE(j[key].is_boolean()) << j["name"] << " " << key;
            brute_force |= j["name"] == "brute-force" && j["reference"].get<bool>();
        } else if (j["kind"] == "world") {
            motion_world |= j["name"] == "builtin:motion";
        } else {
            EXPECT_EQ(j["kind"], "scene");
            cornell |= j["name"] == "builtin:cornell";
        }
    }
    EXPECT_TRUE(brute_force);
    EXPECT_TRUE(cornell);
    EXPECT_TRUE(motion_world);
    EXPECT_TRUE(isa);
}

TEST_F(Cli, ListGivesEachAcceleratorsVariantsDefaultFirst) {
    for (const json& j : json_lines(raysift("list --json"))) {
        if (j["kind"] != "accel") continue;
        const json& variants = j["variants"];
        ASSERT_TRUE(variants.is_array()) << j["name"];
        ASSERT_FALSE(variants.empty()) << j["name"];
        EXPECT_EQ(variants[0]["name"], "default") << j["name"];
        EXPECT_EQ(variants[0]["params"], json::object()) << j["name"];
        EXPECT_EQ(variants[0]["has_packets"], j["has_packets"]) << j["name"];
        for (const json& v : variants) {
            EXPECT_TRUE(v["name"].is_string());
            EXPECT_TRUE(v["quality"] == "low" || v["quality"] == "medium" || v["quality"] == "high") << v;
            EXPECT_TRUE(v["params"].is_object()) << v;
            EXPECT_TRUE(v["has_packets"].is_boolean()) << v;
        }
    }
}

TEST_F(Cli, ListedVariantsAreAcceptedByStats) {
    // Every variant's flags build: the list and the parameter parsers speak the same language.
    for (const json& j : json_lines(raysift("list --json"))) {
        if (j["kind"] != "accel") continue;
        for (const json& v : j["variants"]) {
            std::string flags = " --quality " + v["quality"].get<std::string>();
            for (const auto& [key, value] : v["params"].items())
                flags += " --param " + key + "=" + value.get<std::string>();
            Outcome r = raysift("stats builtin:cornell --accel " + j["name"].get<std::string>() + flags);
            ASSERT_EQ(r.code, 0) << j["name"] << "/" << v["name"] << ": " << r.err;
            const json s = json_lines(r).at(0);
            EXPECT_EQ(s["quality"], v["quality"]);
            EXPECT_EQ(s["params"], v["params"]);
        }
    }
}

TEST_F(Cli, ListTableNamesEveryVariantWithoutBuilding) {
    Outcome r = raysift("list --table");
    ASSERT_EQ(r.code, 0) << r.err;
    for (const json& j : json_lines(raysift("list --json"))) {
        if (j["kind"] != "accel") continue;
        EXPECT_NE(r.out.find(j["name"].get<std::string>()), std::string::npos) << j["name"];
        for (const json& v : j["variants"]) {
            if (v["name"] != "default") {
                EXPECT_NE(r.out.find(j["name"].get<std::string>() + "/" + v["name"].get<std::string>()),
                          std::string::npos)
                    << v;
            }
        }
    }
}

TEST_F(Cli, EverySubcommandHelpExitsZero) {
    for (const char* cmd : {"list", "rays", "trace", "compare", "bench", "render", "stats"}) {
        Outcome r = raysift(std::string(cmd) + " --help");
        EXPECT_EQ(r.code, 0) << cmd << ": " << r.err;
        EXPECT_NE(r.out.find("--help"), std::string::npos) << cmd;
    }
    EXPECT_EQ(raysift("--help").code, 0);
}

TEST_F(Cli, RaysThenTraceThenCompareOfTwoTracersAgree) {
    Outcome rays = raysift("rays builtin:cornell --res 40x30 -o '" + path("rays") + "'");
    ASSERT_EQ(rays.code, 0) << rays.err;
    auto record = json_lines(rays).at(0);
    EXPECT_EQ(record["primary"], 40 * 30);
    for (const char* f : {"primary.rays", "shadow.rays", "diffuse.rays"}) EXPECT_TRUE(fs::exists(path("rays/") + f));
    const std::string other = other_tracer();
    if (other.empty()) GTEST_SKIP() << "no second tracer registered";
    for (const char* workload : {"primary", "shadow", "diffuse"}) {
        const std::string occluded = std::string(workload) == "shadow" ? " --occluded" : "";
        const std::string rays_file = path("rays/") + workload + ".rays";
        Outcome a = raysift("trace builtin:cornell '" + rays_file + "' --accel brute-force" + occluded + " -o '" +
                            path("a.hits") + "'");
        Outcome b = raysift("trace builtin:cornell '" + rays_file + "' --accel " + other + occluded +
                            " --repeat 3 --threads 1 -o '" + path("b.hits") + "'");
        ASSERT_EQ(a.code, 0) << a.err;
        ASSERT_EQ(b.code, 0) << b.err;
        json tb = json_lines(b).at(0);
        for (const char* key : {"accel", "scene", "triangles", "rays", "hits", "threads", "quality", "params",
                                "build_ms", "trace_ms", "mrays_s", "memory_bytes", "query", "mode", "figures"})
            EXPECT_TRUE(tb.contains(key)) << key;
        EXPECT_EQ(tb["threads"], 1);
        EXPECT_EQ(tb["rays"], json_lines(a).at(0)["rays"]);
        Outcome c = raysift("compare '" + path("a.hits") + "' '" + path("b.hits") + "'" + occluded);
        ASSERT_EQ(c.code, 0) << c.err;
        json cmp = json_lines(c).at(0);
        EXPECT_EQ(cmp["rays"], tb["rays"]);
        EXPECT_GE(cmp["fraction"].get<double>(), 0.999) << workload << ": " << c.out;
        EXPECT_EQ(cmp["agree"].get<uint64_t>() + cmp["only_a_hits"].get<uint64_t>() +
                      cmp["only_b_hits"].get<uint64_t>() + cmp["t_differs"].get<uint64_t>(),
                  cmp["rays"].get<uint64_t>());
    }
}

TEST_F(Cli, BenchPrintsOneRecordPerSceneAndAccelerator) {
    Outcome r = raysift("bench builtin:cornell builtin:random-200 --accel brute-force --res 24x16 --repeat 1");
    ASSERT_EQ(r.code, 0) << r.err;
    auto lines = json_lines(r);
    ASSERT_EQ(lines.size(), 2u);
    for (const json& j : lines) {
        EXPECT_EQ(j["accel"], "brute-force");
        for (const char* key :
             {"build_ms", "memory_bytes", "bytes_per_triangle", "cpu", "threads", "quality", "params"})
            EXPECT_TRUE(j.contains(key)) << key;
        for (const char* w : {"primary", "shadow", "diffuse"})
            EXPECT_GT(j[std::string(w) + "_mrays_s"].get<double>(), 0) << w;
    }
}

TEST_F(Cli, BenchTakesTheBuildFlagsOfTraceAndStats) {
    const std::string other = other_tracer();
    if (other.empty()) GTEST_SKIP() << "no raysift structure registered";
    Outcome r = raysift("bench builtin:cornell --accel " + other + " --res 16x12 --repeat 1 --quality low");
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(json_lines(r).at(0)["quality"], "low");
    // A parameter reaches the structure, which rejects one it does not know, naming it.
    Outcome bad = raysift("bench builtin:cornell --accel " + other + " --res 16x12 --repeat 1 --param no_such_key=1");
    expect_one_error_line(bad, "bench", "no_such_key");
    EXPECT_EQ(bad.code, 2);
    expect_one_error_line(raysift("bench builtin:cornell --accel " + other + " --param novalue"), "bench", "novalue");
}

TEST_F(Cli, BadParameterValueIsOneLineNamingTheStructureKeyAndValue) {
    // Every variant that sets a parameter names a key the structure knows; an absurd value must be refused.
    for (const json& j : json_lines(raysift("list --json"))) {
        if (j["kind"] != "accel") continue;
        for (const json& v : j["variants"])
            for (const auto& [key, value] : v["params"].items()) {
                const std::string name = j["name"].get<std::string>();
                Outcome r = raysift("stats builtin:cornell --accel " + name + " --param " + key + "=bogus-value");
                expect_one_error_line(r, "stats", name + ": parameter " + key + "=bogus-value");
                EXPECT_EQ(r.code, 2);
            }
    }
}

TEST_F(Cli, BenchGivesRatiosToEmbreeWhenItRuns) {
    if (!registered("embree")) GTEST_SKIP() << "embree is not built in";
    Outcome r = raysift("bench builtin:cornell --accel brute-force,embree --res 24x16 --repeat 1 --json");
    ASSERT_EQ(r.code, 0) << r.err;
    auto lines = json_lines(r);
    ASSERT_EQ(lines.size(), 2u);
    EXPECT_GT(lines[0]["primary_vs_embree"].get<double>(), 0);
    EXPECT_TRUE(lines[1]["primary_vs_embree"].is_null());  // embree against itself
}

TEST_F(Cli, RenderWritesAPngOfTheAskedSize) {
    for (const char* mode : {"eyelight", "normals", "ao", "heatmap"}) {
        Outcome r = raysift(std::string("render builtin:cornell --accel brute-force --res 160x120 --mode ") + mode +
                            " -o '" + path("out.png") + "'");
        ASSERT_EQ(r.code, 0) << mode << ": " << r.err;
        std::string png = slurp(path("out.png"));
        ASSERT_GT(png.size(), 24u);
        EXPECT_EQ(png.substr(1, 3), "PNG");
        auto be32 = [&](size_t at) {
            return uint32_t(uint8_t(png[at])) << 24 | uint32_t(uint8_t(png[at + 1])) << 16 |
                   uint32_t(uint8_t(png[at + 2])) << 8 | uint32_t(uint8_t(png[at + 3]));
        };
        EXPECT_EQ(be32(16), 160u);  // IHDR width
        EXPECT_EQ(be32(20), 120u);  // IHDR height
        json j = json_lines(r).at(0);
        if (std::string(mode) == "heatmap") {
            EXPECT_GT(j["heat_mean"].get<double>(), 0);
        }
    }
}

TEST_F(Cli, StatsPrintsBuildMemoryAndFigures) {
    Outcome r = raysift("stats builtin:cornell --accel brute-force");
    ASSERT_EQ(r.code, 0) << r.err;
    json j = json_lines(r).at(0);
    EXPECT_GT(j["memory_bytes"].get<uint64_t>(), 0u);
    EXPECT_GT(j["triangles"].get<uint64_t>(), 0u);
    EXPECT_TRUE(j["figures"].is_object());
}

TEST_F(Cli, MissingSceneFileIsOneLineNamingIt) {
    const std::string missing = path("no-such-model.obj");
    expect_one_error_line(raysift("stats '" + missing + "' --accel brute-force"), "stats", "no-such-model.obj");
}

TEST_F(Cli, TruncatedRaysFileIsOneLineNamingIt) {
    ASSERT_EQ(raysift("rays builtin:cornell --res 8x8 -o '" + path("rays") + "'").code, 0);
    const std::string full = slurp(path("rays/primary.rays"));
    std::ofstream(path("cut.rays"), std::ios::binary) << full.substr(0, full.size() - 40);
    expect_one_error_line(raysift("trace builtin:cornell '" + path("cut.rays") + "' --accel brute-force"), "trace",
                          "cut.rays");
}

TEST_F(Cli, TraceCountersAreTheMeansOfACountedTrace) {
    ASSERT_EQ(raysift("rays builtin:cornell --res 16x12 -o '" + path("rays") + "'").code, 0);
    const std::string rays = "'" + path("rays/primary.rays") + "'";
    const json brute = json_lines(raysift("trace builtin:cornell " + rays + " --accel brute-force --counters")).at(0);
    // Brute force tests every triangle once per ray: the mean is the triangle count.
    EXPECT_DOUBLE_EQ(brute["counters"]["triangles_per_ray"].get<double>(), brute["triangles"].get<double>());
    const json tree = json_lines(raysift("trace builtin:cornell " + rays + " --accel bvh8 --counters")).at(0);
    EXPECT_GT(tree["counters"]["nodes_per_ray"].get<double>(), 0.0);
    EXPECT_LT(tree["counters"]["triangles_per_ray"].get<double>(), tree["triangles"].get<double>());
    EXPECT_FALSE(json_lines(raysift("trace builtin:cornell " + rays + " --accel bvh8")).at(0).contains("counters"));
    expect_one_error_line(raysift("trace builtin:cornell " + rays + " --accel bvh8 --counters --partitions 2"), "trace",
                          "--counters");
}

TEST_F(Cli, UnknownFlagIsAUsageError) {
    Outcome r = raysift("trace builtin:cornell x.rays --accel brute-force --no-such-flag");
    expect_one_error_line(r, "trace", "--no-such-flag");
    EXPECT_EQ(r.code, 2);
}

TEST_F(Cli, UnknownAcceleratorIsAUsageErrorListingTheNames) {
    Outcome r = raysift("stats builtin:cornell --accel no-such-tree");
    expect_one_error_line(r, "stats", "no-such-tree");
    EXPECT_NE(r.err.find("brute-force"), std::string::npos);
    EXPECT_EQ(r.code, 2);
}

TEST_F(Cli, BadResolutionIsAUsageError) {
    for (const char* res : {"0x10", "640", "axb", "64x-2", "99999x2"}) {
        Outcome r = raysift(std::string("render builtin:cornell --res ") + res + " -o '" + path("x.png") + "'");
        expect_one_error_line(r, "render", "--res");
        EXPECT_EQ(r.code, 2) << res;
    }
}

TEST_F(Cli, NanInAnObjIsOneLineNamingTheFile) {
    std::ofstream(path("nan.obj")) << "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n";
    expect_one_error_line(raysift("stats '" + path("nan.obj") + "' --accel brute-force"), "stats", "nan.obj");
}

TEST_F(Cli, HitFilesOfDifferentLengthsDoNotCompare) {
    ASSERT_EQ(raysift("rays builtin:cornell --res 8x8 -o '" + path("r") + "'").code, 0);
    ASSERT_EQ(raysift("trace builtin:cornell '" + path("r/primary.rays") + "' --accel brute-force -o '" +
                      path("a.hits") + "'")
                  .code,
              0);
    ASSERT_EQ(raysift("rays builtin:cornell --res 4x4 -o '" + path("s") + "'").code, 0);
    ASSERT_EQ(raysift("trace builtin:cornell '" + path("s/primary.rays") + "' --accel brute-force -o '" +
                      path("b.hits") + "'")
                  .code,
              0);
    Outcome r = raysift("compare '" + path("a.hits") + "' '" + path("b.hits") + "'");
    expect_one_error_line(r, "compare", "b.hits");
    EXPECT_EQ(r.code, 1);
}

TEST_F(Cli, UnwritableOutputIsOneLineNamingIt) {
    expect_one_error_line(raysift("render builtin:cornell --res 8x8 -o '" + path("no/such/dir/x.png") + "'"), "render",
                          "x.png");
}

TEST_F(Cli, MissingSubcommandIsAUsageError) {
    Outcome r = raysift("");
    EXPECT_EQ(r.code, 2);
    EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << r.err;
}

}  // namespace
