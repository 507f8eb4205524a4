// Motion blur next to embree: motion-bvh and embree's motion blur on the
// rays `raysift rays` writes for builtin:moving-fast and builtin:moving-slow
// (each ray at its own time), one thread. Each iteration traces the rays
// with embree, then with motion-bvh, and takes each trace's thread CPU time,
// so both see the same load on a shared machine; the counters give the
// fastest trace of each (ms) and their ratio, vs_embree (motion-bvh's rate
// over embree's; above 1 is faster), and the median of the per-iteration
// ratios. RAYSIFT_MOTION_RAYS names a folder holding moving-fast/ and
// moving-slow/, each with primary, shadow and diffuse .rays (docs/motion.md
// gives the commands); without it nothing is registered.
// RAYSIFT_MOTION_BASELINE=KEY=VALUE[,KEY=VALUE] also traces a motion-bvh
// with those parameters in every iteration, after the other two, and
// reports its ratio as baseline_vs_embree (fastest traces).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/parallel.h"
#include "raysift/io/builtin.h"
#include "raysift/io/ray_files.h"

using namespace raysift;

namespace {

const Scene& moving_scene(const std::string& name) {
    static std::map<std::string, std::unique_ptr<Scene>> cache;
    auto& slot = cache[name];
    if (!slot) slot = std::make_unique<Scene>(builtin_scene(name));
    return *slot;
}

const TimedRays& rays_of(const std::string& path) {
    static std::map<std::string, std::unique_ptr<TimedRays>> cache;
    auto& slot = cache[path];
    if (!slot) slot = std::make_unique<TimedRays>(read_timed_rays(path));
    return *slot;
}

double thread_ms() {
    timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

/// `accel` built over `scene`, with `params` ("KEY=VALUE,KEY=VALUE", or empty).
const Accel& built(const std::string& scene, const std::string& accel, const std::string& params = "") {
    static std::map<std::string, std::unique_ptr<Accel>> cache;  // one build per scene, structure and parameters
    auto& a = cache[scene + "/" + accel + ":" + params];
    if (!a) {
        AccelConfig config;
        for (size_t at = 0; at < params.size();) {
            const size_t end = std::min(params.find(',', at), params.size());
            const std::string kv = params.substr(at, end - at);
            const size_t eq = kv.find('=');
            if (eq != std::string::npos) config.params[kv.substr(0, eq)] = kv.substr(eq + 1);
            at = end + 1;
        }
        with_threads(1, [&] { a = build_accel(accel, moving_scene(scene), config); });
    }
    return *a;
}

/// RAYSIFT_MOTION_BASELINE: parameters of a second motion-bvh traced in the
/// same iterations (e.g. collapse=greedy), or null.
const char* baseline_params() { return std::getenv("RAYSIFT_MOTION_BASELINE"); }

void BM_MotionVsEmbree(benchmark::State& state, std::string scene, std::string rays_path, Query query) {
    const TimedRays& rays = rays_of(rays_path);
    const Accel &embree = built(scene, "embree"), &motion = built(scene, "motion-bvh");
    const Accel* baseline = baseline_params() ? &built(scene, "motion-bvh", baseline_params()) : nullptr;
    std::vector<Hit> hits(rays.rays.size());
    std::vector<double> embree_ms, motion_ms, baseline_ms, ratio;
    for (auto _ : state)
        with_threads(1, [&] {
            const double t0 = thread_ms();
            embree.trace(query, rays.rays, rays.times, hits);
            const double t1 = thread_ms();
            motion.trace(query, rays.rays, rays.times, hits);
            const double t2 = thread_ms();
            if (baseline) baseline->trace(query, rays.rays, rays.times, hits);
            const double t3 = thread_ms();
            embree_ms.push_back(t1 - t0);
            motion_ms.push_back(t2 - t1);
            baseline_ms.push_back(t3 - t2);
            ratio.push_back((t1 - t0) / (t2 - t1));
        });
    std::sort(ratio.begin(), ratio.end());
    const double e = *std::min_element(embree_ms.begin(), embree_ms.end());
    const double m = *std::min_element(motion_ms.begin(), motion_ms.end());
    state.counters["embree_ms"] = e;
    state.counters["motion_ms"] = m;
    state.counters["vs_embree"] = e / m;
    state.counters["vs_embree_median"] = ratio[ratio.size() / 2];
    if (baseline) state.counters["baseline_vs_embree"] = e / *std::min_element(baseline_ms.begin(), baseline_ms.end());
    state.SetItemsProcessed(state.iterations() * int64_t(rays.rays.size()));
}

const int kRegisterMotion = [] {
    const char* env = std::getenv("RAYSIFT_MOTION_RAYS");
    if (!env) return 0;
    bool have_embree = false;  // the comparison needs the embree backend
    for (const AccelInfo& info : accel_registry()) have_embree = have_embree || info.name == "embree";
    if (!have_embree) return 0;
    for (const char* scene : {"moving-fast", "moving-slow"})
        for (const char* workload : {"primary", "shadow", "diffuse"}) {
            const auto path = std::filesystem::path(env) / scene / (std::string(workload) + ".rays");
            if (!std::filesystem::exists(path)) continue;
            const Query query = std::string(workload) == "shadow" ? Query::any : Query::closest;
            const std::string name = std::string("BM_MotionVsEmbree/") + scene + "/" + workload;
            benchmark::RegisterBenchmark(name.c_str(), BM_MotionVsEmbree, std::string(scene), path.string(), query)
                ->Unit(benchmark::kMillisecond);
        }
    return 0;
}();

}  // namespace
