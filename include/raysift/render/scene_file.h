// JSON scene files: meshes (files relative to the scene file, or
// builtin:NAME) with material overrides and rigid or keyframed motion,
// named materials, lights, an environment colour and the camera. Every
// error is one line "file:line:column: what". The format: docs/scenes.md.
#pragma once

#include <string>
#include <string_view>

#include "raysift/render/world.h"

namespace raysift {

/// Reads and parses a scene file; throws InputError naming the file, line and column.
World load_scene_file(const std::string& path);
/// Parses a scene file's text; `path` names it in errors and locates its meshes.
World parse_scene_file(std::string_view text, const std::string& path);

}  // namespace raysift
