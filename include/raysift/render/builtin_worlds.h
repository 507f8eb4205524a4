// Built-in worlds: small scenes made in code, each showing one effect of a
// distribution ray tracer, with its materials, lights and camera:
//   builtin:cornell         the Cornell box (the geometry builtin's triangles) lit by its ceiling light
//   builtin:cornell-glossy  the box with a glossy and a mirror sphere
//   builtin:dof-row         a row of spheres receding, a thin lens focused on the third
//   builtin:motion          spheres moving fast and slow and a spinning box over a floor
//   builtin:soft-shadows    a large area light over objects on a plane
//   builtin:glass           a glass sphere before a checkered wall (Whitted refraction)
// The list with one line each: builtin_world_names(); docs/scenes.md.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "raysift/render/world.h"

namespace raysift {

/// The world "builtin:NAME" when NAME is a built-in world; nullopt for
/// anything else (a geometry builtin of io/builtin.h, a file).
std::optional<World> builtin_world(const std::string& spec);
/// The built-in worlds' names (without builtin:) with a one-line description each.
std::vector<std::pair<std::string, std::string>> builtin_world_names();

}  // namespace raysift
