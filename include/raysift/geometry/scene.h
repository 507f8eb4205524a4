// Scene: a flat list of triangles over a shared vertex array. Triangle i is
// primitive i of shared/spec/ray-files.md: meshes in file order, faces in
// file order, polygons fan-triangulated. Structures copy what they need into
// their own layouts; a Scene must outlive the structures built from it.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "raysift/core/bbox.h"
#include "raysift/geometry/triangle.h"

namespace raysift {

/// Where a scene is best looked at from (eye, look-at, up, vertical fov).
struct View {
    Vec3 eye;
    Vec3 look_at;
    Vec3 up{0, 1, 0};
    float fov_deg = 60.0f;
};

class Scene {
public:
    std::string name;                                  ///< file stem(s) or builtin:NAME
    std::vector<Vec3> positions;                       ///< shared vertices
    std::vector<std::array<uint32_t, 3>> indices;      ///< one index triple per triangle
    std::optional<View> view;                          ///< a known good camera, when there is one

    size_t size() const { return indices.size(); }
    bool empty() const { return indices.empty(); }
    Triangle triangle(size_t i) const {
        const auto& t = indices[i];
        return {positions[t[0]], positions[t[1]], positions[t[2]]};
    }
    /// Bounds of all triangles (empty for an empty scene).
    BBox bounds() const;
    /// Bounding box of every triangle, in primitive order.
    std::vector<BBox> triangle_bounds() const;
    /// Centroid of every triangle, in primitive order.
    std::vector<Vec3> triangle_centroids() const;

    /// Appends a triangle with its own three vertices; returns its primitive id.
    uint32_t add_triangle(const Vec3& a, const Vec3& b, const Vec3& c);
    /// Appends another scene's triangles after this one's (ids continue in order).
    void append(const Scene& other);
};

}  // namespace raysift
