// raysift trace: builds one structure over a scene, traces a .rays file
// through it (closest hit or occlusion) by the timing protocol of
// accel/timing.h, prints one JSON record of the build and trace figures and
// optionally writes the .hits file. Rays of a version-2 file are traced at
// their times (a static scene ignores them). On an instanced scene the
// structure is the two-level one over it (--flatten: flat over its world
// triangles), and the .hits file is version 2 with each hit's instance and
// geometry (shared/spec/ray-files.md).
#include <algorithm>
#include <chrono>
#include <optional>

#include "cli.h"
#include "instanced.h"
#include "accel/data_parallel.h"
#include "raysift/accel/isa.h"
#include "raysift/accel/timing.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "trace_mpi.h"

namespace raysift::cli {

namespace {

struct TraceFlags {
    std::vector<std::string> inputs;
    std::string accel;
    BuildFlags build;
    bool occluded = false;
    std::string mode = "single";
    unsigned threads = 0;
    int repeat = 1;
    int partitions = 0;
    bool flatten = false;
    bool counters = false;
    std::string out;
};

/// Mean nodes and triangle tests per ray, from one more, counted, trace
/// (the structure counts its traversal: checked before the timed traces).
Json traversal_counts(const Accel& accel, Query query, std::span<const Ray> rays, std::span<const float> times,
                      TraceMode mode) {
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalCounters> counters(rays.size());
    accel.trace(query, rays, times, hits, counters, mode);
    double nodes = 0, triangles = 0;
    for (const TraversalCounters& c : counters) nodes += double(c.nodes), triangles += double(c.triangles);
    const double n = rays.empty() ? 1.0 : double(rays.size());
    return {{"nodes_per_ray", rounded(nodes / n, 3)}, {"triangles_per_ray", rounded(triangles / n, 3)}};
}

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

/// The figures of forwarding rays between parts, per ray.
Json forwarding_json(uint64_t rays, uint64_t visits, uint64_t forwards, int rounds) {
    const double n = rays ? double(rays) : 1.0;
    return {{"rounds", rounds},
            {"visits_per_ray", rounded(double(visits) / n, 4)},
            {"forwards_per_ray", rounded(double(forwards) / n, 4)},
            {"forwarded_bytes_per_ray", rounded(double(forwards * sizeof(TravellingRay)) / n, 2)}};
}

/// Busiest over mean: 1 when every part traces as many rays as the others.
double imbalance(const std::vector<uint64_t>& load) {
    uint64_t total = 0, most = 0;
    for (uint64_t v : load) {
        total += v;
        most = std::max(most, v);
    }
    return total ? double(most) * double(load.size()) / double(total) : 1.0;
}

/// --partitions N: the data-parallel trace of N ranks, simulated in this process.
Json trace_partitioned(const TraceFlags& flags, const Scene& scene, std::span<const Ray> rays, Query query,
                       const AccelConfig& config, std::vector<Hit>& hits, Progress& progress) {
    progress.set(scene.name + ": building " + std::to_string(flags.partitions) + " parts of " + flags.accel);
    const auto build_start = std::chrono::steady_clock::now();
    const DataParallelTracer tracer(scene, flags.partitions, flags.accel, config);
    const double build_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - build_start).count();
    ForwardingFigures figures;
    std::vector<double> ms;
    for (int run = 0; run <= flags.repeat; ++run) {  // run 0 warms up
        progress.set(scene.name + ": tracing through " + std::to_string(flags.partitions) + " parts");
        const auto start = std::chrono::steady_clock::now();
        figures = tracer.trace(query, rays, hits);
        if (run > 0)
            ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    }
    std::nth_element(ms.begin(), ms.begin() + ptrdiff_t(ms.size() / 2), ms.end());
    const double median = ms[ms.size() / 2];
    Json parts = Json::array();
    uint64_t most_memory = 0;
    for (size_t p = 0; p < tracer.parts().size(); ++p) {
        const uint64_t memory = tracer.parts()[p].scene.empty() ? 0 : tracer.memory_bytes(p);
        most_memory = std::max(most_memory, memory);
        parts.push_back({{"part", p},
                         {"triangles", tracer.parts()[p].scene.size()},
                         {"memory_bytes", memory},
                         {"visits", figures.visits_per_part[p]}});
    }
    Json record = {{"partitions", flags.partitions},
                   {"build_ms", rounded(build_ms, 3)},
                   {"trace_ms", rounded(median, 3)},
                   {"mrays_s", rounded(median > 0 ? double(rays.size()) / median / 1e3 : 0.0, 6)},
                   {"largest_part_memory_bytes", most_memory},
                   {"imbalance", rounded(imbalance(figures.visits_per_part), 3)},
                   {"parts", parts}};
    record.update(forwarding_json(figures.rays, figures.visits, figures.forwards, figures.rounds));
    return record;
}

#ifdef RAYSIFT_HAVE_MPI
/// Under mpirun: one part per rank, rays forwarded between the ranks.
Json trace_on_ranks(const MpiSession& session, Scene scene, std::span<const Ray> rays, Query query,
                    const std::string& accel, const AccelConfig& config, std::vector<Hit>& hits) {
    DistributedTrace t = trace_over_ranks(session, std::move(scene), rays, query, accel, config);
    if (session.rank() != 0) return {};
    hits = std::move(t.hits);
    Json ranks = Json::array();
    std::vector<uint64_t> load;
    uint64_t visits = 0, forwards = 0, most_memory = 0;
    for (size_t r = 0; r < t.ranks.size(); ++r) {
        const RankShare& s = t.ranks[r];
        ranks.push_back({{"rank", r},
                         {"triangles", s.triangles},
                         {"memory_bytes", s.memory_bytes},
                         {"visits", s.visits},
                         {"trace_seconds", rounded(s.trace_seconds, 4)},
                         {"build_ms", rounded(s.build_ms, 3)}});
        load.push_back(s.visits);
        visits += s.visits;
        forwards += s.forwards;
        most_memory = std::max(most_memory, s.memory_bytes);
    }
    Json record = {{"ranks", ranks},
                   {"partitions", t.ranks.size()},
                   {"trace_ms", rounded(t.seconds * 1e3, 3)},
                   {"mrays_s", rounded(t.seconds > 0 ? double(rays.size()) / t.seconds / 1e6 : 0.0, 6)},
                   {"largest_part_memory_bytes", most_memory},
                   {"imbalance", rounded(imbalance(load), 3)}};
    record.update(forwarding_json(rays.size(), visits, forwards, t.rounds));
    return record;
}
#endif

int run_trace(const TraceFlags& flags) {
    // The last positional that is a .rays file is the ray file; every other one is part of the scene.
    std::vector<std::string> scenes = flags.inputs;
    if (scenes.size() < 2 || !ends_with(scenes.back(), ".rays"))
        throw std::invalid_argument("expected SCENE... RAYS.rays (the last input must be a .rays file)");
    const std::string rays_path = scenes.back();
    scenes.pop_back();
    const TraceMode mode = parse_trace_mode(flags.mode);
    const AccelConfig config = flags.build.config();
    find_accel(flags.accel);  // an unknown name fails before any loading
    if (flags.counters && flags.partitions > 0)
        throw std::invalid_argument("--counters counts one structure's traversal, without --partitions");

#ifdef RAYSIFT_HAVE_MPI
    std::optional<MpiSession> mpi;
    if (mpi_launched()) mpi.emplace();
    const bool lead = !mpi || mpi->rank() == 0;
#else
    const bool lead = true;
#endif
    try {
        Progress progress("trace");
        std::optional<InstancedScene> instanced;
        Scene scene;
        if (scenes.size() == 1 && is_instanced_spec(scenes[0])) {
            progress.set("loading " + scenes[0]);
            instanced = load_instanced_scene(scenes[0]);
            scene = flat_scene_for(*instanced, flags.flatten);
        } else {
            scene = load_scenes(scenes, &progress);
        }
        const bool two_level = instanced && !flags.flatten;
#ifdef RAYSIFT_HAVE_MPI
        const bool distributed = mpi.has_value();
#else
        const bool distributed = false;
#endif
        if (two_level && (flags.partitions > 0 || distributed))
            throw std::invalid_argument("an instanced scene is traced in one process, without --partitions");
        if (flags.counters && distributed)
            throw std::invalid_argument("--counters counts one structure's traversal, in one process");
        std::vector<HitIds> ids;
        progress.set("reading " + rays_path);
        const TimedRays timed = read_timed_rays(rays_path);
        const std::vector<Ray>& rays = timed.rays;
        std::vector<Hit> hits(rays.size());
        const Query query = flags.occluded ? Query::any : Query::closest;
        const bool partitioned = flags.partitions > 0;
        Json record;
        const std::string scene_name = scene.name;  // the MPI tracer keeps only its region of the scene
        const size_t triangles = two_level ? instanced->unique_triangles() : scene.size();
        auto describe = [&](Json figures) {
            size_t hit_count = 0;
            for (const Hit& h : hits) hit_count += h.is_hit();
            Json head = {{"accel", flags.accel},
                         {"scene", scene_name},
                         {"triangles", triangles},
                         {"rays", rays.size()},
                         {"hits", hit_count},
                         {"threads", current_threads()},
                         {"isa", kernel_isa()},
                         {"query", flags.occluded ? "any" : "closest"}};
            head.update(figures);
            return head;
        };
        with_threads(flags.threads, [&] {
#ifdef RAYSIFT_HAVE_MPI
            if (mpi) {
                record = trace_on_ranks(*mpi, std::move(scene), rays, query, flags.accel, config, hits);
                if (lead) record = describe(record);
                return;
            }
#endif
            if (partitioned) {
                record = describe(trace_partitioned(flags, scene, rays, query, config, hits, progress));
                return;
            }
            progress.set(scene.name + ": building " + flags.accel);
            auto accel = two_level ? build_instanced(*instanced, flags.accel, config) : build_accel(flags.accel, scene, config);
            if (flags.counters && !accel->counts_traversal())
                throw std::invalid_argument("--counters: " + flags.accel + " does not count its traversal");
            const TraceTiming timing =
                time_trace(*accel, query, rays, timed.times, hits, mode, flags.repeat, [&](int run) {
                    progress.set(scene.name + " " + flags.accel + ": " +
                                 (run == 0 ? std::string("warming up")
                                           : "tracing " + std::to_string(run) + "/" + std::to_string(flags.repeat)));
                });
            size_t hit_count = 0;
            for (const Hit& h : hits) hit_count += h.is_hit();
            Json figures = Json::object();  // after the traces: the wrappers count the rays they answered
            for (const auto& [key, value] : accel->stats().figures) figures[key] = rounded(value, 4);
            if (const auto* two = dynamic_cast<const InstancedAccel*>(accel.get()); two && !flags.out.empty()) {
                ids.resize(rays.size());
                two->trace_instanced(query, rays, hits, ids, timed.times);
            } else if (two_level && !flags.out.empty()) {
                throw std::invalid_argument("--output on an instanced scene needs a raysift structure (" +
                                            flags.accel + " reports no instance ids)");
            }
            record = {{"accel", flags.accel},
                      {"scene", scene.name},
                      {"triangles", triangles},
                      {"time_steps", scene.time_step_count()},
                      {"rays", rays.size()},
                      {"timed_rays", !timed.times.empty()},
                      {"hits", hit_count},
                      {"threads", current_threads()},
                      {"isa", kernel_isa()},
                      {"quality", to_string(config.quality)},
                      {"params", params_json(config)},
                      {"build_ms", rounded(accel->build_ms(), 3)},
                      {"trace_ms", rounded(timing.median_ms, 3)},
                      {"mrays_s", rounded(timing.mrays_per_s(), 6)},
                      {"memory_bytes", accel->memory_bytes()},
                      {"query", flags.occluded ? "any" : "closest"},
                      {"mode", to_string(mode)},
                      {"repeat", flags.repeat},
                      {"figures", figures}};
            if (flags.counters) record["counters"] = traversal_counts(*accel, query, rays, timed.times, mode);
        });
        if (!lead) return 0;
        if (!flags.out.empty()) {
            progress.set("writing " + flags.out);
            write_hits(flags.out, hits, ids);
        }
        progress.clear();
        print_json_line(record);
        return 0;
    } catch (...) {
        if (lead) throw;
        return 1;  // every rank meets the same bad input: rank 0 says it
    }
}

}  // namespace

void add_trace_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("trace", "Build a structure, trace a .rays file through it, print the figures");
    auto flags = std::make_shared<TraceFlags>();
    cmd->add_option("inputs", flags->inputs, "scene specs, then the .rays file")->required();
    cmd->add_option("--accel", flags->accel, "the structure (see raysift list)")->required();
    flags->build.add_to(*cmd);
    cmd->add_flag("--occluded", flags->occluded, "occlusion (any-hit) queries instead of closest hits");
    cmd->add_option("--mode", flags->mode, "single, packet, frustum or stream (see docs/cli.md)")
        ->capture_default_str();
    add_threads_flag(*cmd, flags->threads);
    cmd->add_option("--repeat", flags->repeat, "timed traces (after one warm-up); trace_ms is their median")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000));
    cmd->add_option("--partitions", flags->partitions,
                    "trace as N ranks of a data-parallel renderer would, in this process: the scene cut into N "
                    "parts, one structure each, rays forwarded between them (under mpirun: one part per rank)")
        ->check(CLI::Range(1, 4096));
    add_flatten_flag(*cmd, flags->flatten);
    cmd->add_option("-o,--output", flags->out, "write the hits to this .hits file");
    cmd->add_flag("--counters", flags->counters,
                  "after the timed traces, one counted trace: mean nodes and triangle tests per ray (not timed)");
    cmd->callback([&run, flags] { run = [flags] { return run_trace(*flags); }; });
}

}  // namespace raysift::cli
