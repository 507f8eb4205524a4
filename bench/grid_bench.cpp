// Micro-benchmarks of the grid family and the octree: build time and
// primary-ray throughput on builtin:teapot-stadium and a random soup, each
// structure with the same camera rays, so their ratios can be read directly;
// and the stadium sweep (docs/grids.md): every grid, the octree, kdtree-sah,
// bvh8 and embree on builtin:stadium-S scenes, S = 10 to 100,000, 128 x 128
// primary rays, with cells (nodes) visited and triangles tested per ray,
// build time and memory as counters.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/parallel.h"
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

void stadium_one_thread(benchmark::State& state, const std::string& accel, const AccelConfig& config,
                        const std::string& spec) {
    const Scene& s = scene(spec);
    auto a = build_accel(accel, s, config);
    const auto rays = primary_rays(Camera{default_view(s), 128, 128});
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalCounters> counters(rays.size());
    a->trace(Query::closest, rays, hits, counters);
    double nodes = 0, triangles = 0;
    for (const auto& c : counters) nodes += c.nodes, triangles += c.triangles;
    for (auto _ : state) a->intersect(rays, hits);
    const double n = double(rays.size());
    state.counters["Mrays/s"] = benchmark::Counter(n * double(state.iterations()) * 1e-6, benchmark::Counter::kIsRate);
    state.counters["cells/ray"] = nodes / n;
    state.counters["tris/ray"] = triangles / n;
    state.counters["build_ms"] = a->stats().build_ms;
    state.counters["MB"] = double(a->memory_bytes()) * 1e-6;
}

// One structure on one stadium scene, on one thread: the trace timed, one counted trace for the per-ray figures.
void stadium(benchmark::State& state, const std::string& accel, const AccelConfig& config, const std::string& spec) {
    with_threads(1, [&] { stadium_one_thread(state, accel, config, spec); });
}

void register_stadium_sweep() {
    struct Entry {
        const char* label;
        const char* name;
        AccelConfig config;
    };
    AccelConfig cell_bounds;
    cell_bounds.params["leaf_bounds"] = "cell";
    const std::vector<Entry> entries{{"grid", "grid", {}},
                                     {"grid2", "grid2", {}},
                                     {"grid2-cell-bounds", "grid2", cell_bounds},
                                     {"grid-irregular", "grid-irregular", {}},
                                     {"grid-nested", "grid-nested", {}},
                                     {"octree", "octree", {}},
                                     {"kdtree-sah", "kdtree-sah", {}},
                                     {"bvh8", "bvh8", {}},
                                     {"embree", "embree", {}}};
    const auto& known = accel_registry();
    for (const char* object : {"", "-teapot", "-bunny"})
        for (const char* scale : {"10", "100", "1000", "10000", "100000"}) {
            const std::string spec = std::string("builtin:stadium-") + scale + object;
            for (const Entry& e : entries) {
                if (std::none_of(known.begin(), known.end(), [&](const AccelInfo& i) { return i.name == e.name; }))
                    continue;  // embree not built in
                benchmark::RegisterBenchmark((std::string("GridStadium/") + e.label + "/" + spec).c_str(), stadium,
                                             std::string(e.name), e.config, spec)
                    ->Unit(benchmark::kMillisecond);
            }
        }
}

void register_all() {
    register_stadium_sweep();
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
