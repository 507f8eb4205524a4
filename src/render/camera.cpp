// The camera: a default view for scenes without one, the pinhole primary
// rays through pixel centres (normalised directions, so t is a distance),
// and the thin-lens camera of the renderer (Cook, Porter and Carpenter,
// "Distributed Ray Tracing", 1984; pbrt-v4 sec. 5.2.3).
#include "raysift/render/camera.h"

#include <algorithm>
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

namespace {

/// The camera's orthonormal frame and film half-extents at distance 1; throws
/// std::invalid_argument for a camera primary_rays refuses.
struct Frame {
    Vec3 forward, right, up;
    float half_w, half_h;
};

Frame camera_frame(const Camera& camera) {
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
    Frame f;
    f.forward = normalize(ahead);
    f.right = normalize(side);
    f.up = cross(f.right, f.forward);
    if (view.mirrored) f.right = -f.right;
    f.half_h = std::tan(0.5f * radians(view.fov_deg));
    f.half_w = f.half_h * float(camera.width) / float(camera.height);
    return f;
}

}  // namespace

std::vector<Ray> primary_rays(const Camera& camera) {
    Camera pinhole = camera;  // the lens and shutter play no part
    pinhole.aperture = pinhole.focus_distance = 0.0f;
    pinhole.shutter_open = 0.0f;
    pinhole.shutter_close = 1.0f;
    const LensCamera lens(pinhole);
    std::vector<Ray> rays(size_t(camera.width) * size_t(camera.height));
    parallel_for(size_t(camera.height), 16, [&](size_t y0, size_t y1) {
        for (size_t y = y0; y < y1; ++y)
            for (size_t x = 0; x < size_t(camera.width); ++x)
                rays[y * size_t(camera.width) + x] = lens.ray(float(x) + 0.5f, float(y) + 0.5f, 0.0f, 0.0f);
    });
    return rays;
}

RayOrder parse_ray_order(const std::string& s) {
    if (s == "rows") return RayOrder::rows;
    if (s == "tiles") return RayOrder::tiles;
    throw std::invalid_argument("ray order '" + s + "' is not rows or tiles");
}

std::vector<uint32_t> ray_order_pixels(const Camera& camera, RayOrder order) {
    camera_frame(camera);  // the same checks as primary_rays
    const uint32_t w = uint32_t(camera.width), h = uint32_t(camera.height), t = kRayTile;
    std::vector<uint32_t> pixels;
    pixels.reserve(size_t(w) * h);
    if (order == RayOrder::rows) {
        for (uint32_t i = 0; i < w * h; ++i) pixels.push_back(i);
        return pixels;
    }
    for (uint32_t ty = 0; ty < h; ty += t)
        for (uint32_t tx = 0; tx < w; tx += t)
            for (uint32_t y = ty; y < std::min(h, ty + t); ++y)
                for (uint32_t x = tx; x < std::min(w, tx + t); ++x) pixels.push_back(y * w + x);
    return pixels;
}

std::vector<Ray> primary_rays(const Camera& camera, RayOrder order) {
    std::vector<Ray> rows = primary_rays(camera);
    if (order == RayOrder::rows) return rows;
    const std::vector<uint32_t> pixels = ray_order_pixels(camera, order);
    std::vector<Ray> rays(rows.size());
    for (size_t k = 0; k < pixels.size(); ++k) rays[k] = rows[pixels[k]];
    return rays;
}

std::pair<float, float> concentric_disk(float u, float v) {
    const float a = 2.0f * u - 1.0f, b = 2.0f * v - 1.0f;
    if (a == 0.0f && b == 0.0f) return {0.0f, 0.0f};
    constexpr float kQuarter = std::numbers::pi_v<float> / 4.0f;
    float r, theta;
    if (std::fabs(a) > std::fabs(b)) {
        r = a;
        theta = kQuarter * (b / a);
    } else {
        r = b;
        theta = 2.0f * kQuarter - kQuarter * (a / b);
    }
    return {r * std::cos(theta), r * std::sin(theta)};
}

LensCamera::LensCamera(const Camera& camera) {
    const Frame f = camera_frame(camera);
    if (!(camera.aperture >= 0.0f) || !(camera.focus_distance >= 0.0f) || !std::isfinite(camera.aperture) ||
        !std::isfinite(camera.focus_distance))
        throw std::invalid_argument("camera: the aperture and focus distance must be finite and not negative");
    if (!(camera.shutter_open >= 0.0f && camera.shutter_open <= camera.shutter_close && camera.shutter_close <= 1.0f))
        throw std::invalid_argument("camera: the shutter must be an interval open <= close within [0, 1]");
    eye_ = camera.view.eye;
    forward_ = f.forward;
    right_ = f.right;
    up_ = f.up;
    half_w_ = f.half_w;
    half_h_ = f.half_h;
    width_ = float(camera.width);
    height_ = float(camera.height);
    lens_radius_ = 0.5f * camera.aperture;
    focus_ = camera.focus_distance > 0.0f ? camera.focus_distance
                                          : dot(camera.view.look_at - camera.view.eye, f.forward);
    open_ = camera.shutter_open;
    close_ = camera.shutter_close;
}

Ray LensCamera::ray(float fx, float fy, float lens_u, float lens_v) const {
    const float sx = (2.0f * fx / width_ - 1.0f) * half_w_;
    const float sy = (1.0f - 2.0f * fy / height_) * half_h_;
    const Vec3 through = forward_ + right_ * sx + up_ * sy;  // reaches the focus plane at t = focus_
    Ray r;
    r.tmin = 0.0f;
    r.tmax = std::numeric_limits<float>::infinity();
    if (lens_radius_ <= 0.0f) {
        r.org = eye_;
        r.dir = normalize(through);
        return r;
    }
    const auto [dx, dy] = concentric_disk(lens_u, lens_v);
    const Vec3 focus_point = eye_ + through * focus_;
    r.org = eye_ + right_ * (dx * lens_radius_) + up_ * (dy * lens_radius_);
    r.dir = normalize(focus_point - r.org);
    return r;
}

float LensCamera::time(float u) const {
    return open_ + (close_ - open_) * u;
}

}  // namespace raysift
