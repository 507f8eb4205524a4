// raysift rays: writes the three benchmark workloads of a scene (primary,
// shadow, diffuse; render/workloads.h) as .rays files, so that any tracer
// can be run on exactly the same rays. The rays of a moving scene carry
// random times in the shutter (version-2 files; cli.h workload_times).
#include <filesystem>
#include <optional>

#include "cli.h"
#include "instanced.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "raysift/render/workloads.h"

namespace raysift::cli {

namespace {

struct RaysFlags {
    std::vector<std::string> scenes;
    CameraFlags camera;
    uint64_t seed = 1;
    std::string ray_order = "rows";
    unsigned threads = 0;
    std::string out_dir;
};

int run_rays(const RaysFlags& flags) {
    Progress progress("rays");
    std::optional<InstancedScene> instanced;
    if (flags.scenes.size() == 1 && is_instanced_spec(flags.scenes[0])) {
        progress.set("loading " + flags.scenes[0]);
        instanced = load_instanced_scene(flags.scenes[0]);
    }
    Scene scene = instanced ? flat_scene_for(*instanced, false) : load_scenes(flags.scenes, &progress);
    Camera camera = flags.camera.make(scene);
    std::error_code ec;
    std::filesystem::create_directories(flags.out_dir, ec);
    if (ec || !std::filesystem::is_directory(flags.out_dir))
        throw InputError::at(flags.out_dir, "cannot create the output folder" + (ec ? ": " + ec.message() : ""));
    const std::string tracer_name = instanced ? "two-level bvh8" : best_tracer_name(scene);
    Json record;
    with_threads(flags.threads, [&] {
        Workloads w;
        WorkloadTimes times;
        if (instanced) {
            w = instanced_workloads(*instanced, camera, flags.seed, parse_ray_order(flags.ray_order), progress, times);
        } else {
            progress.set(scene.name + ": building " + tracer_name);
            auto tracer = build_accel(tracer_name, scene);
            progress.set(scene.name + ": tracing primary rays with " + tracer_name);
            w = make_workloads(scene, *tracer, camera, flags.seed, parse_ray_order(flags.ray_order));
            times = workload_times(scene, *tracer, w.primary, flags.seed);
        }
        namespace fs = std::filesystem;
        const fs::path dir(flags.out_dir);
        progress.set(scene.name + ": writing " + flags.out_dir);
        write_rays((dir / "primary.rays").string(), w.primary, times.primary);
        write_rays((dir / "shadow.rays").string(), w.shadow, times.shadow);
        write_rays((dir / "diffuse.rays").string(), w.diffuse, times.diffuse);
        record = {{"scene", scene.name},       {"triangles", scene.size()},
                  {"tracer", tracer_name},     {"time_steps", instanced && instanced->moving() ? 2 : scene.time_step_count()},
                  {"width", camera.width},     {"height", camera.height},
                  {"seed", flags.seed},        {"ray_order", flags.ray_order},
                  {"dir", flags.out_dir},      {"primary", w.primary.size()},
                  {"shadow", w.shadow.size()}, {"diffuse", w.diffuse.size()}};
    });
    print_json_line(record);
    return 0;
}

}  // namespace

void add_rays_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("rays", "Write a scene's primary, shadow and diffuse rays as .rays files");
    auto flags = std::make_shared<RaysFlags>();
    cmd->add_option("scenes", flags->scenes,
                    "scene specs: mesh files (.obj, .ply, optionally .gz) or builtin:NAME, or one instanced scene "
                    "(builtin:forest-N, .gltf, .pbrt)")
        ->required();
    flags->camera.add_to(*cmd, "640x480");
    cmd->add_option("--seed", flags->seed, "seed of the diffuse bounces")->capture_default_str();
    cmd->add_option("--ray-order", flags->ray_order,
                    "rows, or tiles: primary rays in 16x16 pixel tiles (secondary rays follow them)")
        ->check(CLI::IsMember({"rows", "tiles"}))
        ->capture_default_str();
    add_threads_flag(*cmd, flags->threads);
    cmd->add_option("-o,--output", flags->out_dir, "folder for primary.rays, shadow.rays and diffuse.rays")->required();
    cmd->callback([&run, flags] { run = [flags] { return run_rays(*flags); }; });
}

}  // namespace raysift::cli
