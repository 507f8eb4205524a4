// The direction cube shared by the directional structures: the directions
// around a point as six faces of a cube, each a res x res grid of cells
// (Haines and Greenberg, "The Light Buffer: A Shadow-Testing Accelerator",
// IEEE CG&A 6(9), 1986), the conservative projection of a triangle onto it,
// and the test that an occlusion ray runs from a surface to a point light
// closely enough to be answered from one cell.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <span>

#include "raysift/accel/accel.h"
#include "raysift/geometry/triangle.h"

namespace raysift::directional {

/// The cube face a direction leaves through: its major axis and sign, and
/// the other two axes in the order of the face coordinates (u, v).
struct CubeFace {
    int axis = 2, a = 0, b = 1;
    double sign = 1;

    static CubeFace of(int face) { return {face / 2, (face / 2 + 1) % 3, (face / 2 + 2) % 3, face % 2 ? -1.0 : 1.0}; }
};

/// A direction as a face (0..5: +x, -x, +y, -y, +z, -z) and coordinates
/// (u, v) in [-1, 1]: the other two components over the major one's magnitude.
struct CubeDirection {
    int face = 0;
    double u = 0, v = 0;
};
CubeDirection cube_direction(double x, double y, double z);

/// The cells of a cube of res x res cells per face, numbered face by face.
struct DirectionGrid {
    int res = 64;

    int cell_count() const { return 6 * res * res; }
    /// The column or row of face coordinate c in [-1, 1].
    int index(double c) const;
    int cell(int face, int i, int j) const { return (face * res + j) * res + i; }
    int cell(const CubeDirection& d) const { return cell(d.face, index(d.u), index(d.v)); }
};

/// Calls `cell` for every cell of `grid` that a direction from `light` to a
/// point of `tri` falls in, or within `margin` (in face coordinates) of one:
/// the triangle is clipped to each face's pyramid and its image tested
/// against the cells by separating axes, in double. The triangle must not
/// touch the light.
void project_triangle(const Triangle& tri, const Vec3& light, const DirectionGrid& grid, double margin,
                      const std::function<void(int)>& cell);

/// A lower bound of the distance from p to the box.
double distance_to_box(const Vec3& p, const BBox& box);

/// An occlusion ray from a surface to a point light, seen from the light:
/// its cell and how far from the light its window reaches.
struct LightRay {
    int cell = 0;
    double far_distance = 0;  ///< the farthest point of [tmin, tmax] from the light, rounded up
};

/// Whether `ray` runs to `light` so closely that every point of its window
/// at least `near` from the light lies, seen from the light, in one cell of
/// `grid` (then `out` says which): the window ends at or before the light
/// (tmax <= 1 with dir = light - org up to rounding), the origin is `near`
/// or more from the light, and the directions of those points, bounded from
/// the rounding of dir, stay inside one cell.
bool light_ray(const Ray& ray, const Vec3& light, double near, const DirectionGrid& grid, LightRay& out);

/// The light of `--param light=x,y,z`, if given (std::invalid_argument otherwise).
std::optional<Vec3> light_param(const AccelConfig& config);

/// Rays a batch needs before common_end_point takes their end for a light.
inline constexpr size_t kMinCommonRays = 32;
/// The point every ray of the batch ends at (org + dir of its first ray,
/// every other within rounding, tmax <= 1); nothing when they do not share
/// one or are fewer than kMinCommonRays.
std::optional<Vec3> common_end_point(std::span<const Ray> rays);

}  // namespace raysift::directional
