// raysift stats: what a structure is for a scene: build time, memory,
// bytes per triangle and every figure of its stats(). On an instanced scene
// the structure is the two-level one over it (or flat with --flatten), and
// its figures count instances, unique and virtual triangles.
#include <iostream>
#include <optional>

#include "cli.h"
#include "instanced.h"
#include "raysift/core/parallel.h"

namespace raysift::cli {

namespace {

struct StatsFlags {
    std::vector<std::string> scenes;
    std::string accels;
    BuildFlags build;
    unsigned threads = 0;
    bool flatten = false;
    OutputChoice output;
};

int run_stats(const StatsFlags& flags) {
    const std::vector<std::string> names = parse_accel_list(flags.accels);
    const AccelConfig config = flags.build.config();
    Progress progress("stats");
    std::optional<InstancedScene> instanced;
    Scene scene;
    if (flags.scenes.size() == 1 && is_instanced_spec(flags.scenes[0])) {
        progress.set("loading " + flags.scenes[0]);
        instanced = load_instanced_scene(flags.scenes[0]);
        scene = flat_scene_for(*instanced, flags.flatten);
    } else {
        scene = load_scenes(flags.scenes, &progress);
    }
    const bool two_level = instanced && !flags.flatten;
    const uint64_t triangles = two_level ? instanced->unique_triangles() : scene.size();
    std::vector<Json> records;
    with_threads(flags.threads, [&] {
        for (const auto& name : names) {
            progress.set(scene.name + ": building " + name);
            auto accel = two_level ? build_instanced(*instanced, name, config) : build_accel(name, scene, config);
            AccelStats s = accel->stats();
            Json figures = Json::object();
            for (const auto& [key, value] : s.figures) figures[key] = rounded(value, 4);
            records.push_back({{"accel", name},
                               {"scene", scene.name},
                               {"triangles", triangles},
                               {"quality", to_string(config.quality)},
                               {"params", params_json(config)},
                               {"threads", current_threads()},
                               {"build_ms", rounded(accel->build_ms(), 3)},
                               {"memory_bytes", s.memory_bytes},
                               {"bytes_per_triangle", rounded(double(s.memory_bytes) / double(std::max<uint64_t>(1, triangles)), 2)},
                               {"figures", figures}});
        }
    });
    progress.clear();
    if (!flags.output.table()) {
        for (const auto& j : records) print_json_line(j);
        return 0;
    }
    for (const auto& j : records) {
        std::cout << j["accel"].get<std::string>() << " on " << j["scene"].get<std::string>() << " ("
                  << j["triangles"].get<size_t>() << " triangles)\n";
        Table table({"figure", "value"});
        table.add({"build ms", fixed(j["build_ms"], 2)});
        table.add({"memory MB", fixed(j["memory_bytes"].get<double>() / 1e6, 3)});
        table.add({"bytes/triangle", fixed(j["bytes_per_triangle"], 1)});
        for (const auto& [key, value] : j["figures"].items()) {
            double v = value.get<double>();
            table.add({key, v == double(int64_t(v)) ? std::to_string(int64_t(v)) : fixed(v, 3)});
        }
        table.print();
        std::cout << '\n';
    }
    return 0;
}

}  // namespace

void add_stats_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("stats", "Build a structure and print its build time, memory and figures");
    auto flags = std::make_shared<StatsFlags>();
    cmd->add_option("scenes", flags->scenes, "scene specs: mesh files or builtin:NAME, as one scene")->required();
    cmd->add_option("--accel", flags->accels, "the structure, or several separated by commas")->required();
    flags->build.add_to(*cmd);
    add_threads_flag(*cmd, flags->threads);
    add_flatten_flag(*cmd, flags->flatten);
    cmd->add_flag("--json", flags->output.force_json, "JSON lines even on a terminal");
    cmd->add_flag("--table", flags->output.force_table, "a table even when not on a terminal");
    cmd->callback([&run, flags] { run = [flags] { return run_stats(*flags); }; });
}

}  // namespace raysift::cli
