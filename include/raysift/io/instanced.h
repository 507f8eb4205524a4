// Instanced scenes from files and built-ins (geometry/instances.h):
//   builtin:forest-N          N placements of the shipped teapot and bunny at
//                             seeded random positions, turns and sizes on a ground
//   builtin:forest-N:PATH     the same with the meshes of PATH (comma-separated
//                             mesh files, e.g. the dragon) instead
//   builtin:forest-nested-N   N placements of one grove, a group of 16 models:
//                             two instance levels
//   *.gltf, *.glb             glTF 2.0 (meshes, node hierarchy, base colours)
//   *.pbrt                    a pbrt-v4 subset (shapes, objects, instances)
// Bad input throws InputError naming the file and the node or line.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "raysift/geometry/instances.h"

namespace raysift {

/// Whether load_instanced_scene reads this spec (an instanced built-in, a glTF or pbrt file).
bool is_instanced_spec(const std::string& spec);
/// Loads and validates an instanced scene.
InstancedScene load_instanced_scene(const std::string& spec);

/// The instanced built-in scenes' name patterns and descriptions, for `raysift list`.
std::vector<std::pair<std::string, std::string>> instanced_scene_names();
/// The instanced built-in scene NAME (without "builtin:").
InstancedScene builtin_instanced_scene(const std::string& name);
/// glTF 2.0, .gltf (JSON, buffers embedded as data: URIs or beside it) or .glb.
InstancedScene load_gltf(const std::string& path);
/// The pbrt-v4 subset of docs/instancing.md.
InstancedScene load_pbrt(const std::string& path);

}  // namespace raysift
