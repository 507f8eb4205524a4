// Micro-benchmarks of the kd-tree: SAH and median builds on random
// triangles (the per-triangle build time should grow with log N), and
// closest-hit traversal of coherent rays, single and in packets; and, when
// RAYSIFT_BENCH_SCENE names a scene (a mesh file or builtin:NAME), its
// 320x240 primary rays through embree and through kd-trees built with other
// SAH constants, the measurement the defaults of sah_builder.h come from.
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "bench_support.h"
#include "raysift/accel/accel.h"
#include "raysift/core/parallel.h"
#include "raysift/geometry/scene.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"

using namespace raysift;
using raysift::bench::random_scene;

namespace {

/// A 256x256 pinhole camera looking at the unit cube from z = -4.
std::vector<Ray> camera_rays() {
    std::vector<Ray> rays;
    for (int y = 0; y < 256; ++y)
        for (int x = 0; x < 256; ++x)
            rays.push_back({{0, 0, -4}, 0, {(x - 127.5f) / 256.0f, (y - 127.5f) / 256.0f, 1}});
    return rays;
}

void build(benchmark::State& state, const char* name) {
    const Scene scene = random_scene(size_t(state.range(0)));
    for (auto _ : state) benchmark::DoNotOptimize(build_accel(name, scene));
    state.SetItemsProcessed(state.iterations() * state.range(0));
}

void trace(benchmark::State& state, const char* name, TraceMode mode) {
    const Scene scene = random_scene(100000);
    const auto accel = build_accel(name, scene);
    const auto rays = camera_rays();
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) {
        accel->trace(Query::closest, rays, hits, {}, mode);
        benchmark::DoNotOptimize(hits.data());
    }
    state.SetItemsProcessed(state.iterations() * rays.size());
}

/// The scene RAYSIFT_BENCH_SCENE names and its primary rays, loaded once; null when unset.
struct SceneRays {
    Scene scene;
    std::vector<Ray> rays;
};
const SceneRays* shared_scene() {
    static const std::unique_ptr<SceneRays> loaded = []() -> std::unique_ptr<SceneRays> {
        const char* spec = std::getenv("RAYSIFT_BENCH_SCENE");
        if (!spec) return nullptr;
        auto s = std::make_unique<SceneRays>();
        s->scene = load_scene(std::string(spec));
        Camera camera{default_view(s->scene), 320, 240};
        s->rays = primary_rays(camera);
        return s;
    }();
    return loaded.get();
}

/// Primary rays of the shared scene through `name` built with `params` ("key=value,key=value").
void trace_shared_scene(benchmark::State& state, const char* name, const char* params) {
    const SceneRays* s = shared_scene();
    if (!s) return state.SkipWithError("RAYSIFT_BENCH_SCENE is not set");
    AccelConfig config;
    std::stringstream list(params);
    for (std::string kv; std::getline(list, kv, ',');)
        if (auto eq = kv.find('='); eq != std::string::npos) config.params[kv.substr(0, eq)] = kv.substr(eq + 1);
    with_threads(1, [&] {  // one thread, so CPU time and wall time agree
        const auto accel = build_accel(name, s->scene, config);
        std::vector<Hit> hits(s->rays.size());
        for (auto _ : state) {
            accel->trace(Query::closest, s->rays, hits);
            benchmark::DoNotOptimize(hits.data());
        }
        state.SetItemsProcessed(state.iterations() * s->rays.size());
        state.counters["bytes"] = double(accel->memory_bytes());
    });
}

}  // namespace

BENCHMARK_CAPTURE(trace_shared_scene, embree, "embree", "")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah, "kdtree-sah", "")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_scalar_leaves, "kdtree-sah", "kernel=scalar")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_kt25_refines1, "kdtree-sah", "traversal_cost=25,bad_refines=1")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_kt25, "kdtree-sah", "traversal_cost=25")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_kt60, "kdtree-sah", "traversal_cost=60")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_kt60_refines1, "kdtree-sah", "traversal_cost=60,bad_refines=1")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_kt100, "kdtree-sah", "traversal_cost=100")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_refines1, "kdtree-sah", "bad_refines=1")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, kdtree_sah_bonus05, "kdtree-sah", "empty_bonus=0.5")
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_shared_scene, embree_again, "embree", "")->Unit(benchmark::kMillisecond);

BENCHMARK_CAPTURE(build, kdtree_sah, "kdtree-sah")
    ->RangeMultiplier(4)
    ->Range(1 << 12, 1 << 18)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(build, kdtree_median, "kdtree-median")
    ->RangeMultiplier(4)
    ->Range(1 << 12, 1 << 18)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace, kdtree_sah_single, "kdtree-sah", TraceMode::single)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace, kdtree_sah_packet, "kdtree-sah", TraceMode::packet)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace, kdtree_median_single, "kdtree-median", TraceMode::single)->Unit(benchmark::kMillisecond);
