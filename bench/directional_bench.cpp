// The costs of the directional structures that `raysift bench` does not
// show: the light buffer's build per light (Haines and Greenberg 1986), ray
// classification's lazy preprocessing, memory and candidates per ray over
// its memory budget (Arvo and Kirk 1987), and the item buffer's first hits
// against bvh8's (Weghorst, Hooper and Greenberg 1984). On a real scene:
//   RAYSIFT_BENCH_SCENE=path/to/scene.obj RAYSIFT_BENCH_RAYS=folder
//   raysift_microbench --benchmark_filter=Directional
// where the folder holds primary.rays, shadow.rays and diffuse.rays (raysift
// rays writes them). Without the variables, they are skipped.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdlib>
#include <map>
#include <optional>

#include "raysift/accel/accel.h"
#include "accel/directional/direction_cube.h"
#include "accel/directional/ray_reorder.h"
#include "raysift/accel/timing.h"
#include "raysift/io/mesh.h"
#include "raysift/io/ray_files.h"
#include "raysift/render/camera.h"
#include "raysift/render/item_buffer.h"

namespace {

using namespace raysift;

const char* env(const char* name) {
    const char* v = std::getenv(name);
    return v && *v ? v : nullptr;
}

const Scene* bench_scene() {
    static const Scene scene = env("RAYSIFT_BENCH_SCENE") ? load_scene(std::string(env("RAYSIFT_BENCH_SCENE"))) : Scene{};
    return env("RAYSIFT_BENCH_SCENE") ? &scene : nullptr;
}

const std::vector<Ray>& bench_rays(const std::string& workload) {
    static std::map<std::string, std::vector<Ray>> cache;
    auto it = cache.find(workload);
    if (it == cache.end())
        it = cache.emplace(workload, read_rays(std::string(env("RAYSIFT_BENCH_RAYS")) + "/" + workload + ".rays")).first;
    return it->second;
}

double ms_since(std::chrono::steady_clock::time_point start) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

double figure(const Accel& accel, const std::string& name) {
    for (const auto& [key, value] : accel.stats().figures)
        if (key == name) return value;
    return 0;
}

bool skip(benchmark::State& state) {
    if (bench_scene() && env("RAYSIFT_BENCH_RAYS")) return false;
    state.SkipWithError("set RAYSIFT_BENCH_SCENE and RAYSIFT_BENCH_RAYS");
    return true;
}

/// The light buffer built for the light of shadow.rays, at range(0) cells per face edge.
void DirectionalLightBufferBuild(benchmark::State& state) {
    if (skip(state)) return;
    const std::optional<Vec3> light = directional::common_end_point(bench_rays("shadow"));
    if (!light) return state.SkipWithError("shadow.rays do not end at one point");
    AccelConfig config;
    config.params = {{"res", std::to_string(state.range(0))},
                     {"light", std::to_string(light->x) + "," + std::to_string(light->y) + "," + std::to_string(light->z)}};
    for (auto _ : state) {
        const auto accel = build_accel("lightbuffer", *bench_scene(), config);
        state.counters["light_build_ms"] = figure(*accel, "light build ms");
        state.counters["entries_per_cell"] = figure(*accel, "entries per cell");
        state.counters["memory_mb"] = double(accel->memory_bytes()) / 1e6;
    }
}
BENCHMARK(DirectionalLightBufferBuild)->Arg(64)->Arg(128)->Arg(256)->Arg(512)->Iterations(1)->Unit(benchmark::kMillisecond);

/// Ray classification at a budget of range(0) MB on workload range(1)
/// (0 primary, 1 shadow, 2 diffuse): the first trace pays the lazy build.
void DirectionalRayClassification(benchmark::State& state) {
    if (skip(state)) return;
    static const char* kWorkloads[] = {"primary", "shadow", "diffuse"};
    const std::vector<Ray>& rays = bench_rays(kWorkloads[state.range(1)]);
    const Query query = state.range(1) == 1 ? Query::any : Query::closest;
    AccelConfig config;
    config.params = {{"memory_mb", std::to_string(state.range(0))}};
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) {
        const auto accel = build_accel("ray-classification", *bench_scene(), config);
        auto start = std::chrono::steady_clock::now();
        accel->trace(query, rays, hits);
        const double first_ms = ms_since(start);
        start = std::chrono::steady_clock::now();
        accel->trace(query, rays, hits);
        const double warm_ms = ms_since(start);
        state.counters["build_ms"] = accel->build_ms();
        state.counters["lazy_build_ms"] = first_ms - warm_ms;
        state.counters["warm_mrays_s"] = double(rays.size()) / (warm_ms * 1e3);
        state.counters["memory_mb"] = double(accel->memory_bytes()) / 1e6;
        state.counters["candidates_per_ray"] = figure(*accel, "candidates per ray");
        state.counters["budget_stops"] = figure(*accel, "budget stops");
    }
}
BENCHMARK(DirectionalRayClassification)
    ->ArgsProduct({{32, 128, 512, 2048}, {0, 1, 2}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

/// The item buffer of the scene's view at 320x240 against bvh8 on the same primary rays.
void DirectionalItemBuffer(benchmark::State& state) {
    if (skip(state)) return;
    const Scene& scene = *bench_scene();
    const Camera camera{default_view(scene), 320, 240};
    const std::vector<Ray> rays = primary_rays(camera);
    const auto bvh = build_accel("bvh8", scene);
    std::vector<Hit> want(rays.size());
    auto start = std::chrono::steady_clock::now();
    bvh->intersect(rays, want);
    const double bvh_ms = ms_since(start);
    for (auto _ : state) {
        start = std::chrono::steady_clock::now();
        const ItemBuffer items = rasterise_items(scene, camera);
        const double raster_ms = ms_since(start);
        const std::vector<Hit> got = item_buffer_hits(scene, items, rays);
        size_t agree = 0;
        for (size_t i = 0; i < rays.size(); ++i) agree += got[i].prim == want[i].prim;
        state.counters["raster_ms"] = raster_ms;
        state.counters["bvh8_trace_ms"] = bvh_ms;
        state.counters["bvh8_build_ms"] = bvh->build_ms();
        state.counters["agree_pct"] = 100.0 * double(agree) / double(rays.size());
    }
}
BENCHMARK(DirectionalItemBuffer)->Iterations(3)->Unit(benchmark::kMillisecond);

/// Morton reordering against the unsorted batch, on structure range(0)
/// (0 bvh8, 1 embree) and the rays of `diffuse-shuffled.rays` (range(1) = 1)
/// or `diffuse.rays` (0): sorted and unsorted traces interleaved, seven of
/// each, medians; the sorted time includes the sort, gather and scatter.
void DirectionalMortonReorder(benchmark::State& state) {
    if (skip(state)) return;
    const auto accel = build_accel(state.range(0) == 0 ? "bvh8" : "embree", *bench_scene());
    const std::vector<Ray>& rays = bench_rays(state.range(1) ? "diffuse-shuffled" : "diffuse");
    std::vector<Hit> hits(rays.size()), sorted_hits(rays.size());
    for (auto _ : state) {
        std::vector<double> plain_ms, sorted_ms;
        for (int run = 0; run < 8; ++run) {
            auto start = std::chrono::steady_clock::now();
            accel->intersect(rays, hits);
            if (run > 0) plain_ms.push_back(ms_since(start));
            start = std::chrono::steady_clock::now();
            const std::vector<uint32_t> order = directional::morton_order(rays, bench_scene()->bounds());
            const std::vector<Ray> sorted = directional::gather(rays, order);
            accel->intersect(sorted, sorted_hits);
            directional::scatter(sorted_hits, order, hits);
            if (run > 0) sorted_ms.push_back(ms_since(start));
        }
        state.counters["unsorted_mrays_s"] = double(rays.size()) / (median(plain_ms) * 1e3);
        state.counters["sorted_mrays_s"] = double(rays.size()) / (median(sorted_ms) * 1e3);
        state.counters["speedup"] = median(plain_ms) / median(sorted_ms);
    }
}
BENCHMARK(DirectionalMortonReorder)->ArgsProduct({{0, 1}, {0, 1}})->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace
