// World: everything the renderer draws. The geometry is a Scene (moving or
// not; its triangle ids are the structures'), and beside it what a ray
// tracer needs to shade: a material per triangle (OBJ .mtl: Kd, Ks/Ns,
// Ke, map_Kd), textures, UVs and PLY vertex colours, the lights (emissive
// triangles, point, spot and directional lights, an environment colour) and
// the camera with its lens and shutter. Loaded from a mesh file, a
// builtin:NAME scene or world, or a JSON scene file (docs/scenes.md).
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
    /// The mip-map pyramid above the texels: level k (k >= 1) is
    /// mips[k - 1], max(1, size >> k) texels a side, each the box-filtered
    /// average of the level below (texels straddling an odd size's border
    /// weighted by the area they cover). Empty until build_mip_pyramid().
    struct Level {
        int width = 0, height = 0;
        std::vector<Vec3> texels;
    };
    std::vector<Level> mips;

    /// Bilinear at level 0.
    Vec3 lookup(float u, float v) const;
    /// Trilinear: bilinear at the two levels around `lod` (a level of
    /// detail in log2 texels; clamped to the pyramid, level 0 when it has
    /// none), blended by its fraction.
    Vec3 lookup(float u, float v, float lod) const;
    /// Builds `mips` up to a 1 x 1 level (World::use_texture_filter does, for cones).
    void build_mip_pyramid();
};

/// A texture's level of detail (log2 texels) for a ray cone of `width` at
/// a hit on triangle `tri` with texture coordinates `uv`, seen at
/// `cos_theta` to its normal (Akenine-Moller et al. 2019, eq. 34):
/// 0.5 log2(texel area / world area) + log2(width / cos_theta), the texel
/// area that of the UV triangle in texels. 0 where any of them is zero.
float ray_cone_lod(const Texture& texture, const std::array<std::array<float, 2>, 3>& uv, const Triangle& tri,
                   float width, float cos_theta);

/// Reads an image file with stb_image (PNG, JPEG, TGA, BMP, ...), its 8-bit
/// sRGB made linear. Throws InputError naming the file.
Texture load_texture(const std::string& path);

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

/// How the renderer filters texture lookups: bilinear at full resolution,
/// or trilinear in the mip-map pyramid at the level of detail of a ray cone
/// (Akenine-Moller et al., "Texture Level of Detail Strategies for
/// Real-Time Ray Tracing", Ray Tracing Gems, 2019, ch. 20).
enum class TextureFilter { bilinear, cones };

/// "bilinear" or "cones"; throws InputError naming `flag` otherwise.
TextureFilter parse_texture_filter(const std::string& text, const std::string& flag = "--texture-filter");

struct World {
    Scene scene;
    /// Set it with use_texture_filter, which builds the pyramids cones need.
    TextureFilter texture_filter = TextureFilter::bilinear;
    std::vector<Material> materials{Material{}};  ///< at least one
    std::vector<uint32_t> material_of;            ///< per triangle; empty = all material 0
    std::vector<Texture> textures;
    /// Per-triangle UVs (three per triangle), empty when the meshes have none.
    std::vector<std::array<std::array<float, 2>, 3>> uvs;
    /// Per-triangle shading normals (three per triangle, one per corner, as
    /// OBJ vn or a tessellated surface's analytic normals), empty when none.
    /// A triangle whose corners are not all non-zero shades with its
    /// geometric normal. In a moving scene they are the normals at time
    /// step 0 and turn with their triangle (see shading_normals).
    std::vector<std::array<Vec3, 3>> normals;
    /// Per-vertex colours of scene.positions (PLY red/green/blue), empty when
    /// none; they multiply the material's diffuse colour.
    std::vector<Vec3> vertex_colours;
    std::vector<Light> lights;
    Vec3 environment{0, 0, 0};  ///< radiance of rays that leave the scene
    Camera camera;

    const Material& material(uint32_t prim) const {
        return materials[material_of.empty() ? 0 : material_of[prim]];
    }
    /// Whether triangle prim has shading normals.
    bool has_normals(uint32_t prim) const;
    /// The shading normal of triangle prim at barycentrics (u, v) and
    /// `time`, (1-u-v) n0 + u n1 + v n2 normalised; the geometric normal
    /// (unit, the winding's) where the triangle has no shading normals. In
    /// a moving scene the normals are turned by the rotation that takes the
    /// triangle's frame (edge v1 - v0, geometric normal) at time step 0 to
    /// its frame at `time`: exact for rigid motion.
    Vec3 shading_normal(uint32_t prim, float u, float v, float time = 0.0f) const;
    /// The triangles whose material emits: the area lights.
    std::vector<uint32_t> emitters() const;
    /// The index of the first material called `name`, or -1.
    int find_material(const std::string& name) const;
    /// Appends another world's triangles after this one's (ids continue in
    /// order, see Scene::append), with their materials, textures, UVs,
    /// vertex colours and lights; this world's camera and environment stay.
    void append(const World& other);
    /// Every triangle from `first` on takes material `material`.
    void assign_material(uint32_t material, uint32_t first = 0);
    /// The workloads' default point light (render/workloads.h) when the
    /// world has neither lights nor emitters.
    void add_default_light_if_dark();
    /// Filters textures with `filter` from now on; cones builds the mip-map
    /// pyramid of every texture that has none (bilinear needs none, so a
    /// world loaded for it never holds one).
    void use_texture_filter(TextureFilter filter);
};

/// A world of the scene's geometry alone: one grey material, no lights,
/// the camera at the scene's view or the default framing.
World world_of(Scene scene);

/// Loads a world from a mesh file (.obj with its .mtl, .ply), a builtin:NAME
/// scene or a JSON scene file (.json). A mesh without lights gets the
/// default light of the workloads; its camera is the scene's view or the
/// default framing. Bad input throws InputError naming the file (and line).
World load_world(const std::string& spec);
/// Several meshes (or builtins) as one world, ids in the order given; the
/// first one's camera.
World load_world(const std::vector<std::string>& specs);

/// A light from the command line, `flag` naming it in errors (InputError
/// "--light: ..."). Angles in degrees, vectors and colours as x,y,z:
///   point:X,Y,Z:R,G,B                        a point light, radiant intensity R,G,B
///   spot:X,Y,Z:DX,DY,DZ:R,G,B:INNER,OUTER    a spot light shining along D, full
///                                            within INNER degrees of D, none beyond OUTER
///   directional:DX,DY,DZ:R,G,B               light travelling along D, irradiance R,G,B
Light parse_light(const std::string& text, const std::string& flag = "--light");
/// "R,G,B", or one number "V" for grey; each finite and >= 0.
Vec3 parse_colour(const std::string& text, const std::string& flag);

}  // namespace raysift
