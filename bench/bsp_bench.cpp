// The study behind docs/bsp.md and docs/bounding-volumes.md: on the scene
// RAYSIFT_BENCH_SCENE names (a mesh file or builtin:NAME, with an optional
// @rotate=AXIS,DEGREES), its 320x240 primary rays through bsp, kdtree-sah,
// bvh8, embree and every bounding-volume kind: rays/s on one thread, inner
// nodes and triangles tested per ray, and for the bounding-volume kinds the
// volume tests and false-positive volume hits per ray (VolumeBvh::measure,
// after Kay & Kajiya 1986's cost model of bounding volumes).
#include <benchmark/benchmark.h>

#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/bounding_volumes/volume_bvh.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"

using namespace raysift;

namespace {

struct StudyScene {
    Scene scene;
    std::vector<Ray> rays;
};

/// The scene RAYSIFT_BENCH_SCENE names and its primary rays, loaded once; null when unset.
const StudyScene* study_scene() {
    static const std::unique_ptr<StudyScene> loaded = []() -> std::unique_ptr<StudyScene> {
        const char* spec = std::getenv("RAYSIFT_BENCH_SCENE");
        if (!spec) return nullptr;
        auto s = std::make_unique<StudyScene>();
        s->scene = load_scene(std::string(spec));
        s->rays = primary_rays(Camera{default_view(s->scene), 320, 240});
        return s;
    }();
    return loaded.get();
}

/// Primary rays through `name`: timed, then counted once.
void trace_study_scene(benchmark::State& state, const char* name) {
    const StudyScene* s = study_scene();
    if (!s) return state.SkipWithError("RAYSIFT_BENCH_SCENE is not set");
    with_threads(1, [&] {  // one thread, so CPU time and wall time agree
        const auto accel = build_accel(name, s->scene);
        std::vector<Hit> hits(s->rays.size());
        for (auto _ : state) {
            accel->trace(Query::closest, s->rays, hits);
            benchmark::DoNotOptimize(hits.data());
        }
        state.SetItemsProcessed(state.iterations() * s->rays.size());
        const double n = double(s->rays.size());
        state.counters["build_ms"] = accel->stats().build_ms;
        state.counters["bytes"] = double(accel->memory_bytes());
        if (accel->counts_traversal()) {
            std::vector<TraversalCounters> counters(s->rays.size());
            accel->trace(Query::closest, s->rays, hits, counters);
            double nodes = 0, tris = 0;
            for (const TraversalCounters& c : counters) nodes += c.nodes, tris += c.triangles;
            state.counters["nodes_per_ray"] = nodes / n;
            state.counters["tris_per_ray"] = tris / n;
        }
        if (const auto* v = dynamic_cast<const bv::VolumeBvh*>(accel.get())) {
            const bv::VolumeCounts c = v->measure(s->rays);
            state.counters["volume_tests_per_ray"] = c.volume_tests;
            state.counters["false_positives_per_ray"] = c.false_positives;
            state.counters["false_positive_rate"] = c.volume_hits > 0 ? c.false_positives / c.volume_hits : 0.0;
            state.counters["bytes_per_node"] = double(v->stride() * sizeof(float) + sizeof(bv::VolumeBvh::Topology));
        }
    });
}

}  // namespace

BENCHMARK_CAPTURE(trace_study_scene, bsp, "bsp")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, kdtree_sah, "kdtree-sah")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh8, "bvh8")->Unit(benchmark::kMillisecond);
#ifdef RAYSIFT_HAVE_EMBREE
BENCHMARK_CAPTURE(trace_study_scene, embree, "embree")->Unit(benchmark::kMillisecond);
#endif
BENCHMARK_CAPTURE(trace_study_scene, bvh_sphere, "bvh-sphere")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_aabb, "bvh-aabb")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_obb, "bvh-obb")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_kdop14, "bvh-kdop14")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_kdop18, "bvh-kdop18")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_kdop26, "bvh-kdop26")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(trace_study_scene, bvh_dobb, "bvh-dobb")->Unit(benchmark::kMillisecond);
