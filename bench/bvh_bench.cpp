// Micro-benchmarks of the BVH family: each builder's throughput, and the
// wide BVH's single-ray kernels (SIMD against the scalar path) on a fixed
// random scene; on the shared scenes, single rays and packets (BM_ScenePacket)
// next to embree, with full and quantised nodes, and kdtree-sah and
// grid-irregular beside them, in one thread's CPU time.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/bvh.h"
#include "accel/bvh/morton_builder.h"
#include "accel/bvh/sweep_sah_builder.h"
#include "bench_support.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"
#include "raysift/render/workloads.h"

using namespace raysift;
using raysift::bench::random_scene;

namespace {

/// The registry entry, or nullptr when this build lacks it (embree is optional).
const AccelInfo* find_accel_or_null(const std::string& name) {
    for (const AccelInfo& info : accel_registry())
        if (info.name == name) return &info;
    return nullptr;
}

std::vector<Ray> random_rays(size_t n) {
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> pos(-1, 1);
    std::vector<Ray> rays(n);
    for (auto& r : rays) {
        const Vec3 a{pos(rng), pos(rng), pos(rng)}, b{pos(rng), pos(rng), pos(rng)};
        r = {a, 0, b - a, 1};
    }
    return rays;
}

template <class Builder>
void BM_Build(benchmark::State& state) {
    const Scene scene = random_scene(size_t(state.range(0)));
    const auto boxes = scene.triangle_bounds();
    const auto centers = scene.triangle_centroids();
    const bvh::BuildInput input{boxes, centers};
    for (auto _ : state)
        with_threads(1, [&] { benchmark::DoNotOptimize(Builder::build(input, typename Builder::Config{})); });
    state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_Build<bvh::MortonBuilder>)->Arg(100000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Build<bvh::BinnedSahBuilder>)->Arg(100000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Build<bvh::SweepSahBuilder>)->Arg(100000)->Unit(benchmark::kMillisecond);

/// Closest-hit rays through a 100k-triangle scene, one thread; arg 0: SIMD, 1: scalar path.
void BM_Trace(benchmark::State& state, const char* accel) {
    static const Scene scene = random_scene(100000);
    static const std::vector<Ray> rays = random_rays(1 << 14);
    AccelConfig config;
    config.params["kernel"] = state.range(0) ? "scalar" : "simd";
    const auto a = build_accel(accel, scene, config);
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) with_threads(1, [&] { a->intersect(rays, hits); });
    state.SetItemsProcessed(state.iterations() * rays.size());
}
BENCHMARK_CAPTURE(BM_Trace, bvh2, "bvh2")->Arg(0);
BENCHMARK_CAPTURE(BM_Trace, bvh4, "bvh4")->Arg(0)->Arg(1);
BENCHMARK_CAPTURE(BM_Trace, bvh8, "bvh8")->Arg(0)->Arg(1);

// Shared scenes (RAYSIFT_SCENES, default ../shared/scenes), one thread, the
// three workloads of `raysift bench` at 320x240, next to embree. The CPU
// column is the tracing thread's own time: on a machine shared with other
// work it is steadier than the wall-clock figures of `raysift bench`.
struct SceneCase {
    Scene scene;
    Workloads workloads;
};

const SceneCase& scene_case(const std::string& path) {
    static std::map<std::string, std::unique_ptr<SceneCase>> cache;
    auto& slot = cache[path];
    if (!slot) {
        slot = std::make_unique<SceneCase>();
        slot->scene = load_scene(path);
        Camera camera{default_view(slot->scene), 320, 240};
        slot->workloads = make_workloads(slot->scene, *build_accel("bvh8", slot->scene), camera);
    }
    return *slot;
}

/// A structure of the scene benchmarks: its label, registry name and parameters.
struct SceneAccel {
    const char* label;
    const char* name;
    const char* nodes;  ///< the wide trees' node layout, or nullptr
};
const SceneAccel kSceneAccels[] = {{"embree", "embree", nullptr},
                                   {"bvh8", "bvh8", nullptr},
                                   {"bvh8-quantised", "bvh8", "quantised"},
                                   {"bvh4", "bvh4", nullptr},
                                   {"bvh4-quantised", "bvh4", "quantised"},
                                   {"kdtree-sah", "kdtree-sah", nullptr},
                                   {"grid-irregular", "grid-irregular", nullptr}};

void BM_Scene(benchmark::State& state, std::string path, SceneAccel accel, int workload, TraceMode mode) {
    const SceneCase& c = scene_case(path);
    const std::vector<Ray>& rays = workload == 0   ? c.workloads.primary
                                   : workload == 1 ? c.workloads.shadow
                                                   : c.workloads.diffuse;
    const Query query = workload == 1 ? Query::any : Query::closest;
    static std::map<std::pair<std::string, std::string>, std::unique_ptr<Accel>> built;  // one build per pair
    auto& a = built[{path, accel.label}];
    AccelConfig config;
    if (accel.nodes) config.params["nodes"] = accel.nodes;
    if (!a) with_threads(1, [&] { a = build_accel(accel.name, c.scene, config); });
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) with_threads(1, [&] { a->trace(query, rays, hits, {}, mode); });
    state.SetItemsProcessed(state.iterations() * rays.size());
}

// The same workloads in cache: a sample of 256 rays spread over the
// workload, each traced 64 times in a row, so that after its first trace
// the nodes and triangles it visits are in L1 and its branches are learned.
// Time per ray is then what the kernel needs when memory costs nothing: the
// compute bound of docs/bvh.md ("Toward the physical limit").
void BM_SceneInCache(benchmark::State& state, std::string path, SceneAccel accel, int workload) {
    const SceneCase& c = scene_case(path);
    const std::vector<Ray>& all = workload == 0   ? c.workloads.primary
                                  : workload == 1 ? c.workloads.shadow
                                                  : c.workloads.diffuse;
    const Query query = workload == 1 ? Query::any : Query::closest;
    constexpr size_t kSample = 256, kRepeat = 64;
    std::vector<Ray> rays;
    for (size_t k = 0; k < kSample && !all.empty(); ++k) rays.insert(rays.end(), kRepeat, all[k * all.size() / kSample]);
    static std::map<std::pair<std::string, std::string>, std::unique_ptr<Accel>> built;
    auto& a = built[{path, accel.label}];
    AccelConfig config;
    if (accel.nodes) config.params["nodes"] = accel.nodes;
    if (!a) with_threads(1, [&] { a = build_accel(accel.name, c.scene, config); });
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) with_threads(1, [&] { a->trace(query, rays, hits, {}, TraceMode::single); });
    state.SetItemsProcessed(state.iterations() * rays.size());
}

const int kRegisterScenes = [] {
    const char* env = std::getenv("RAYSIFT_SCENES");
    const std::filesystem::path dir = env ? env : "../shared/scenes";
    const char* scenes[] = {"crytek-sponza/crytek-sponza.obj", "dabrovic-sponza/dabrovic-sponza.obj",
                            "stanford-bunny/stanford-bunny.obj", "stanford-dragon/dragon_vrip.ply.gz"};
    const char* workloads[] = {"primary", "shadow", "diffuse"};
    for (const char* s : scenes) {
        const auto path = dir / s;
        if (!std::filesystem::exists(path)) continue;
        for (int w = 0; w < 3; ++w)
            for (const SceneAccel& accel : kSceneAccels) {
                if (!find_accel_or_null(accel.name)) continue;
                const std::string name = "BM_Scene/" + path.stem().string() + "/" + workloads[w] + "/" + accel.label;
                benchmark::RegisterBenchmark(name.c_str(), BM_Scene, path.string(), accel, w, TraceMode::single)
                    ->Unit(benchmark::kMillisecond);
                const std::string in_cache =
                    "BM_SceneInCache/" + path.stem().string() + "/" + workloads[w] + "/" + accel.label;
                benchmark::RegisterBenchmark(in_cache.c_str(), BM_SceneInCache, path.string(), accel, w)
                    ->Unit(benchmark::kMicrosecond);
                // Packets of consecutive rays (Embree: rtcIntersect16/8), for the coherent workloads.
                if (w == 2) continue;
                const std::string packet =
                    "BM_ScenePacket/" + path.stem().string() + "/" + workloads[w] + "/" + accel.label;
                benchmark::RegisterBenchmark(packet.c_str(), BM_Scene, path.string(), accel, w, TraceMode::packet)
                    ->Unit(benchmark::kMillisecond);
            }
    }
    return 0;
}();

}  // namespace
