// Built-in scenes, made in code or from the small models in data/, so that
// every command runs on a fresh machine with no download:
//   builtin:teapot-stadium  a small dense teapot in a huge sparse room: the
//                           classic worst case for uniform grids
//   builtin:cornell         the Cornell box
//   builtin:random-N        N random triangles in the unit cube (seeded)
//   builtin:stadium-S       a dense object in an open box S times its size
//                           (stadium-S-teapot, stadium-S-bunny: other objects)
//   builtin:sphereflake-D   Haines' sphereflake of recursion depth D
//   builtin:teapot, builtin:bunny   the shipped models alone
//   builtin:moving-fast, builtin:moving-slow   moving scenes (motion blur):
//                           spheres crossing a floor and spinning teapots
#pragma once

#include <string>
#include <vector>

#include "raysift/geometry/scene.h"

namespace raysift {

/// The scene for "NAME" (without the builtin: prefix); throws InputError when unknown.
Scene builtin_scene(const std::string& name);
/// The names, with a one-line description each, for --help and `raysift list`.
std::vector<std::pair<std::string, std::string>> builtin_scene_names();

}  // namespace raysift
