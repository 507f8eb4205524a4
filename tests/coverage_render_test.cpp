// The coverage renderer (bundle/coverage_render.h): exact beam coverage and
// exact soft shadows against supersampling and shadow rays, the same
// picture for any thread count, and its bad input.
#include "bundle/coverage_render.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "command_runner.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/render/builtin_worlds.h"

namespace raysift::bundle {
namespace {

World small_world(const std::string& spec, int width, int height) {
    World w = *builtin_world(spec);
    w.camera.width = width;
    w.camera.height = height;
    return w;
}

FloatImage render(const World& w, const Accel& accel, const BundleTracer* tracer, const std::string& visibility,
                  const std::string& shadows, int samples, int shadow_rays = 16) {
    CoverageOptions o;
    o.visibility = visibility;
    o.shadows = shadows;
    o.samples = samples;
    o.shadow_rays = shadow_rays;
    return render_coverage(w, accel, tracer, o);
}

TEST(CoverageRender, BeamCoverageIsWhereSupersamplingConverges) {
    const World w = small_world("builtin:cornell", 24, 24);
    const auto accel = build_accel("bvh2", w.scene);
    const auto beam = make_bundle_tracer("beam", w.scene);
    const FloatImage exact = render(w, *accel, beam.get(), "beam", "none", 1);
    const FloatImage reference = render(w, *accel, nullptr, "rays", "none", 1024);
    const double e_beam = rmse(exact, reference);
    const double e4 = rmse(render(w, *accel, nullptr, "rays", "none", 4), reference);
    const double e64 = rmse(render(w, *accel, nullptr, "rays", "none", 64), reference);
    EXPECT_LT(e64, e4);
    EXPECT_LT(e_beam, e64);  // exact: what is left is the reference's own noise
    EXPECT_LT(e_beam, 2e-3);
}

TEST(CoverageRender, BeamShadowsAreWhereShadowRaysConverge) {
    const World w = small_world("builtin:soft-shadows", 20, 16);
    ASSERT_FALSE(area_lights(w).empty());
    const auto accel = build_accel("bvh2", w.scene);
    const auto beam = make_bundle_tracer("beam", w.scene);
    const FloatImage exact = render(w, *accel, beam.get(), "rays", "beam", 1);
    const FloatImage reference = render(w, *accel, nullptr, "rays", "rays", 1, 1024);
    const double e_beam = rmse(exact, reference);
    const double e4 = rmse(render(w, *accel, nullptr, "rays", "rays", 1, 4), reference);
    const double e64 = rmse(render(w, *accel, nullptr, "rays", "rays", 1, 64), reference);
    EXPECT_LT(e64, e4);
    EXPECT_LT(e_beam, e64);
}

TEST(CoverageRender, ConeCoverageAndShadowsComeCloserThanFourSamples) {
    // Cones estimate coverage (docs/bundles.md, "Cone tracing"): not exact,
    // but through the same renderer they land nearer the converged picture
    // than 4 samples per pixel or per light.
    const World aa = small_world("builtin:cornell", 24, 24);
    const auto aa_accel = build_accel("bvh2", aa.scene);
    const auto aa_cone = make_bundle_tracer("cone", aa.scene);
    const FloatImage aa_reference = render(aa, *aa_accel, nullptr, "rays", "none", 1024);
    EXPECT_LT(rmse(render(aa, *aa_accel, aa_cone.get(), "cone", "none", 1), aa_reference),
              rmse(render(aa, *aa_accel, nullptr, "rays", "none", 4), aa_reference));
    const World sh = small_world("builtin:soft-shadows", 20, 16);
    const auto sh_accel = build_accel("bvh2", sh.scene);
    const auto sh_cone = make_bundle_tracer("cone", sh.scene);
    const FloatImage sh_reference = render(sh, *sh_accel, nullptr, "rays", "rays", 1, 1024);
    EXPECT_LT(rmse(render(sh, *sh_accel, sh_cone.get(), "rays", "cone", 1), sh_reference),
              rmse(render(sh, *sh_accel, nullptr, "rays", "rays", 1, 4), sh_reference));
}

TEST(CoverageRender, SamePictureForAnyThreadCount) {
    const World w = small_world("builtin:soft-shadows", 16, 12);
    const auto accel = build_accel("bvh2", w.scene);
    const auto beam = make_bundle_tracer("beam", w.scene);
    for (const auto& [vis, sh] : {std::pair{"beam", "beam"}, std::pair{"rays", "rays"}}) {
        FloatImage one, two;
        with_threads(1, [&] { one = render(w, *accel, beam.get(), vis, sh, 4, 4); });
        with_threads(2, [&] { two = render(w, *accel, beam.get(), vis, sh, 4, 4); });
        ASSERT_EQ(one.pixels.size(), two.pixels.size());
        for (size_t i = 0; i < one.pixels.size(); ++i) ASSERT_EQ(one.pixels[i], two.pixels[i]) << vis << " " << i;
    }
}

TEST(CoverageRender, AreaLightQuadsAreOnePolygon) {
    const World w = small_world("builtin:cornell", 8, 8);
    const auto lights = area_lights(w);
    ASSERT_FALSE(lights.empty());
    for (const AreaLight& l : lights) EXPECT_EQ(l.polygon.size(), 4u);
}

TEST(CoverageRender, BadOptionsAreInputErrors) {
    const World w = small_world("builtin:cornell", 8, 8);
    const auto accel = build_accel("bvh2", w.scene);
    const auto beam = make_bundle_tracer("beam", w.scene);
    EXPECT_THROW(render(w, *accel, beam.get(), "pyramid", "none", 1), InputError);
    EXPECT_THROW(render(w, *accel, beam.get(), "rays", "soft", 1), InputError);
    EXPECT_THROW(render(w, *accel, beam.get(), "rays", "none", 0), InputError);
    EXPECT_THROW(render(w, *accel, beam.get(), "rays", "rays", 1, CoverageOptions::kMaxSamples + 1), InputError);
    EXPECT_THROW(render(w, *accel, nullptr, "beam", "none", 1), InputError);
    EXPECT_THROW(make_bundle_tracer("pyramid", w.scene), InputError);
    World dark = small_world("builtin:cornell", 8, 8);
    dark.materials.assign(1, Material{});
    dark.material_of.clear();
    EXPECT_THROW(render(dark, *accel, beam.get(), "rays", "beam", 1), InputError);  // no area light
}

TEST(CoverageRender, CommandLineComparesAndRejectsBadFlags) {
    const auto dir = std::filesystem::temp_directory_path() / ("raysift_coverage_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    const std::string cli = std::string("'") + RAYSIFT_CLI_PATH + "' render builtin:cornell --res 12x10 ";
    auto run = [&](const std::string& args) { return test::run_captured(cli + args, dir); };
    const std::string ref = (dir / "ref.exr").string(), beam = (dir / "beam.exr").string();
    ASSERT_EQ(run("--visibility rays --spp 256 -o '" + ref + "'").code, 0);
    const test::Outcome ok = run("--visibility beam --compare '" + ref + "' -o '" + beam + "'");
    ASSERT_EQ(ok.code, 0) << ok.err;
    const auto record = nlohmann::json::parse(ok.out);
    EXPECT_EQ(record["visibility"], "beam");
    EXPECT_LT(record["rmse"].get<double>(), 0.01);
    EXPECT_GT(record["fragments_per_pixel"].get<double>(), 0.5);
    for (const std::string& bad :
         std::vector<std::string>{"--visibility pyramid", "--shadows soft", "--shadows rays --shadow-rays 0",
                                  "--visibility beam --compare '" + (dir / "none.exr").string() + "'"}) {
        const test::Outcome r = run(bad + " -o '" + beam + "'");
        EXPECT_NE(r.code, 0) << bad;
        EXPECT_NE(r.err.find("error"), std::string::npos) << bad << ": " << r.err;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << bad << ": " << r.err;  // one line
    }
    std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace raysift::bundle
