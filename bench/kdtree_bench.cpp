// Micro-benchmarks of the kd-tree: SAH and median builds on random
// triangles (the per-triangle build time should grow with log N), and
// closest-hit traversal of coherent rays, single and in packets.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/geometry/scene.h"

using namespace raysift;

namespace {

Scene random_scene(size_t n) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> pos(-1, 1), off(-0.02f, 0.02f);
    Scene s;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 c{pos(rng), pos(rng), pos(rng)};
        s.add_triangle(c + Vec3{off(rng), off(rng), off(rng)}, c + Vec3{off(rng), off(rng), off(rng)},
                       c + Vec3{off(rng), off(rng), off(rng)});
    }
    return s;
}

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

}  // namespace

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
