// raysift list: the registered accelerators and the builtin scenes.
#include <iostream>

#include "cli.h"
#include "raysift/io/builtin.h"

namespace raysift::cli {

namespace {

struct ListFlags {
    OutputChoice output;
};

/// What a structure can do is known from an instance: build each on two triangles.
struct Capabilities {
    bool known = false, counts = false, packets = false;
};

Capabilities probe(const AccelInfo& info) {
    Scene tiny;
    tiny.add_triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
    tiny.add_triangle({0, 0, 1}, {1, 0, 1}, {0, 1, 1});
    try {
        auto accel = info.factory(tiny, AccelConfig{});
        return {true, accel->counts_traversal(), accel->has_packets()};
    } catch (const std::exception&) {
        return {};  // a structure that cannot build this is still listed
    }
}

int run_list(const ListFlags& flags) {
    std::vector<Json> accels, scenes;
    for (const auto& info : accel_registry()) {
        Capabilities c = probe(info);
        Json j{{"kind", "accel"},
               {"name", info.name},
               {"description", info.description},
               {"reference", info.reference},
               {"watertight", info.watertight}};
        j["counts_traversal"] = c.known ? Json(c.counts) : Json(nullptr);
        j["packets"] = c.known ? Json(c.packets) : Json(nullptr);
        accels.push_back(j);
    }
    for (const auto& [name, description] : builtin_scene_names())
        scenes.push_back({{"kind", "scene"}, {"name", "builtin:" + name}, {"description", description}});
    if (!flags.output.table()) {
        for (const auto& j : accels) print_json_line(j);
        for (const auto& j : scenes) print_json_line(j);
        return 0;
    }
    auto yes_no = [](const Json& v) { return v.is_null() ? std::string("?") : v.get<bool>() ? "yes" : "no"; };
    Table table({"accelerator", "reference", "counts", "packets", "description"});
    for (const auto& j : accels)
        table.add(
            {j["name"], yes_no(j["reference"]), yes_no(j["counts_traversal"]), yes_no(j["packets"]), j["description"]});
    table.print();
    std::cout << '\n';
    Table scene_table({"scene", "description"});
    for (const auto& j : scenes) scene_table.add({j["name"], j["description"]});
    scene_table.print();
    return 0;
}

}  // namespace

void add_list_command(CLI::App& app, Runner& run) {
    auto* cmd = app.add_subcommand("list", "List the accelerators and the builtin scenes");
    auto flags = std::make_shared<ListFlags>();
    cmd->add_flag("--json", flags->output.force_json, "JSON lines even on a terminal");
    cmd->add_flag("--table", flags->output.force_table, "a table even when not on a terminal");
    cmd->callback([&run, flags] { run = [flags] { return run_list(*flags); }; });
}

}  // namespace raysift::cli
