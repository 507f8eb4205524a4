// The item buffer: first-hit visibility from the eye by rasterising the
// triangles into a buffer of triangle ids (Weghorst, Hooper and Greenberg,
// "Improved Computational Methods for Ray Tracing", ACM TOG 3(1), 1984):
// what directional partitioning gives camera rays, at the cost of one pass
// over every triangle. Pixel centres are sampled exactly where the pinhole
// primary rays of primary_rays() pass, nearest depth first, ties to the
// smaller id, so the buffer is the same for any thread count.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"
#include "raysift/render/camera.h"

namespace raysift {

struct ItemBuffer {
    int width = 0, height = 0;
    std::vector<uint32_t> prim;  ///< per pixel, row-major from the top-left; kInvalidPrim where none covers it
};

/// Rasterises every triangle of the scene seen through the camera's pinhole.
ItemBuffer rasterise_items(const Scene& scene, const Camera& camera);

/// The closest hits of the camera's primary rays that the buffer implies:
/// each pixel's ray tested against its triangle alone with the watertight
/// test (a miss where the rasteriser and the ray disagree at an edge).
std::vector<Hit> item_buffer_hits(const Scene& scene, const ItemBuffer& items, std::span<const Ray> primary);

}  // namespace raysift
