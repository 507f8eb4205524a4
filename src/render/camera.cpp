// The pinhole camera: a default view for scenes without one, and the primary
// rays through pixel centres (normalised directions, so t is a distance).
#include "raysift/render/camera.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>

#include "raysift/core/parallel.h"

namespace raysift {
namespace {

constexpr float kFramedFovDeg = 45.0f;

float radians(float deg) {
    return deg * std::numbers::pi_v<float> / 180.0f;
}

}  // namespace

View default_view(const Scene& scene) {
    if (scene.view) return *scene.view;
    const BBox b = scene.bounds();
    View v;
    v.fov_deg = kFramedFovDeg;
    v.up = {0, 1, 0};
    if (b.is_empty()) {  // nothing to frame: look at the origin from +z
        v.look_at = {0, 0, 0};
        v.eye = {0, 0, 1};
        return v;
    }
    const float radius = 0.5f * length(b.diagonal());
    // From the front, a little from the right and above (+y up), far enough
    // that the bounding sphere touches the top and bottom of the picture.
    const Vec3 from = normalize(Vec3{0.3f, 0.35f, 1.0f});
    const float distance = (radius > 0.0f ? radius : 1.0f) / std::sin(0.5f * radians(kFramedFovDeg));
    v.look_at = b.center();
    v.eye = v.look_at + from * distance;
    return v;
}

std::vector<Ray> primary_rays(const Camera& camera) {
    const View& view = camera.view;
    if (camera.width <= 0 || camera.height <= 0)
        throw std::invalid_argument("camera: resolution " + std::to_string(camera.width) + "x" +
                                    std::to_string(camera.height) + " is not positive");
    if (!(view.fov_deg > 0.0f && view.fov_deg < 180.0f))
        throw std::invalid_argument("camera: vertical fov " + std::to_string(view.fov_deg) +
                                    " is not in (0, 180) degrees");
    const Vec3 ahead = view.look_at - view.eye;
    const Vec3 side = cross(ahead, view.up);
    if (!(length(ahead) > 0.0f) || !(length(side) > 0.0f) || !is_finite(view.eye))
        throw std::invalid_argument("camera: eye equals look-at, or up is parallel to the view direction");
    const Vec3 forward = normalize(ahead);
    const Vec3 right = normalize(side);
    const Vec3 up = cross(right, forward);
    const float half_h = std::tan(0.5f * radians(view.fov_deg));
    const float half_w = half_h * float(camera.width) / float(camera.height);

    std::vector<Ray> rays(size_t(camera.width) * size_t(camera.height));
    parallel_for(size_t(camera.height), 16, [&](size_t y0, size_t y1) {
        for (size_t y = y0; y < y1; ++y) {
            const float sy = (1.0f - 2.0f * (float(y) + 0.5f) / float(camera.height)) * half_h;
            for (size_t x = 0; x < size_t(camera.width); ++x) {
                const float sx = (2.0f * (float(x) + 0.5f) / float(camera.width) - 1.0f) * half_w;
                Ray& r = rays[y * size_t(camera.width) + x];
                r.org = view.eye;
                r.dir = normalize(forward + right * sx + up * sy);
                r.tmin = 0.0f;
                r.tmax = std::numeric_limits<float>::infinity();
            }
        }
    });
    return rays;
}

}  // namespace raysift
