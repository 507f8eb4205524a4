// World: everything the renderer draws. The geometry is a Scene (moving or
// not; its triangle ids are the structures'), and beside it what a ray
// tracer needs to shade: a material per triangle (OBJ .mtl: Kd, Ks/Ns,
// Ke, map_Kd), textures, UVs and PLY vertex colours, the lights (emissive
// triangles, point, spot and directional lights, an environment colour) and
// the camera with its lens and shutter. Loaded from a mesh file, a
// builtin:NAME scene or a JSON scene file (docs/rendering.md).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "raysift/geometry/scene.h"
#include "raysift/render/camera.h"

namespace raysift {

/// An RGB texture in linear colour, row-major from the top-left, looked up
/// with repeat wrapping and bilinear filtering (v = 0 at the bottom, as OBJ UVs).
struct Texture {
    std::string path;
    int width = 0, height = 0;
    std::vector<Vec3> texels;

    Vec3 lookup(float u, float v) const;
};

/// A surface: a Lambertian lobe (Kd, or map_Kd), a glossy Phong lobe (Ks
/// with exponent Ns), an emitter (Ke), and the perfect specular surfaces of
/// Whitted's integrator: a mirror (reflectance) and a dielectric (glass,
/// transmission with index of refraction ior).
struct Material {
    std::string name = "default";
    Vec3 diffuse{0.7f, 0.7f, 0.7f};
    int diffuse_texture = -1;  ///< index into World::textures, or -1
    Vec3 specular{0, 0, 0};
    float exponent = 0.0f;     ///< Phong exponent of the glossy lobe (Ns)
    Vec3 emission{0, 0, 0};    ///< radiance emitted from the front face
    Vec3 mirror{0, 0, 0};      ///< perfect specular reflectance
    Vec3 transmission{0, 0, 0};  ///< perfect specular transmittance (glass)
    float ior = 1.5f;

    bool emits() const { return emission.x > 0 || emission.y > 0 || emission.z > 0; }
};

/// A light that is not geometry. Intensities are radiant intensity (W/sr)
/// for point and spot lights and irradiance for a directional light.
struct Light {
    enum class Kind { point, spot, directional };
    Kind kind = Kind::point;
    Vec3 position{0, 0, 0};
    Vec3 direction{0, -1, 0};  ///< where a spot or directional light shines to
    Vec3 intensity{1, 1, 1};
    float cos_inner = 1.0f, cos_outer = 0.0f;  ///< a spot light's full and zero cone
};

struct World {
    Scene scene;
    std::vector<Material> materials{Material{}};  ///< at least one
    std::vector<uint32_t> material_of;            ///< per triangle; empty = all material 0
    std::vector<Texture> textures;
    /// Per-triangle UVs (three per triangle), empty when the meshes have none.
    std::vector<std::array<std::array<float, 2>, 3>> uvs;
    /// Per-vertex colours of scene.positions (PLY red/green/blue), empty when
    /// none; they multiply the material's diffuse colour.
    std::vector<Vec3> vertex_colours;
    std::vector<Light> lights;
    Vec3 environment{0, 0, 0};  ///< radiance of rays that leave the scene
    Camera camera;

    const Material& material(uint32_t prim) const {
        return materials[material_of.empty() ? 0 : material_of[prim]];
    }
    /// The triangles whose material emits: the area lights.
    std::vector<uint32_t> emitters() const;
};

/// Loads a world from a mesh file (.obj with its .mtl, .ply), a builtin:NAME
/// scene or a JSON scene file (.json). A mesh without lights gets the
/// default light of the workloads; its camera is the scene's view or the
/// default framing. Bad input throws InputError naming the file (and line).
World load_world(const std::string& spec);
/// Several meshes (or builtins) as one world, ids in the order given.
World load_world(const std::vector<std::string>& specs);

}  // namespace raysift
