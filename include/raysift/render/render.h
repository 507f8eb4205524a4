// Pictures of a scene through a structure:
//   eyelight  shading by the angle between the view ray and the surface
//   normals   the geometric normal as colour
//   ao        ambient occlusion (occlusion rays, a few per pixel)
//   heatmap   traversal cost per primary ray (nodes visited + triangles tested,
//             or, for structures that cannot count, cycles per ray), with a
//             colour bar, as in the classic pictures of grids and kd-trees
#pragma once

#include <string>

#include "raysift/accel/accel.h"
#include "raysift/render/camera.h"
#include "raysift/render/image.h"

namespace raysift {

enum class RenderMode { eyelight, normals, ao, heatmap };
RenderMode parse_render_mode(const std::string& s);  // throws std::invalid_argument

/// What the heatmap shows: the structure's counters, or time measured per ray.
enum class HeatmapMetric { cost, cycles };

struct RenderOptions {
    RenderMode mode = RenderMode::eyelight;
    HeatmapMetric metric = HeatmapMetric::cost;  ///< cycles is used when the structure cannot count
    int ao_samples = 8;
    float heat_max = 0;  ///< the colour bar's top value; 0 = the image's 99th percentile
    uint64_t seed = 1;
    /// How the heatmap's counted primary rays are traced: frustum (and
    /// stream) trace them in 16x16 tiles (RayOrder::tiles), a chunk each,
    /// so the picture shows the nodes each tile's group tested per ray.
    TraceMode trace_mode = TraceMode::single;
};

struct RenderResult {
    Image image;
    double heat_mean = 0, heat_max = 0;  ///< heatmap figures, in its metric's unit
    std::string heat_unit;               ///< "nodes+triangles" or "cycles"
};

RenderResult render(const Scene& scene, const Accel& accel, const Camera& camera, const RenderOptions& options);

}  // namespace raysift
