// The command line over instanced scenes (builtin:forest-N, .gltf, .pbrt):
// --flatten, and building a named structure as the bottom level of the
// two-level structure (embree: Embree's own instancing).
#pragma once

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "raysift/accel/instanced.h"
#include "raysift/io/instanced.h"
#include "cli.h"
#include "raysift/render/workloads.h"
#include "raysift/render/world.h"

namespace raysift::cli {

/// Flattened scenes larger than this are refused (about 36 bytes a triangle before any structure).
inline constexpr uint64_t kMaxFlattenedTriangles = 200'000'000;

void add_flatten_flag(CLI::App& cmd, bool& flatten);
/// The flat scene a command works on: the world triangles with --flatten
/// (InputError when they would not fit), else the bounds proxy.
Scene flat_scene_for(const InstancedScene& scene, bool flatten);
/// The benchmark workloads of an instanced scene (bench, rays): those of the
/// world triangles the primary rays hit through the two-level bvh8, the
/// rays flattening would give; where instances move, `times` gets each ray
/// its pixel's time in the shutter (pixel_times; the surfaces are those at
/// shutter open).
Workloads instanced_workloads(const InstancedScene& scene, const Camera& camera, uint64_t seed, RayOrder order,
                              Progress& progress, WorkloadTimes& times);
/// `name` built over the instanced scene: embree's instancing, or the two-level structure over `name`.
std::unique_ptr<Accel> build_instanced(const InstancedScene& scene, const std::string& name, const AccelConfig& config);

/// The renderer's world of an instanced scene: its triangles flattened for
/// shading, one material per geometry from its base colour, the default light.
World instanced_world(const InstancedScene& scene);
/// The structure a renderer traces an instanced scene's world with: the
/// two-level one over `name` reporting flattened triangle ids (or with
/// --flatten the flat structure over the world's triangles).
std::unique_ptr<Accel> build_render_accel(const InstancedScene* scene, bool flatten, const std::string& name,
                                          const World& world, const AccelConfig& config);

}  // namespace raysift::cli
