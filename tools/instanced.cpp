// The command line over instanced scenes (tools/instanced.h).
#include "instanced.h"

#include "raysift/accel/embree.h"
#include "raysift/core/error.h"

namespace raysift::cli {

void add_flatten_flag(CLI::App& cmd, bool& flatten) {
    cmd.add_flag("--flatten", flatten,
                 "on an instanced scene, build one flat structure over all world triangles instead of the two-level "
                 "one (for comparison; refused beyond " + std::to_string(kMaxFlattenedTriangles) + " triangles)");
}

Scene flat_scene_for(const InstancedScene& scene, bool flatten) {
    if (!flatten) return bounds_proxy(scene);
    const uint64_t triangles = scene.virtual_triangles();
    if (triangles > kMaxFlattenedTriangles)
        throw InputError(scene.name + ": --flatten would make " + std::to_string(triangles) +
                         " triangles, more than the " + std::to_string(kMaxFlattenedTriangles) + " that fit");
    return scene.flatten();
}

Workloads instanced_workloads(const InstancedScene& scene, const Camera& camera, uint64_t seed, RayOrder order,
                              Progress& progress, WorkloadTimes& times) {
    progress.set(scene.name + ": making the workloads with the two-level bvh8");
    const auto tracer = build_instanced_accel(scene, {"bvh8"});
    const Scene surface = surface_proxy(scene, *tracer, primary_rays(camera));
    const auto surface_tracer = build_accel("bvh8", surface);
    Workloads w = make_workloads(surface, *surface_tracer, camera, seed, order);
    times = scene.moving() ? pixel_times(*surface_tracer, w.primary, seed) : WorkloadTimes{};
    return w;
}

std::unique_ptr<Accel> build_instanced(const InstancedScene& scene, const std::string& name, const AccelConfig& config) {
#ifdef RAYSIFT_HAVE_EMBREE
    if (name == "embree") return build_embree_instanced(scene, config);
#endif
    return build_instanced_accel(scene, instanced_options(name, config));
}

World instanced_world(const InstancedScene& scene) {
    World world = world_of(flat_scene_for(scene, true));
    world.scene.name = scene.name;  // traced two-level unless --flatten; flattened only for shading
    world.materials.clear();
    for (size_t g = 0; g < scene.geometries.size(); ++g) {
        Material m;
        m.name = scene.geometries[g].name;
        if (g < scene.base_colours.size()) m.diffuse = scene.base_colours[g];
        world.materials.push_back(m);
    }
    if (world.materials.empty()) world.materials.push_back(Material{});
    scene.for_each_instance([&](uint32_t, uint32_t geom, const Affine&) {
        world.material_of.insert(world.material_of.end(), scene.geometries[geom].size(), geom);
    });
    world.add_default_light_if_dark();
    return world;
}

std::unique_ptr<Accel> build_render_accel(const InstancedScene* scene, bool flatten, const std::string& name,
                                          const World& world, const AccelConfig& config) {
    if (!scene || flatten) return build_accel(name, world.scene, config);
    InstancedOptions options = instanced_options(name, config);
    options.flat_prim_ids = true;
    return build_instanced_accel(*scene, options);
}

}  // namespace raysift::cli
