// Camera: a pinhole or thin-lens camera (eye, look-at, up, vertical fov,
// resolution, aperture, focus distance, shutter) and its primary rays
// through pixel centres, row-major from the top-left.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

namespace raysift {

struct Camera {
    View view;
    int width = 640, height = 480;
    /// Thin lens (Cook et al. 1984; pbrt's PerspectiveCamera): the lens
    /// diameter in scene units (0 = pinhole) and the distance from the eye
    /// of the plane in focus along the view direction (0 = the look-at point's).
    float aperture = 0.0f;
    float focus_distance = 0.0f;
    /// The shutter interval within the scene's normalised time [0, 1]: a
    /// camera ray's time is uniform in [shutter_open, shutter_close].
    float shutter_open = 0.0f, shutter_close = 1.0f;
};

/// The scene's own view when it has one, otherwise one framed from outside
/// (eye outside the bounds looking at the centre, the whole model in view):
/// from direction (0.3, 0.35, 1) with +y up and a vertical fov of 45 degrees,
/// at the distance where the bounding sphere fills the picture's height.
View default_view(const Scene& scene);
/// Primary rays through pixel centres (tmin 0, tmax inf), one per pixel, through
/// the lens centre (aperture and shutter play no part: these are the pinhole
/// rays of the benchmark workloads), with
/// unit directions (so t is the distance from the eye). Throws
/// std::invalid_argument for a non-positive resolution, a fov outside
/// (0, 180) degrees, or an eye at the look-at point or up along the view axis.
std::vector<Ray> primary_rays(const Camera& camera);

/// The order of a camera's primary rays: rows (row-major from the top-left,
/// the default) or tiles of kRayTile x kRayTile pixels (256 rays, one
/// Accel::kChunk, so the frustum traversal of TraceMode::frustum gets a
/// square tile per chunk), the tiles row-major and row-major inside, the
/// tiles at the right and bottom edges cut short.
enum class RayOrder { rows, tiles };
inline constexpr int kRayTile = 16;
/// "rows" or "tiles"; throws std::invalid_argument naming the value otherwise.
RayOrder parse_ray_order(const std::string& s);
/// The pixel (y * width + x) of each ray in `order`.
std::vector<uint32_t> ray_order_pixels(const Camera& camera, RayOrder order);
/// primary_rays in `order`: ray k is the one through pixel ray_order_pixels(camera, order)[k].
std::vector<Ray> primary_rays(const Camera& camera, RayOrder order);

/// The rays of a Camera with its lens and shutter (pbrt-v4's
/// PerspectiveCamera): a film point in pixel units (x right, y down from
/// the top-left corner), a lens sample in [0, 1)^2 mapped to the lens disk
/// by Shirley and Chiu's concentric mapping ("A Low Distortion Map Between
/// Disk and Square", 1997), and every ray of one film point, whatever its
/// lens point, crossing the plane in focus at the same place.
class LensCamera {
public:
    /// Checks the camera as primary_rays does (std::invalid_argument), and a
    /// negative aperture or focus distance, or a shutter outside [0, 1].
    explicit LensCamera(const Camera& camera);

    /// A unit-direction ray (tmin 0, tmax inf) through film point (fx, fy).
    Ray ray(float fx, float fy, float lens_u, float lens_v) const;
    /// The ray time for u in [0, 1): uniform over the shutter.
    float time(float u) const;
    /// The distance of the plane in focus from the eye, along the view axis.
    float focus_distance() const { return focus_; }

private:
    Vec3 eye_, forward_, right_, up_;
    float half_w_, half_h_, width_, height_;
    float lens_radius_, focus_, open_, close_;
};

/// A point of [0, 1)^2 on the unit disk, by the concentric mapping.
std::pair<float, float> concentric_disk(float u, float v);

}  // namespace raysift
