// Runtime ISA dispatch (docs/isa.md): the level chosen by default is the
// most capable the CPU supports, RAYSIFT_ISA selects each level and refuses a
// bad or unsupported one with a one-line error, an exception thrown inside a
// kernel set reaches the common code's handlers, and every registered
// configuration gives bit-identical hits at every level.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "accel/isa/dispatch.h"
#include "command_runner.h"
#include "raysift/accel/brute_force.h"
#include "raysift/accel/isa.h"
#include "raysift/core/error.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"
#include "raysift/render/workloads.h"
#include "test_support.h"

namespace raysift {
namespace {

/// The compiled levels this CPU can run, least capable first.
std::vector<std::string> runnable_levels() {
    std::vector<std::string> levels;
    for (const std::string& level : isa::compiled_levels())
        if (isa::cpu_supports(level)) levels.push_back(level);
    return levels;
}

/// The kernel structures of one level's set, each variant's configuration included.
std::vector<AccelInfo> kernels_of(const std::string& level) {
    std::vector<AccelInfo> registry;
    isa::register_kernels(level, registry);
    for (AccelInfo& info : registry) info.variants.insert(info.variants.begin(), AccelVariant{"default", {}, {}});
    return registry;
}

/// raysift list --json with RAYSIFT_ISA set to `value`.
test::Outcome list_with_isa(const test::TempDir& dir, const std::string& value) {
    return test::run_captured("RAYSIFT_ISA='" + value + "' '" + RAYSIFT_CLI_PATH + "' list --json", dir.path(""));
}

bool bit_identical(const std::vector<Hit>& a, const std::vector<Hit>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Hit)) == 0;
}

/// Whether two any-hit answers agree ray by ray: occluded or not. Which
/// occluder is reported may differ (the query asks for any), and does: the
/// wide BVHs collapse by the costs of each level's own kernels (pairs of
/// blocks as one 8-lane test from v3 on), so their trees, and the first
/// occluder a walk meets, differ between v2 and v3.
bool same_occlusion(const std::vector<Hit>& a, const std::vector<Hit>& b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); ++i)
        if (a[i].is_hit() != b[i].is_hit()) return false;
    return true;
}

TEST(Isa, BaselineIsCompiledAndRunnable) {
    ASSERT_FALSE(isa::compiled_levels().empty());
    EXPECT_TRUE(isa::cpu_supports(isa::compiled_levels().front()));
#ifdef RAYSIFT_TEST_DISPATCH
    EXPECT_EQ(isa::compiled_levels(), (std::vector<std::string>{"v2", "v3", "v4"}));
#endif
}

TEST(Isa, DefaultIsTheMostCapableLevelTheCpuSupports) {
    const std::vector<std::string> levels = runnable_levels();
    EXPECT_EQ(isa::choose_level(nullptr), levels.back());
    EXPECT_EQ(isa::choose_level(""), levels.back());
    // A level is supported only when the one below it is.
    const std::vector<std::string>& compiled = isa::compiled_levels();
    for (size_t i = 1; i < compiled.size(); ++i) {
        if (isa::cpu_supports(compiled[i])) {
            EXPECT_TRUE(isa::cpu_supports(compiled[i - 1])) << compiled[i];
        }
    }
    // This process runs the level its environment asks for (the per-level test runs set RAYSIFT_ISA).
    EXPECT_EQ(kernel_isa(), isa::choose_level(std::getenv("RAYSIFT_ISA")));
}

TEST(Isa, OverrideSelectsEachLevel) {
    test::TempDir dir;
    for (const std::string& level : runnable_levels()) {
        EXPECT_EQ(isa::choose_level(level.c_str()), level);
        const test::Outcome r = list_with_isa(dir, level);
        ASSERT_EQ(r.code, 0) << r.err;
        const nlohmann::json first = nlohmann::json::parse(r.out.substr(0, r.out.find('\n')));
        EXPECT_EQ(first["kind"], "isa");
        EXPECT_EQ(first["name"], level);
    }
}

TEST(Isa, BadOrUnsupportedLevelIsAOneLineInputError) {
    std::vector<std::string> refused{"avx9", "V3", "x86-64-v3"};
    for (const std::string& level : isa::compiled_levels())
        if (!isa::cpu_supports(level)) refused.push_back(level);  // none on a CPU that has every level
    test::TempDir dir;
    for (const std::string& value : refused) {
        EXPECT_THROW(isa::choose_level(value.c_str()), InputError) << value;
        const test::Outcome r = list_with_isa(dir, value);
        EXPECT_NE(r.code, 0) << value;
        EXPECT_NE(r.err.find("RAYSIFT_ISA=" + value), std::string::npos) << r.err;
        EXPECT_EQ(r.err.find('\n'), r.err.size() - 1) << "one line: " << r.err;
    }
}

TEST(Isa, ExceptionsThrownInAKernelSetReachTheCommonHandlers) {
    const Scene scene = load_scene("builtin:cornell");
    AccelConfig bad;
    bad.params["light"] = "not-a-point";  // refused by the direction cube's own parsing, inside the set
    for (const std::string& level : runnable_levels()) {
        size_t tried = 0;
        for (const AccelInfo& info : kernels_of(level)) {
            if (info.name != "lightbuffer") continue;
            EXPECT_THROW(info.factory(scene, bad), std::invalid_argument) << level;
            ++tried;
        }
        EXPECT_EQ(tried, 1u) << level;
    }
}

TEST(Isa, EveryConfigurationGivesTheSameHitsAtEveryLevel) {
    const std::vector<std::string> levels = runnable_levels();
    if (levels.size() < 2) GTEST_SKIP() << "one kernel level in this build or on this CPU";
    const Scene scene = load_scene("builtin:teapot-stadium");
    Camera camera;
    camera.view = default_view(scene);
    camera.width = int(test::scaled(48));
    camera.height = int(test::scaled(36));
    const Workloads w = make_workloads(scene, BruteForce(scene), camera, 7);
    struct Batch {
        const char* name;
        Query query;
        const std::vector<Ray>* rays;
    };
    const Batch batches[] = {{"primary", Query::closest, &w.primary},
                             {"shadow", Query::any, &w.shadow},
                             {"diffuse", Query::closest, &w.diffuse}};
    // Each level against the one below it.
    for (size_t l = 1; l < levels.size(); ++l) {
        const std::vector<AccelInfo> base = kernels_of(levels[l - 1]), other = kernels_of(levels[l]);
        ASSERT_EQ(other.size(), base.size());
        for (size_t s = 0; s < base.size(); ++s) {
            ASSERT_EQ(other[s].name, base[s].name);
            // A level may offer more variants (a packet kernel's), never fewer.
            for (const AccelVariant& variant : base[s].variants) {
                const bool offered = std::any_of(other[s].variants.begin(), other[s].variants.end(),
                                                 [&](const AccelVariant& v) { return v.name == variant.name; });
                EXPECT_TRUE(offered) << base[s].name << "/" << variant.name << " at " << levels[l];
                const auto a = base[s].factory(scene, variant.config);
                const auto b = other[s].factory(scene, variant.config);
                for (const Batch& batch : batches) {
                    std::vector<Hit> ha(batch.rays->size()), hb(batch.rays->size());
                    a->trace(batch.query, *batch.rays, ha);
                    b->trace(batch.query, *batch.rays, hb);
                    EXPECT_TRUE(batch.query == Query::closest ? bit_identical(ha, hb) : same_occlusion(ha, hb))
                        << base[s].name << "/" << variant.name << " " << batch.name << ": " << levels[l - 1] << " and "
                        << levels[l] << " differ";
                }
            }
        }
    }
}

}  // namespace
}  // namespace raysift
