// The two references agree: on the primary, shadow and diffuse workloads of
// every shared scene, embree's hits match brute force's on at least 99.99 %
// of a fixed sample of rays (closest hit for primary and diffuse rays,
// occlusion for shadow rays). Embree is not watertight, so the cases where
// it differs are printed for the record.
#ifdef RAYSIFT_HAVE_EMBREE

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/io/mesh.h"
#include "raysift/render/workloads.h"
#include "test_support.h"

using namespace raysift;

namespace {

/// Brute force costs rays x triangles; this many ray/triangle tests per
/// workload keep the whole file near a minute on two cores.
constexpr double kTestsPerWorkload = 2.5e8;

/// `n` rays spread evenly over the workload (the same ones every run).
std::vector<Ray> fixed_sample(const std::vector<Ray>& rays, size_t n) {
    if (rays.size() <= n) return rays;
    std::vector<Ray> sample(n);
    for (size_t i = 0; i < n; ++i) sample[i] = rays[i * rays.size() / n];
    return sample;
}

/// How many rays of each workload to trace with brute force: a few thousand,
/// fewer for the largest scenes so that each takes about the same time.
size_t sample_size(const Scene& scene) {
    const double affordable = kTestsPerWorkload / double(std::max<size_t>(1, scene.size()));
    return test::scaled(std::clamp<size_t>(size_t(affordable), 750, 4000));
}

void expect_workloads_agree(const Scene& scene, const std::string& label) {
    auto embree = build_accel("embree", scene);
    const Camera camera{default_view(scene), 160, 120};
    const Workloads w = make_workloads(scene, *embree, camera);
    const BruteForce brute(scene);
    const size_t n = sample_size(scene);
    struct Workload {
        const char* name;
        const std::vector<Ray>* rays;
        Query query;
    };
    for (const Workload& wl :
         {Workload{"primary", &w.primary, Query::closest}, Workload{"shadow", &w.shadow, Query::any},
          Workload{"diffuse", &w.diffuse, Query::closest}}) {
        const std::vector<Ray> sample = fixed_sample(*wl.rays, n);
        std::vector<Hit> reference(sample.size()), hits(sample.size());
        const auto start = std::chrono::steady_clock::now();
        brute.trace(wl.query, sample, reference);
        const double brute_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        embree->trace(wl.query, sample, hits);
        const Agreement a = compare_hits(reference, hits, wl.query);
        size_t hit_count = 0;
        for (const Hit& h : reference) hit_count += h.is_hit();
        std::printf(
            "[ reference ] %s %s: %zu of %zu rays sampled, %zu hit; %llu disagree "
            "(only brute force hits %llu, only embree hits %llu, t differs %llu); brute force %.1f s\n",
            label.c_str(), wl.name, sample.size(), wl.rays->size(), hit_count,
            static_cast<unsigned long long>(a.rays - a.agree), static_cast<unsigned long long>(a.only_a_hits),
            static_cast<unsigned long long>(a.only_b_hits), static_cast<unsigned long long>(a.t_differs), brute_s);
        EXPECT_GE(a.fraction(), 0.9999) << label << " " << wl.name;
    }
}

struct SharedScene {
    const char* test_name;
    const char* path;  ///< under the shared scenes folder
};

class ReferenceAgreement : public testing::TestWithParam<SharedScene> {};

}  // namespace

TEST(ReferenceAgreement, EmbreeAgreesWithBruteForceOnARandomScene) {
    Scene scene = test::random_triangles(test::scaled(20000), 77, -1, 1, 0.1f);
    scene.view = View{{0.2f, 0.3f, 3.0f}, {0, 0, 0}, {0, 1, 0}, 45.0f};
    expect_workloads_agree(scene, "random");
}

TEST_P(ReferenceAgreement, EmbreeAgreesWithBruteForceOnEveryWorkload) {
    RAYSIFT_REQUIRE_SHARED_SCENE(path, GetParam().path);
    const Scene scene = load_scene(path);
    ASSERT_FALSE(scene.empty());
    expect_workloads_agree(scene, GetParam().test_name);
}

INSTANTIATE_TEST_SUITE_P(SharedScenes, ReferenceAgreement,
                         testing::Values(SharedScene{"CrytekSponza", "crytek-sponza/crytek-sponza.obj"},
                                         SharedScene{"DabrovicSponza", "dabrovic-sponza/dabrovic-sponza.obj"},
                                         SharedScene{"StanfordBunny", "stanford-bunny/stanford-bunny.obj"},
                                         SharedScene{"StanfordDragon", "stanford-dragon/dragon_vrip.ply.gz"},
                                         SharedScene{"Armadillo", "armadillo/armadillo-libigl.obj"},
                                         SharedScene{"UtahTeapot", "utah-teapot/teapot.obj"}),
                         [](const testing::TestParamInfo<SharedScene>& info) { return info.param.test_name; });

#endif  // RAYSIFT_HAVE_EMBREE
