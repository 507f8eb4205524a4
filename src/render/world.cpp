// Worlds from meshes and builtins: the geometry with one grey material, the
// workloads' default light and the scene's own view.
#include "raysift/render/world.h"

#include <cmath>

#include "raysift/io/mesh.h"
#include "raysift/render/workloads.h"

namespace raysift {

Vec3 Texture::lookup(float u, float v) const {
    if (width <= 0 || height <= 0) return {1, 1, 1};
    const float x = (u - std::floor(u)) * float(width) - 0.5f;
    const float y = (1.0f - (v - std::floor(v))) * float(height) - 0.5f;
    const float fx = std::floor(x), fy = std::floor(y);
    const float wx = x - fx, wy = y - fy;
    auto texel = [&](int i, int j) {
        i = ((i % width) + width) % width;
        j = ((j % height) + height) % height;
        return texels[size_t(j) * size_t(width) + size_t(i)];
    };
    const int i = int(fx), j = int(fy);
    return lerp(lerp(texel(i, j), texel(i + 1, j), wx), lerp(texel(i, j + 1), texel(i + 1, j + 1), wx), wy);
}

std::vector<uint32_t> World::emitters() const {
    std::vector<uint32_t> out;
    for (uint32_t i = 0; i < uint32_t(scene.size()); ++i)
        if (material(i).emits()) out.push_back(i);
    return out;
}

World load_world(const std::vector<std::string>& specs) {
    World world;
    world.scene = load_scene(specs);
    world.camera.view = default_view(world.scene);
    Light light;
    light.position = default_light(world.scene, world.camera.view);
    const float r = 0.5f * length(world.scene.bounds().diagonal());
    light.intensity = Vec3{1, 1, 1} * (r > 0 ? r * r : 1.0f);
    world.lights.push_back(light);
    return world;
}

World load_world(const std::string& spec) {
    return load_world(std::vector<std::string>{spec});
}

}  // namespace raysift
