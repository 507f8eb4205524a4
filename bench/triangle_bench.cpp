// Micro-benchmark of the watertight ray/triangle test.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "geometry/watertight.h"

using namespace raysift;

static void BM_WatertightTriangle(benchmark::State& state) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<Triangle> tris(1024);
    for (auto& t : tris) t = {{u(rng), u(rng), 1 + u(rng)}, {u(rng), u(rng), 1 + u(rng)}, {u(rng), u(rng), 1 + u(rng)}};
    Ray ray{{0, 0, -1}, 0, {0.01f, 0.02f, 1}, 100};
    WatertightRay w(ray);
    TriangleHit h;
    for (auto _ : state) {
        int hits = 0;
        for (const auto& t : tris) hits += intersect_triangle(w, t, 0, 100, h);
        benchmark::DoNotOptimize(hits);
    }
    state.SetItemsProcessed(state.iterations() * tris.size());
}
BENCHMARK(BM_WatertightTriangle);
