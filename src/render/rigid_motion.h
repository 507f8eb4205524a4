// Rigid motion of a mesh over the shutter: a transform (scale, then rotate
// about an axis through the origin, then translate) at shutter open and
// one at close, in between the scales and translations linear and the
// rotation spherically interpolated (Shoemake 1985, "Animating rotation
// with quaternion curves"). Sampled at evenly spaced time steps into
// Scene::time_steps, between which vertices move linearly. Private to
// src/render (the scene files and the builtin worlds).
#pragma once

#include <cmath>
#include <numbers>
#include <vector>

#include "raysift/core/vec.h"

namespace raysift::render {

/// A unit quaternion (w, v).
struct Rotation {
    float w = 1;
    Vec3 v{0, 0, 0};

    static Rotation about(const Vec3& axis, float degrees) {
        const float half = 0.5f * degrees * std::numbers::pi_v<float> / 180.0f;
        return {std::cos(half), normalize(axis) * std::sin(half)};
    }
    Vec3 apply(const Vec3& p) const {
        const Vec3 t = cross(v, p) * 2.0f;
        return p + t * w + cross(v, t);
    }
};

/// Shoemake's slerp along the shorter arc.
inline Rotation slerp(Rotation a, Rotation b, float t) {
    float d = a.w * b.w + dot(a.v, b.v);
    if (d < 0) {
        b = {-b.w, -b.v};
        d = -d;
    }
    float wa = 1 - t, wb = t;
    if (d < 0.9995f) {
        const float theta = std::acos(d), s = std::sin(theta);
        wa = std::sin((1 - t) * theta) / s;
        wb = std::sin(t * theta) / s;
    }
    Rotation r{a.w * wa + b.w * wb, a.v * wa + b.v * wb};
    const float n = std::sqrt(r.w * r.w + dot(r.v, r.v));
    return {r.w / n, r.v * (1 / n)};
}

struct RigidTransform {
    Vec3 translate{0, 0, 0};
    Rotation rotate;
    Vec3 scale{1, 1, 1};

    Vec3 apply(const Vec3& p) const { return rotate.apply(p * scale) + translate; }
};

inline RigidTransform interpolate(const RigidTransform& a, const RigidTransform& b, float t) {
    return {lerp(a.translate, b.translate, t), slerp(a.rotate, b.rotate, t), lerp(a.scale, b.scale, t)};
}

/// The vertices at `steps` (>= 2) times k / (steps - 1) from open to close.
inline std::vector<std::vector<Vec3>> sample_motion(const std::vector<Vec3>& local, const RigidTransform& open,
                                                    const RigidTransform& close, size_t steps) {
    std::vector<std::vector<Vec3>> out(steps);
    for (size_t k = 0; k < steps; ++k) {
        const RigidTransform at = interpolate(open, close, float(k) / float(steps - 1));
        out[k].reserve(local.size());
        for (const Vec3& p : local) out[k].push_back(at.apply(p));
    }
    return out;
}

}  // namespace raysift::render
