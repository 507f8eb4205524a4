// InstancedScene: geometries (triangle meshes) placed by affine transforms,
// directly or through groups of placements nested to a bounded depth — the
// "aggregate object" of Kay and Kajiya's hierarchies and the instancing of
// Embree (RTC_GEOMETRY_TYPE_INSTANCE) and pbrt (ObjectInstance).
//
// A placement puts one object, a geometry or a group, into its parent with
// a 3x4 transform (object space to parent space). The root group holds the
// scene's top placements. Every path from the root to a geometry is one
// leaf placement ("instance"), numbered depth first in file order: that is
// the `inst` of shared/spec/ray-files.md version 2, and `prim` is the
// triangle within its geometry. validate() rejects cycles, dangling ids,
// singular or non-finite transforms and nesting deeper than max_depth with
// an InputError naming the placement.
//
// A moving placement also holds its map at shutter close (the first is at
// open); at ray time t in [0, 1] its map is the entry-wise interpolation
// (1-t) M0 + t M1, as Embree interpolates an instance of two time steps.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "raysift/core/bbox.h"
#include "raysift/core/ray.h"
#include "raysift/geometry/scene.h"

namespace raysift {

/// An affine map p -> L p + t as a 3x4 row-major matrix (rows of L, then t in column 3).
struct Affine {
    std::array<std::array<float, 4>, 3> m{{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};

    static Affine identity() { return {}; }
    static Affine translation(const Vec3& t);
    static Affine scaling(const Vec3& s);
    /// A rotation by `degrees` about a unit axis through the origin.
    static Affine rotation(const Vec3& axis, float degrees);

    Vec3 point(const Vec3& p) const {
        return {m[0][0] * p.x + m[0][1] * p.y + m[0][2] * p.z + m[0][3],
                m[1][0] * p.x + m[1][1] * p.y + m[1][2] * p.z + m[1][3],
                m[2][0] * p.x + m[2][1] * p.y + m[2][2] * p.z + m[2][3]};
    }
    Vec3 vector(const Vec3& d) const {
        return {m[0][0] * d.x + m[0][1] * d.y + m[0][2] * d.z, m[1][0] * d.x + m[1][1] * d.y + m[1][2] * d.z,
                m[2][0] * d.x + m[2][1] * d.y + m[2][2] * d.z};
    }
    /// A normal carried the same way: by the inverse transpose of L (not normalised).
    Vec3 normal(const Vec3& n) const;
    /// The ray in this map's target space, direction not renormalised, so t is unchanged.
    Ray ray(const Ray& r) const { return {point(r.org), r.tmin, vector(r.dir), r.tmax}; }
    /// The box around the eight transformed corners of b (empty stays empty).
    BBox box(const BBox& b) const;
    double determinant() const;
    bool is_finite() const;
    /// The inverse map, computed in double; the caller checks that the determinant is not 0.
    Affine inverse() const;
    /// This map after `inner`: p -> this(inner(p)).
    Affine operator*(const Affine& inner) const;
    /// The entry-wise interpolation (1-t) a + t b, in float (every tracer and the reference compute it so).
    static Affine lerp(const Affine& a, const Affine& b, float t);
};

/// What a placement puts in place: geometry `index` or group `index`.
struct ObjectRef {
    enum class Kind : uint8_t { geometry, group };
    Kind kind = Kind::geometry;
    uint32_t index = 0;
};

struct Placement {
    ObjectRef object;
    Affine transform;  ///< object space to the parent's space (at shutter open when it moves)
    std::string name;  ///< for messages: the node, object or line it came from
    std::optional<Affine> close{};  ///< the map at shutter close, for a moving placement

    bool moving() const { return close.has_value(); }
    /// The map at ray time `time` in [0, 1] (`transform` for a still placement).
    Affine at(float time) const { return close ? Affine::lerp(transform, *close, time) : transform; }
};

struct InstanceGroup {
    std::string name;
    std::vector<Placement> placements;
};

/// Embree's RTC_MAX_INSTANCE_LEVEL_COUNT is a build option (default 1); raysift allows this many by default.
inline constexpr uint32_t kDefaultMaxInstanceDepth = 8;

class InstancedScene {
public:
    std::string name;
    std::vector<Scene> geometries;
    std::vector<Vec3> base_colours;     ///< per geometry (linear RGB) when known; empty otherwise
    std::vector<InstanceGroup> groups;  ///< groups[root] holds the top placements
    uint32_t root = 0;
    uint32_t max_depth = kDefaultMaxInstanceDepth;  ///< most placements on a path from the root to a geometry
    std::optional<View> view;

    /// Throws InputError (naming the scene, or `source` when given, the file
    /// it came from, and the placement) on a cycle, a dangling id, a singular
    /// or non-finite transform, nesting deeper than max_depth, or more leaf
    /// placements than ids; for a moving placement also a close map that is
    /// singular or non-finite, or whose interpolation with the open map turns
    /// singular within the shutter (its determinant, a cubic in t, changes sign).
    void validate(const std::string& source = {}) const;

    /// Whether any placement moves.
    bool moving() const;
    /// Calls fn(inst, geometry, world map at open, world map at close,
    /// moving placements on its path) for every leaf placement in `inst`
    /// order. With at most one moving placement on the path the world map
    /// is the interpolation of the two ends at every time; with more it is not.
    void for_each_instance_motion(
        const std::function<void(uint32_t, uint32_t, const Affine&, const Affine&, uint32_t)>& fn) const;

    /// Leaf placements of group g (every path from it to a geometry).
    uint64_t leaf_count(uint32_t group) const;
    uint64_t instance_count() const { return leaf_count(root); }
    uint64_t unique_triangles() const;
    /// Triangles of every leaf placement: what a flattened scene would hold.
    uint64_t virtual_triangles() const;
    /// Calls fn(inst, geometry, object-to-world) for every leaf placement in `inst` order.
    void for_each_instance(const std::function<void(uint32_t, uint32_t, const Affine&)>& fn) const;
    /// One flat scene over all world triangles, placements in `inst` order,
    /// each geometry's triangles in order; first_prim (when given) receives
    /// each instance's first triangle in it, and its geometry. A moving
    /// scene flattens to two time steps (its world maps at open and close);
    /// InputError where a path holds two moving placements (not linear in t).
    Scene flatten(std::vector<uint64_t>* first_prim = nullptr, std::vector<uint32_t>* geometry_of = nullptr) const;
    /// World bounds of every placed triangle (over the whole shutter).
    BBox bounds() const;
};

/// One geometry placed once, untransformed: a flat scene as an instanced one.
InstancedScene single_instance(Scene scene);

}  // namespace raysift
