// Flat stand-ins for an instanced scene (accel/instanced.h): its bounds as
// one degenerate triangle, and the world triangles that primary rays hit,
// so that cameras, lights and the benchmark workloads written for flat
// scenes serve instanced ones without flattening them.
#include <chrono>
#include <unordered_set>

#include "raysift/accel/instanced.h"

namespace raysift {

std::unique_ptr<InstancedAccel> build_instanced_accel(const InstancedScene& scene, const InstancedOptions& options) {
    const auto start = std::chrono::steady_clock::now();
    auto accel = std::make_unique<InstancedAccel>(scene, options);
    accel->set_build_ms(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count());
    return accel;
}

InstancedOptions instanced_options(const std::string& bottom, const AccelConfig& config) {
    InstancedOptions options{bottom, config};
    options.top_max_leaf = uint32_t(config.whole_number("top_leaf", options.top_max_leaf, {1, 16}));
    options.top_morton = config.choice("top_builder", "binned", {"binned", "morton"}) == "morton";
    options.collapse_nesting = config.choice("nesting", "keep", {"keep", "collapse"}) == "collapse";
    options.bottom_config.params.erase("nesting");
    options.bottom_config.params.erase("top_leaf");
    options.bottom_config.params.erase("top_builder");
    return options;
}

std::vector<Affine> instance_transforms(const InstancedScene& scene) {
    std::vector<Affine> out;
    out.reserve(scene.instance_count());
    scene.for_each_instance([&](uint32_t, uint32_t, const Affine& m) { out.push_back(m); });
    return out;
}

Scene bounds_proxy(const InstancedScene& scene) {
    Scene proxy;
    proxy.name = scene.name;
    proxy.view = scene.view;
    const BBox b = scene.bounds();
    if (!b.is_empty()) proxy.add_triangle(b.lo, b.hi, b.hi);
    return proxy;
}

Scene surface_proxy(const InstancedScene& scene, const InstancedAccel& accel, std::span<const Ray> primary) {
    std::vector<Hit> hits(primary.size());
    std::vector<InstanceHit> ids(primary.size());
    accel.trace_instanced(Query::closest, primary, hits, ids);
    const std::vector<Affine> to_world = instance_transforms(scene);
    Scene proxy = bounds_proxy(scene);
    std::unordered_set<uint64_t> added;  // (inst, prim): each world triangle once
    for (size_t i = 0; i < hits.size(); ++i) {
        if (!hits[i].is_hit() || !added.insert(uint64_t(ids[i].inst) << 32 | hits[i].prim).second) continue;
        const Triangle t = scene.geometries[ids[i].geom].triangle(hits[i].prim);
        const Affine& m = to_world[ids[i].inst];
        proxy.add_triangle(m.point(t.v0), m.point(t.v1), m.point(t.v2));
    }
    return proxy;
}

}  // namespace raysift
