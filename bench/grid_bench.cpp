// Micro-benchmarks of the grid family and the octree: build time and
// primary-ray throughput on builtin:teapot-stadium and a random soup, each
// structure with the same camera rays, so their ratios can be read directly.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"

namespace {

using namespace raysift;

const Scene& scene(const std::string& spec) {
    static std::map<std::string, Scene> cache;
    auto it = cache.find(spec);
    if (it == cache.end()) it = cache.emplace(spec, load_scene(spec)).first;
    return it->second;
}

void build(benchmark::State& state, const std::string& accel, const std::string& spec) {
    const Scene& s = scene(spec);
    for (auto _ : state) benchmark::DoNotOptimize(build_accel(accel, s));
    state.counters["Mtris/s"] =
        benchmark::Counter(double(s.size()) * double(state.iterations()) * 1e-6, benchmark::Counter::kIsRate);
}

void primary(benchmark::State& state, const std::string& accel, const std::string& spec) {
    const Scene& s = scene(spec);
    auto a = build_accel(accel, s);
    const auto rays = primary_rays(Camera{default_view(s), 320, 240});
    std::vector<Hit> hits(rays.size());
    for (auto _ : state) a->intersect(rays, hits);
    state.counters["Mrays/s"] =
        benchmark::Counter(double(rays.size()) * double(state.iterations()) * 1e-6, benchmark::Counter::kIsRate);
}

void register_all() {
    for (const char* spec : {"builtin:teapot-stadium", "builtin:random-100000"})
        for (const char* accel : {"grid", "grid2", "grid-irregular", "octree"}) {
            benchmark::RegisterBenchmark((std::string("GridBuild/") + accel + "/" + spec).c_str(), build, accel, spec)
                ->Unit(benchmark::kMillisecond);
            benchmark::RegisterBenchmark((std::string("GridPrimary/") + accel + "/" + spec).c_str(), primary, accel,
                                         spec)
                ->Unit(benchmark::kMillisecond);
        }
}

const int kRegistered = (register_all(), 0);

}  // namespace
