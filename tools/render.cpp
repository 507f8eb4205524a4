// raysift render: a picture of a scene through a structure (render/render.h):
// eye light, normals, ambient occlusion, or the traversal-cost heatmap.
#include "raysift/render/render.h"

#include <filesystem>
#include <limits>

#include "cli.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"

namespace raysift::cli {

namespace {

struct RenderFlags {
    std::vector<std::string> scenes;
    std::string accel;
    BuildFlags build;
    std::string mode = "eyelight";
    std::string metric = "cost";
    CameraFlags camera;
    float heat_max = 0;
    int ao_samples = 8;
    uint64_t seed = 1;
    unsigned threads = 0;
    std::string out;
};

HeatmapMetric parse_metric(const std::string& s) {
    if (s == "cost") return HeatmapMetric::cost;
    if (s == "cycles") return HeatmapMetric::cycles;
    throw std::invalid_argument("--metric: unknown metric '" + s + "' (expected cost or cycles)");
}

/// The structure pictures are made with when none is named: the 8-wide BVH
/// when it is built in, else the best available tracer.
std::string default_render_accel() {
    for (const auto& info : accel_registry())
        if (info.name == "bvh8") return info.name;
    return best_tracer_name();
}

int run_render(const RenderFlags& flags) {
    RenderOptions options;
    options.mode = parse_render_mode(flags.mode);
    options.metric = parse_metric(flags.metric);
    options.heat_max = flags.heat_max;
    options.ao_samples = flags.ao_samples;
    options.seed = flags.seed;
    const AccelConfig config = flags.build.config();
    if (!flags.accel.empty()) find_accel(flags.accel);
    parse_resolution(flags.camera.res);
    const auto folder = std::filesystem::path(flags.out).parent_path();
    if (!folder.empty() && !std::filesystem::is_directory(folder))
        throw InputError::at(flags.out, "cannot write here: no folder " + folder.string());

    Progress progress("render");
    Scene scene = load_scenes(flags.scenes, &progress);
    const Camera camera = flags.camera.make(scene);
    Json record;
    with_threads(flags.threads, [&] {
        const std::string name = flags.accel.empty() ? default_render_accel() : flags.accel;
        progress.set(scene.name + ": building " + name);
        std::unique_ptr<Accel> accel = build_accel(name, scene, config);
        progress.set(scene.name + " " + name + ": rendering " + flags.mode);
        RenderResult result = render(scene, *accel, camera, options);
        progress.set("writing " + flags.out);
        write_png(flags.out, result.image);
        record = {{"scene", scene.name},   {"accel", name},           {"mode", flags.mode},
                  {"width", camera.width}, {"height", camera.height}, {"output", flags.out}};
        if (options.mode == RenderMode::heatmap) {
            record["heat_unit"] = result.heat_unit;
            record["heat_mean"] = rounded(result.heat_mean, 3);
            record["heat_max"] = rounded(result.heat_max, 3);
        }
    });
    print_json_line(record);
    return 0;
}

}  // namespace

void add_render_command(CLI::App& app, Runner& run) {
    auto* cmd =
        app.add_subcommand("render", "Render a scene through a structure to a PNG (eye light, normals, AO, heatmap)");
    auto flags = std::make_shared<RenderFlags>();
    cmd->add_option("scenes", flags->scenes, "scene specs: mesh files or builtin:NAME, traced as one scene")
        ->required();
    cmd->add_option("--accel", flags->accel, "the structure (default: bvh8)");
    flags->build.add_to(*cmd);
    cmd->add_option("--mode", flags->mode, "eyelight, normals, ao or heatmap")->capture_default_str();
    cmd->add_option("--metric", flags->metric,
                    "heatmap metric: cost (nodes + triangles per ray) or cycles (time per ray; used when the "
                    "structure cannot count)")
        ->capture_default_str();
    flags->camera.add_to(*cmd, "640x480");
    cmd->add_option("--heat-max", flags->heat_max, "the colour bar's top value (default: the 99th percentile)")
        ->check(CLI::NonNegativeNumber);
    cmd->add_option("--ao-samples", flags->ao_samples, "occlusion rays per pixel in ao mode")
        ->capture_default_str()
        ->check(CLI::Range(1, 1024));
    cmd->add_option("--seed", flags->seed, "seed of the AO samples")->capture_default_str();
    add_threads_flag(*cmd, flags->threads);
    cmd->add_option("-o,--output", flags->out, "the PNG to write")->required();
    cmd->callback([&run, flags] { run = [flags] { return run_render(*flags); }; });
}

}  // namespace raysift::cli
