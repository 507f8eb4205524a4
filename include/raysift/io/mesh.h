// Mesh loading: OBJ (tinyobjloader), PLY (ASCII and binary of either byte
// order, any vertex/face property layout), each optionally gzip-compressed
// (.obj.gz, .ply.gz), and the builtin:NAME scenes. Several inputs form one
// scene, primitives numbered in the order given. Bad input throws
// InputError naming the file (and line where there is one). The formats,
// their errors and the primitive numbering: docs/formats.md.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "raysift/geometry/scene.h"

namespace raysift {

/// One material of an OBJ .mtl file, as written there (the renderer's
/// meaning of each field is render/world.h's, the mapping docs/scenes.md's).
struct MeshMaterial {
    std::string name;
    std::string file;  ///< the .mtl that defines it ("" for a usemtl name no .mtl defines)
    size_t line = 0;   ///< of its newmtl statement
    Vec3 kd{0.7f, 0.7f, 0.7f}, ks{0, 0, 0}, ke{0, 0, 0}, tf{1, 1, 1};
    float ns = 0.0f, ni = 0.0f;  ///< ni 0 when not given
    int illum = -1;              ///< -1 when not given
    std::string map_kd;          ///< texture path resolved against the .mtl's folder, "" for none
    size_t map_kd_line = 0;
};

/// What a renderer needs beside the geometry: per-triangle materials,
/// UVs and normals of an OBJ, per-vertex colours of a PLY. Every vector is either empty
/// or sized to the scene (triangles, or vertices for colours).
struct MeshAttributes {
    std::vector<MeshMaterial> materials;
    std::vector<int32_t> material_of;                      ///< per triangle, -1 = no usemtl
    std::vector<std::array<std::array<float, 2>, 3>> uvs;  ///< per triangle corner
    /// Per triangle corner (OBJ vn, normalised); a corner without one is (0, 0, 0).
    std::vector<std::array<Vec3, 3>> normals;
    std::vector<Vec3> vertex_colours;                      ///< per vertex, linear RGB
};

/// An sRGB-encoded value in [0, 1] to linear (IEC 61966-2-1).
inline float srgb_to_linear(float c) {
    return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

/// Where loaders send warnings (an unsupported .mtl key, once per key and
/// file): one line each, without a trailing newline. The default handler
/// writes "warning: LINE" to stderr; set_warning_handler returns the
/// previous one (an empty function silences warnings).
using WarningHandler = std::function<void(const std::string&)>;
WarningHandler set_warning_handler(WarningHandler handler);
/// Sends one warning to the current handler.
void warn(const std::string& message);

/// Loads one mesh file; the format comes from the extension (.obj, .ply, optionally + .gz).
Scene load_mesh_file(const std::string& path);
/// Parses a mesh held in memory exactly as load_mesh_file parses a file
/// called `name`: the format from its extension (gunzipped for .gz), `name`
/// in error messages, Scene::name its stem. load_mesh_file reads the file
/// and calls this.
Scene parse_mesh(std::string_view bytes, const std::string& name);
/// Loads builtin:NAME or a mesh file. Scene::name is the file stem or
/// "builtin:NAME"; Scene::view is set for the scenes seen from inside (the
/// two Sponzas of shared/scenes/SCENES.md, the builtins that have a camera).
Scene load_scene(const std::string& spec);
/// Loads each spec and appends them into one scene, primitive ids in the
/// order given; the names are joined with "+", the first view is kept.
Scene load_scene(const std::vector<std::string>& specs);
/// The same join, each spec loaded by `load_one` (the command line's, which
/// also knows the renderer's built-in worlds).
Scene load_scene(const std::vector<std::string>& specs, const std::function<Scene(const std::string&)>& load_one);

/// Loads a mesh file with its attributes: an OBJ's usemtl materials from
/// the .mtl files its mtllib statements name (relative to the OBJ's
/// folder) and its UVs, a PLY's red/green/blue vertex colours. The Scene
/// is the one load_mesh_file gives. A missing or malformed .mtl throws
/// InputError naming it (and the line).
Scene load_mesh_file(const std::string& path, MeshAttributes& attributes);

/// Reads a whole file, gunzipping it when its name ends in .gz.
std::string read_file_bytes(const std::string& path);

/// A rotation about a unit axis through a centre (Rodrigues' formula, in double).
struct SceneRotation {
    Vec3 centre{0, 0, 0}, axis{0, 0, 1};
    double cos = 1, sin = 0;
    Vec3 point(const Vec3& p) const;
    /// A direction (or normal) turned the same way.
    Vec3 direction(const Vec3& d) const;
};

/// A spec split at a trailing "@rotate=AXIS,DEGREES" (AXIS x, y, z or ax,ay,az): the spec
/// before it and the suffix, "" where there is none.
std::pair<std::string, std::string> split_rotation_suffix(const std::string& spec);

/// Rotates the scene (every time step, and its view) as `suffix` (from split_rotation_suffix
/// of `spec`) asks, about the centre of its box, and returns the rotation, for what else the
/// scene comes with (normals, lights, cameras). A malformed suffix throws InputError.
SceneRotation rotate_scene(Scene& scene, const std::string& suffix, const std::string& spec);

}  // namespace raysift
