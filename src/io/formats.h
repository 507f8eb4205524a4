// The mesh format parsers behind load_mesh_file, each over bytes already in
// memory (read from a file, gunzipped, or embedded from data/). `path` only
// names the source in error messages. Private to src/io.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "raysift/geometry/scene.h"
#include "raysift/io/mesh.h"

namespace raysift::io {

/// Wavefront OBJ (obj.cpp): positions, and with `attributes` the usemtl
/// materials of its mtllib files (read relative to path's folder) and the UVs.
Scene parse_obj(std::string_view text, const std::string& path, MeshAttributes* attributes = nullptr);
/// The materials of a Wavefront .mtl file (mtl.cpp); unsupported keys are
/// warned about once each, map_Kd paths resolved against path's folder.
std::vector<MeshMaterial> parse_mtl(std::string_view text, const std::string& path);
/// PLY, ASCII or binary of either byte order (ply.cpp); with `attributes`
/// the red/green/blue vertex colours too.
Scene parse_ply(std::string_view bytes, const std::string& path, MeshAttributes* attributes = nullptr);
/// The decompressed bytes of a gzip stream (one or more members) (gzip.cpp).
std::string gunzip(std::string_view bytes, const std::string& path);
/// A whole file's bytes as they are on disk, never gunzipped (mesh.cpp).
std::string read_raw_file(const std::string& path);

}  // namespace raysift::io
