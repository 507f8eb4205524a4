// raysift bench: every structure on the three workloads of each scene
// (primary, shadow as occlusion, diffuse; render/workloads.h), with build
// time, memory and Mrays/s (the timing protocol of accel/timing.h: the
// median of R runs after one warm-up), and each figure as a ratio to
// embree, the speed bar, when it is in the run. A moving scene's rays get
// random times in the shutter (cli.h workload_times), and its default
// structures are those that trace motion. An --accel entry may carry its
// own parameters, NAME:KEY=VALUE[:KEY=VALUE...] (over --param), so that
// configurations of one structure run side by side with embree. With
// --rays, the workloads are .rays files instead (for example the camera,
// light, glossy and bounce rays `raysift render --dump-rays` writes), each
// named by its file's stem and traced with its times. On an instanced scene
// each structure is the bottom level of the two-level one (embree: Embree's
// instancing), or with --flatten one flat structure over its world triangles.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>

#include "cli.h"
#include "instanced.h"
#include "accel/directional/ray_reorder.h"
#include "raysift/accel/isa.h"
#include "raysift/accel/timing.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "raysift/render/workloads.h"

namespace raysift::cli {

namespace {

struct BenchFlags {
    std::vector<std::string> scenes;
    std::string accels;
    unsigned threads = 0;
    std::string res = "320x240";
    int repeat = 3;
    std::string mode = "single";
    std::string ray_order = "rows";
    BuildFlags build;
    uint64_t seed = 1;
    std::vector<std::string> ray_files;
    std::string reorder = "none";
    bool flatten = false;
    OutputChoice output;
};

/// The scene being benchmarked: flat, or instanced with its flat stand-in.
struct BenchScene {
    Scene flat;  ///< the scene, the flattened instanced one, or its bounds proxy
    std::optional<InstancedScene> instanced;
    bool flattened = false;  ///< an instanced scene benchmarked flat (--flatten)
    bool two_level() const { return instanced && !flattened; }
    /// Unique triangles of a two-level scene, else the flat scene's.
    uint64_t triangles() const { return two_level() ? instanced->unique_triangles() : flat.size(); }
};

struct Workload {
    std::string name;
    Query query;
    const std::vector<Ray>* rays;
    const std::vector<float>* times;  ///< empty for a static scene
};

struct Result {
    std::string accel;
    TraceMode mode;
    double build_ms = 0, memory_bytes = 0, bytes_per_triangle = 0;
    std::map<std::string, double> mrays;  // per workload
    std::map<std::string, double> ms;
};

/// Rays named light or shadow are occlusion rays; any other file is traced for closest hits.
Query ray_file_query(const std::string& stem) {
    return stem == "light" || stem == "shadow" ? Query::any : Query::closest;
}

std::vector<std::string> default_accels(const Scene& scene) {
    std::vector<std::string> names;
    for (const auto& info : accel_registry()) {
        if ((!info.reference || info.name == "embree") && (!scene.moving() || info.capabilities.motion))
            names.push_back(info.name);
    }
    return names;
}

/// One --accel entry: a structure and its parameters over --param's.
struct AccelSpec {
    std::string label, name;
    AccelConfig config;
};

/// "bvh8,motion-bvh:bounds=shutter" into specs (each name checked against the registry).
std::vector<AccelSpec> parse_accel_specs(const std::string& text, const AccelConfig& base) {
    std::vector<AccelSpec> specs;
    for (const std::string& label : parse_accel_list_with_params(text)) {
        const std::vector<std::string> parts = split(label, ':');
        AccelSpec spec{label, parts.front(), base};
        for (size_t i = 1; i < parts.size(); ++i)
            if (!add_param(spec.config, parts[i]))
                throw std::invalid_argument("--accel " + label + ": expected NAME:KEY=VALUE, got '" + parts[i] + "'");
        specs.push_back(std::move(spec));
    }
    return specs;
}

/// Builds one structure and times every workload in each mode, a result per mode.
std::vector<Result> bench_one(const AccelSpec& spec, const BenchScene& bench_scene,
                              const std::vector<Workload>& workloads, const BenchFlags& flags,
                              const std::vector<TraceMode>& modes, Progress& progress) {
    const Scene& scene = bench_scene.flat;
    const std::string label = scene.name + " " + spec.label + ": ";
    progress.set(label + "building");
    auto accel = bench_scene.two_level() ? build_instanced(*bench_scene.instanced, spec.name, spec.config)
                                         : build_accel(spec.name, scene, spec.config);
    std::vector<Result> results;
    for (TraceMode mode : modes) {
        Result r{spec.label,
                 mode,
                 accel->build_ms(),
                 double(accel->memory_bytes()),
                 double(accel->memory_bytes()) / double(std::max<uint64_t>(1, bench_scene.triangles())),
                 {},
                 {}};
        for (const Workload& w : workloads) {
            std::vector<Hit> hits(w.rays->size());
            // --reorder morton: the rays in Morton order, the sort's median time added to the trace's.
            const directional::ReorderTiming reordered =
                flags.reorder == "morton"
                    ? directional::time_morton_reorder(*w.rays, *w.times, scene.bounds(), flags.repeat)
                    : directional::ReorderTiming{};
            const std::vector<Ray>& rays = flags.reorder == "morton" ? reordered.rays : *w.rays;
            const std::vector<float>& times = flags.reorder == "morton" ? reordered.times : *w.times;
            TraceTiming t = time_trace(*accel, w.query, rays, times, hits, mode, flags.repeat, [&](int run) {
                progress.set(label + (run == 0 ? "warming up " + w.name
                                               : "tracing " + w.name + " " + std::to_string(run) + "/" +
                                                     std::to_string(flags.repeat)));
            });
            t.median_ms += reordered.median_ms;
            r.ms[w.name] = t.median_ms;
            r.mrays[w.name] = t.mrays_per_s();
        }
        results.push_back(std::move(r));
    }
    return results;
}

/// "12.3 (0.85x)" when there is a ratio, "12.3" otherwise.
std::string cell(double value, int digits, const Json& ratio) {
    std::string s = fixed(value, digits);
    if (ratio.is_number()) s += " (" + fixed(ratio.get<double>(), 2) + "x)";
    return s;
}

void report_scene(const BenchScene& bench_scene, const Camera& camera, const std::vector<Result>& results,
                  const std::vector<Workload>& workloads, const BenchFlags& flags, const AccelConfig& config,
                  const Machine& machine) {
    const Scene& scene = bench_scene.flat;
    // Each row is compared with embree in the same mode.
    auto embree_in = [&](TraceMode mode) -> const Result* {
        for (const auto& r : results)
            if (r.accel == "embree" && r.mode == mode) return &r;
        return nullptr;
    };
    const bool several_modes =
        std::any_of(results.begin(), results.end(), [&](const Result& r) { return r.mode != results.front().mode; });
    std::vector<Json> records;
    for (const Result& r : results) {
        const Result* embree = embree_in(r.mode);
        auto ratio = [&](const Result& row, double value, double reference) -> Json {
            if (!embree || &row == embree || !(reference > 0)) return nullptr;
            return rounded(value / reference, 3);
        };
        Json j{{"scene", scene.name},
               {"triangles", bench_scene.triangles()},
               {"time_steps", scene.time_step_count()},
               {"accel", r.accel},
               {"repeat", flags.repeat},
               {"mode", to_string(r.mode)},
               {"ray_order", flags.ray_order},
               {"quality", to_string(config.quality)},
               {"params", params_json(config)},
               {"cpu", machine.cpu},
               {"isa", kernel_isa()},
               {"threads", machine.threads}};
        if (flags.ray_files.empty()) {
            j["width"] = camera.width;
            j["height"] = camera.height;
        }
        if (bench_scene.instanced) {
            j["instances"] = bench_scene.instanced->instance_count();
            j["virtual_triangles"] = bench_scene.instanced->virtual_triangles();
            j["flattened"] = !bench_scene.two_level();
            j["bytes_per_instance"] = rounded(r.memory_bytes / double(bench_scene.instanced->instance_count()), 2);
        }
        j["build_ms"] = rounded(r.build_ms, 3);
        j["memory_bytes"] = uint64_t(r.memory_bytes);
        j["memory_mb"] = rounded(r.memory_bytes / 1e6, 3);
        j["bytes_per_triangle"] = rounded(r.bytes_per_triangle, 2);
        for (const Workload& w : workloads) {
            const std::string& n = w.name;
            j[n + "_rays"] = w.rays->size();
            j[n + "_ms"] = rounded(r.ms.at(n), 3);
            j[n + "_mrays_s"] = rounded(r.mrays.at(n), 3);
        }
        j["build_ms_vs_embree"] = embree ? ratio(r, r.build_ms, embree->build_ms) : Json(nullptr);
        j["memory_vs_embree"] = embree ? ratio(r, r.memory_bytes, embree->memory_bytes) : Json(nullptr);
        for (const Workload& w : workloads)
            j[w.name + "_vs_embree"] =
                embree ? ratio(r, r.mrays.at(w.name), embree->mrays.at(w.name)) : Json(nullptr);
        records.push_back(std::move(j));
    }
    if (!flags.output.table()) {
        for (const auto& j : records) print_json_line(j);
        return;
    }
    std::cout << scene.name << ": " << bench_scene.triangles() << " triangles, "
              << (bench_scene.instanced ? std::to_string(bench_scene.instanced->instance_count()) + " instances (" +
                                              std::to_string(bench_scene.instanced->virtual_triangles()) +
                                              " virtual triangles" + (bench_scene.two_level() ? "), " : ", flattened), ")
                                        : std::string())
              << (scene.moving() ? std::to_string(scene.time_step_count()) + " time steps, rays at random times, "
                                 : std::string())
              << (flags.ray_files.empty() ? std::to_string(camera.width) + "x" + std::to_string(camera.height)
                                          : std::string("rays from files"))
              << ", median of " << flags.repeat << " (Mrays/s; ratios to embree)\n";
    std::vector<std::string> columns{"accel", "build ms", "memory MB", "B/tri"};
    for (const Workload& w : workloads) columns.push_back(w.name);
    Table table(columns);
    for (const auto& j : records) {
        const std::string accel = j["accel"];
        std::vector<std::string> row{several_modes ? accel + " " + std::string(j["mode"]) : accel,
                                     cell(j["build_ms"], 1, j["build_ms_vs_embree"]),
                                     cell(j["memory_mb"], 2, j["memory_vs_embree"]), fixed(j["bytes_per_triangle"], 1)};
        for (const Workload& w : workloads)
            row.push_back(cell(j[w.name + "_mrays_s"], 2, j[w.name + "_vs_embree"]));
        table.add(row);
    }
    table.print();
    std::cout << '\n' << std::flush;
}

int run_bench(const BenchFlags& flags) {
    std::vector<TraceMode> modes;
    for (const std::string& m : split(flags.mode, ',')) modes.push_back(parse_trace_mode(m));
    const RayOrder order = parse_ray_order(flags.ray_order);
    const AccelConfig config = flags.build.config();
    std::vector<AccelSpec> named;
    if (!flags.accels.empty()) named = parse_accel_specs(flags.accels, config);
    parse_resolution(flags.res);  // a bad --res fails before any loading
    with_threads(flags.threads, [&] {
        const Machine machine = this_machine();
        if (flags.output.table()) std::cout << "machine: " << machine.cpu << ", " << machine.threads << " threads, " << kernel_isa()
                      << " kernels\n\n";
        for (const auto& spec : flags.scenes) {
            Progress progress("bench");
            BenchScene bench_scene;
            if (is_instanced_spec(spec)) {
                progress.set("loading " + spec);
                bench_scene.instanced = load_instanced_scene(spec);
                bench_scene.flat = flat_scene_for(*bench_scene.instanced, flags.flatten);
                bench_scene.flattened = flags.flatten;
            } else {
                bench_scene.flat = load_scenes({spec}, &progress);
            }
            const Scene& scene = bench_scene.flat;
            CameraFlags camera_flags;
            camera_flags.res = flags.res;
            const Camera camera = camera_flags.make(scene);
            Workloads w;
            WorkloadTimes times;
            std::vector<TimedRays> files;
            std::vector<Workload> workloads;
            if (!flags.ray_files.empty()) {
                for (const auto& path : flags.ray_files) files.push_back(read_timed_rays(path));
                for (size_t i = 0; i < files.size(); ++i) {
                    const std::string stem = std::filesystem::path(flags.ray_files[i]).stem().string();
                    workloads.push_back({stem, ray_file_query(stem), &files[i].rays, &files[i].times});
                }
            } else if (bench_scene.two_level()) {
                w = instanced_workloads(*bench_scene.instanced, camera, flags.seed, order, progress, times);
                workloads = {{"primary", Query::closest, &w.primary, &times.primary},
                             {"shadow", Query::any, &w.shadow, &times.shadow},
                             {"diffuse", Query::closest, &w.diffuse, &times.diffuse}};
            } else {
                const std::string tracer_name = best_tracer_name(scene);
                progress.set(scene.name + ": making the workloads with " + tracer_name);
                auto tracer = build_accel(tracer_name, scene);
                w = make_workloads(scene, *tracer, camera, flags.seed, order);
                times = workload_times(scene, *tracer, w.primary, flags.seed);
                workloads = {{"primary", Query::closest, &w.primary, &times.primary},
                             {"shadow", Query::any, &w.shadow, &times.shadow},
                             {"diffuse", Query::closest, &w.diffuse, &times.diffuse}};
            }
            std::vector<Result> results;
            std::vector<AccelSpec> specs = named;
            if (specs.empty())
                for (const auto& name : default_accels(scene)) specs.push_back({name, name, config});
            for (const AccelSpec& spec : specs)
                for (Result& r : bench_one(spec, bench_scene, workloads, flags, modes, progress))
                    results.push_back(std::move(r));
            progress.clear();
            report_scene(bench_scene, camera, results, workloads, flags, config, machine);
        }
    });
    return 0;
}

}  // namespace

void add_bench_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("bench", "Benchmark structures on each scene's primary, shadow and diffuse rays");
    auto flags = std::make_shared<BenchFlags>();
    cmd->add_option("scenes", flags->scenes, "scenes, each benchmarked on its own (mesh files or builtin:NAME)")
        ->required();
    cmd->add_option("--accel", flags->accels,
                    "comma-separated structures, each optionally NAME:KEY=VALUE[:KEY=VALUE...] with its own "
                    "parameters (default: every raysift structure and embree; brute-force only when named)");
    add_threads_flag(*cmd, flags->threads);
    cmd->add_option("--res", flags->res, "camera resolution WxH of the workloads")->capture_default_str();
    cmd->add_option("--repeat", flags->repeat, "timed runs per workload (after one warm-up); the median is reported")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000));
    cmd->add_option("--mode", flags->mode,
                    "single, packet, frustum or stream, or several comma-separated (each structure runs in each; "
                    "ratios are to embree in the same mode)")
        ->capture_default_str();
    cmd->add_option("--ray-order", flags->ray_order,
                    "rows, or tiles: primary rays in 16x16 pixel tiles, a chunk each (secondary rays follow them)")
        ->check(CLI::IsMember({"rows", "tiles"}))
        ->capture_default_str();
    flags->build.add_to(*cmd);
    cmd->add_option("--seed", flags->seed, "seed of the diffuse bounces")->capture_default_str();
    cmd->add_option("--rays", flags->ray_files,
                    ".rays files to trace instead of the generated workloads, each named by its stem (light.rays and "
                    "shadow.rays as occlusion rays, the others for closest hits; raysift render --dump-rays writes them)")
        ->check(CLI::ExistingFile);
    cmd->add_option("--reorder", flags->reorder,
                    "none, or morton: sort each workload's rays along a 5D Morton curve first (the sort is timed)")
        ->check(CLI::IsMember({"none", "morton"}))
        ->capture_default_str();
    add_flatten_flag(*cmd, flags->flatten);
    cmd->add_flag("--json", flags->output.force_json, "JSON lines even on a terminal");
    cmd->add_flag("--table", flags->output.force_table, "a table even when not on a terminal");
    cmd->callback([&run, flags] { run = [flags] { return run_bench(*flags); }; });
}

}  // namespace raysift::cli
