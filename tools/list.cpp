// raysift list: the kernel level this CPU runs (docs/isa.md), the
// registered accelerators, what each can do and the configurations worth
// selecting (all from the registry, nothing is built), and the builtin scenes.
#include <iostream>

#include "accel/isa/dispatch.h"
#include "cli.h"
#include "raysift/accel/isa.h"
#include "raysift/io/builtin.h"
#include "raysift/io/instanced.h"
#include "raysift/render/builtin_worlds.h"

namespace raysift::cli {

namespace {

struct ListFlags {
    OutputChoice output;
};

void add_capabilities(Json& j, const AccelCapabilities& c) {
    j["counts_traversal"] = c.counts_traversal;
    j["has_packets"] = c.has_packets;
    j["has_frustum"] = c.has_frustum;
    j["has_stream"] = c.has_stream;
    j["motion"] = c.motion;
}

/// The command-line flags that select a variant ("" for the default configuration).
std::string variant_flags(const AccelVariant& v) {
    std::string flags;
    if (v.config.quality != Quality::medium) flags = std::string("--quality ") + to_string(v.config.quality);
    for (const auto& [key, value] : v.config.params)
        flags += (flags.empty() ? "--param " : " --param ") + key + "=" + value;
    return flags;
}

Json variant_json(const AccelVariant& v) {
    Json j{{"name", v.name}, {"quality", to_string(v.config.quality)}, {"params", params_json(v.config)}};
    add_capabilities(j, v.capabilities);
    return j;
}

/// How many levels of a path may move on an instanced scene: any, as a
/// bottom of the two-level structure (nesting=keep); one, for Embree's one
/// instance level of two time steps (docs/instancing.md).
std::string instance_motion(const AccelInfo& info) {
    return info.name == "embree" ? "one level" : "any levels";
}

Json accel_json(const AccelInfo& info) {
    Json j{{"kind", "accel"},
           {"name", info.name},
           {"description", info.description},
           {"reference", info.reference},
           {"watertight", info.watertight}};
    add_capabilities(j, info.capabilities);
    j["instance_motion"] = instance_motion(info);
    Json variants = Json::array();
    for (const auto& v : info.variants) variants.push_back(variant_json(v));
    j["variants"] = variants;
    return j;
}

/// The chosen kernel level, the levels compiled in and those this CPU supports.
Json isa_json() {
    Json compiled = Json::array(), supported = Json::array();
    for (const std::string& level : isa::compiled_levels()) {
        compiled.push_back(level);
        if (isa::cpu_supports(level)) supported.push_back(level);
    }
    return {{"kind", "isa"}, {"name", kernel_isa()}, {"compiled", compiled}, {"supported", supported}};
}

std::string join_names(const Json& names) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n.get<std::string>();
    return list;
}

std::string yes_no(bool b) {
    return b ? "yes" : "no";
}

void print_accel_tables() {
    Table accels({"accelerator", "reference", "watertight", "counts", "packets", "frustum", "stream", "motion",
                  "instance motion", "variants", "description"});
    Table variants({"variant", "flags", "packets"});
    for (const auto& info : accel_registry()) {
        std::string names;
        for (const auto& v : info.variants) {
            names += (names.empty() ? "" : ", ") + v.name;
            if (v.name != "default")
                variants.add({info.name + "/" + v.name, variant_flags(v), yes_no(v.capabilities.has_packets)});
        }
        const AccelCapabilities& c = info.capabilities;
        accels.add({info.name, yes_no(info.reference), yes_no(info.watertight), yes_no(c.counts_traversal),
                    yes_no(c.has_packets), yes_no(c.has_frustum), yes_no(c.has_stream), yes_no(c.motion),
                    instance_motion(info), names, info.description});
    }
    accels.print();
    std::cout << '\n';
    variants.print();
    std::cout << '\n';
}

int run_list(const ListFlags& flags) {
    std::vector<Json> scenes;
    for (const auto& [name, description] : builtin_scene_names())
        scenes.push_back({{"kind", "scene"}, {"name", "builtin:" + name}, {"description", description}});
    for (const auto& [name, description] : instanced_scene_names())
        scenes.push_back({{"kind", "scene"}, {"name", "builtin:" + name}, {"description", description}, {"instanced", true}});
    // The worlds: scenes with materials, lights and a camera, for raysift render --integrator.
    for (const auto& [name, description] : builtin_world_names())
        scenes.push_back({{"kind", "world"}, {"name", "builtin:" + name}, {"description", description}});
    const Json isa = isa_json();
    if (!flags.output.table()) {
        print_json_line(isa);
        for (const auto& info : accel_registry()) print_json_line(accel_json(info));
        for (const auto& j : scenes) print_json_line(j);
        return 0;
    }
    std::cout << "kernels: " << kernel_isa() << " (compiled: " << join_names(isa["compiled"])
              << "; this CPU supports: " << join_names(isa["supported"]) << ")\n\n";
    print_accel_tables();
    Table scene_table({"scene", "kind", "description"});
    for (const auto& j : scenes) scene_table.add({j["name"], j["kind"], j["description"]});
    scene_table.print();
    return 0;
}

}  // namespace

void add_list_command(CLI::App& app, Runner& run) {
    auto* cmd =
        app.add_subcommand("list", "List the accelerators, their capabilities and variants, and the builtin scenes and worlds");
    auto flags = std::make_shared<ListFlags>();
    cmd->add_flag("--json", flags->output.force_json, "JSON lines even on a terminal");
    cmd->add_flag("--table", flags->output.force_table, "a table even when not on a terminal");
    cmd->callback([&run, flags] { run = [flags] { return run_list(*flags); }; });
}

}  // namespace raysift::cli
