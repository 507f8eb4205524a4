// Camera: a pinhole camera (eye, look-at, up, vertical fov, resolution) and
// its primary rays through pixel centres, row-major from the top-left.
#pragma once

#include <vector>

#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

namespace raysift {

struct Camera {
    View view;
    int width = 640, height = 480;
};

/// The scene's own view when it has one, otherwise one framed from outside
/// (eye outside the bounds looking at the centre, the whole model in view):
/// from direction (0.3, 0.35, 1) with +y up and a vertical fov of 45 degrees,
/// at the distance where the bounding sphere fills the picture's height.
View default_view(const Scene& scene);
/// Primary rays through pixel centres (tmin 0, tmax inf), one per pixel, with
/// unit directions (so t is the distance from the eye). Throws
/// std::invalid_argument for a non-positive resolution, a fov outside
/// (0, 180) degrees, or an eye at the look-at point or up along the view axis.
std::vector<Ray> primary_rays(const Camera& camera);

}  // namespace raysift
