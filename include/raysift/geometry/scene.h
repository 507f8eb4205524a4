// Scene: a flat list of triangles over a shared vertex array. Triangle i is
// primitive i of shared/spec/ray-files.md: meshes in file order, faces in
// file order, polygons fan-triangulated. Structures copy what they need into
// their own layouts; a Scene must outlive the structures built from it.
//
// A moving scene (motion blur) holds its vertices at two or more time steps
// evenly spaced over the shutter, normalised to [0, 1]; between steps every
// vertex moves linearly, as Embree's motion blur interpolates. Every tracer
// and the renderer place a vertex at a time with position_at(), so they all
// see the same triangle.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "raysift/core/bbox.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

/// Where a scene is best looked at from (eye, look-at, up, vertical fov).
/// The image's right is look-at - eye crossed with up (a right-handed
/// camera); `mirrored` flips it, for a view from a left-handed format
/// (pbrt's camera), so the image is the one that format's renderer makes.
struct View {
    Vec3 eye;
    Vec3 look_at;
    Vec3 up{0, 1, 0};
    float fov_deg = 60.0f;
    bool mirrored = false;
};

class Scene {
public:
    std::string name;                                  ///< file stem(s) or builtin:NAME
    std::vector<Vec3> positions;                       ///< shared vertices
    std::vector<std::array<uint32_t, 3>> indices;      ///< one index triple per triangle
    std::optional<View> view;                          ///< a known good camera, when there is one
    /// Vertex positions at time steps k / (steps - 1), k = 0 .. steps - 1:
    /// empty for a static scene; otherwise two or more arrays of
    /// positions.size() vertices each, time_steps[0] equal to positions.
    std::vector<std::vector<Vec3>> time_steps;

    size_t size() const { return indices.size(); }
    bool empty() const { return indices.empty(); }
    Triangle triangle(size_t i) const {
        const auto& t = indices[i];
        return {positions[t[0]], positions[t[1]], positions[t[2]]};
    }
    bool moving() const { return time_steps.size() >= 2; }
    /// 1 for a static scene.
    size_t time_step_count() const { return moving() ? time_steps.size() : 1; }
    /// Vertex v at `time` in [0, 1] (clamped): linear between the two time
    /// steps around it; positions[v] in a static scene.
    Vec3 position_at(uint32_t v, float time) const {
        if (!moving()) return positions[v];
        const float f = std::clamp(time, 0.0f, 1.0f) * float(time_steps.size() - 1);
        const size_t k = std::min(size_t(f), time_steps.size() - 2);
        const float w = f - float(k);
        return lerp(time_steps[k][v], time_steps[k + 1][v], w);
    }
    /// Triangle i at `time` (see position_at).
    Triangle triangle_at(size_t i, float time) const {
        const auto& t = indices[i];
        return {position_at(t[0], time), position_at(t[1], time), position_at(t[2], time)};
    }
    /// Bounds of all triangles (empty for an empty scene), over every time step.
    BBox bounds() const;
    /// Bounding box of every triangle, in primitive order.
    std::vector<BBox> triangle_bounds() const;
    /// Centroid of every triangle, in primitive order.
    std::vector<Vec3> triangle_centroids() const;

    /// Appends a triangle with its own three vertices; returns its primitive id.
    uint32_t add_triangle(const Vec3& a, const Vec3& b, const Vec3& c);
    /// Appends another scene's triangles after this one's (ids continue in
    /// order). A static scene joined to a moving one holds still at every
    /// step; two moving scenes must have the same number of steps
    /// (std::invalid_argument otherwise).
    void append(const Scene& other);
};

}  // namespace raysift
