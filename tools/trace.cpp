// raysift trace: builds one structure over a scene, traces a .rays file
// through it (closest hit or occlusion) by the timing protocol of
// accel/timing.h, prints one JSON record of the build and trace figures and
// optionally writes the .hits file. Rays of a version-2 file are traced at
// their times (a static scene ignores them).
#include "cli.h"
#include "raysift/accel/timing.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"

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
    std::string out;
};

bool ends_with(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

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

    Progress progress("trace");
    Scene scene = load_scenes(scenes, &progress);
    progress.set("reading " + rays_path);
    const TimedRays timed = read_timed_rays(rays_path);
    const std::vector<Ray>& rays = timed.rays;
    std::vector<Hit> hits(rays.size());
    const Query query = flags.occluded ? Query::any : Query::closest;
    Json record;
    with_threads(flags.threads, [&] {
        progress.set(scene.name + ": building " + flags.accel);
        auto accel = build_accel(flags.accel, scene, config);
        const TraceTiming timing = time_trace(*accel, query, rays, timed.times, hits, mode, flags.repeat, [&](int run) {
            progress.set(scene.name + " " + flags.accel + ": " +
                         (run == 0 ? std::string("warming up")
                                   : "tracing " + std::to_string(run) + "/" + std::to_string(flags.repeat)));
        });
        size_t hit_count = 0;
        for (const Hit& h : hits) hit_count += h.is_hit();
        record = {{"accel", flags.accel},
                  {"scene", scene.name},
                  {"triangles", scene.size()},
                  {"time_steps", scene.time_step_count()},
                  {"rays", rays.size()},
                  {"timed_rays", !timed.times.empty()},
                  {"hits", hit_count},
                  {"threads", current_threads()},
                  {"quality", to_string(config.quality)},
                  {"params", params_json(config)},
                  {"build_ms", rounded(accel->build_ms(), 3)},
                  {"trace_ms", rounded(timing.median_ms, 3)},
                  {"mrays_s", rounded(timing.mrays_per_s(), 6)},
                  {"memory_bytes", accel->memory_bytes()},
                  {"query", flags.occluded ? "any" : "closest"},
                  {"mode", to_string(mode)},
                  {"repeat", flags.repeat}};
    });
    if (!flags.out.empty()) {
        progress.set("writing " + flags.out);
        write_hits(flags.out, hits);
    }
    print_json_line(record);
    return 0;
}

}  // namespace

void add_trace_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("trace", "Build a structure, trace a .rays file through it, print the figures");
    auto flags = std::make_shared<TraceFlags>();
    cmd->add_option("inputs", flags->inputs, "scene specs, then the .rays file")->required();
    cmd->add_option("--accel", flags->accel, "the structure (see raysift list)")->required();
    flags->build.add_to(*cmd);
    cmd->add_flag("--occluded", flags->occluded, "occlusion (any-hit) queries instead of closest hits");
    cmd->add_option("--mode", flags->mode, "single or packet")->capture_default_str();
    add_threads_flag(*cmd, flags->threads);
    cmd->add_option("--repeat", flags->repeat, "timed traces (after one warm-up); trace_ms is their median")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000));
    cmd->add_option("-o,--output", flags->out, "write the hits to this .hits file");
    cmd->callback([&run, flags] { run = [flags] { return run_trace(*flags); }; });
}

}  // namespace raysift::cli
