// Polytope: a convex cell of a BSP tree as a closed polygon mesh in double
// precision, for the surface area heuristic with the exact areas of convex
// cells (Ize, Wald and Parker, "Ray Tracing with the BSP Tree", RT 2008).
// A cell is cut by a plane into the parts below and above it; the areas of
// both parts are found without building them: the clipped faces give their
// own areas, and the cap's area is the length of the clipped faces' summed
// vector area (the vector areas of a closed surface add up to zero).
#pragma once

#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include "raysift/core/bbox.h"

namespace raysift::bsp {

struct DVec3 {
    double x = 0, y = 0, z = 0;
    double operator[](int a) const { return a == 0 ? x : (a == 1 ? y : z); }
};
inline DVec3 operator+(const DVec3& a, const DVec3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline DVec3 operator-(const DVec3& a, const DVec3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline DVec3 operator*(const DVec3& a, double s) { return {a.x * s, a.y * s, a.z * s}; }
inline double dot(const DVec3& a, const DVec3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline DVec3 cross(const DVec3& a, const DVec3& b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double length(const DVec3& a) { return std::sqrt(dot(a, a)); }
inline DVec3 to_double(const Vec3& v) { return {v.x, v.y, v.z}; }

/// The plane n.p = d; "below" is n.p - d <= 0.
struct Plane {
    DVec3 n;
    double d = 0;
    double distance(const DVec3& p) const { return dot(n, p) - d; }
};

class Polytope {
public:
    static Polytope box(const BBox& b);

    double area() const;
    bool empty() const { return face_start_.size() < 2; }
    /// The surface areas of the parts below and above the plane, each with its cap.
    std::pair<double, double> split_areas(const Plane& plane) const;
    /// The parts below and above the plane.
    std::pair<Polytope, Polytope> split(const Plane& plane) const;
    /// The smallest and largest n.p over the vertices.
    std::pair<double, double> extent(const DVec3& n) const;

private:
    void add_face(const std::vector<DVec3>& face);

    std::vector<DVec3> verts_;         ///< the faces' vertices, face by face, counter-clockwise from outside
    std::vector<uint32_t> face_start_; ///< face f is verts_[face_start_[f] .. face_start_[f + 1])
};

/// Clips the convex polygon `in` to n.p - d <= 0 (side = +1) or >= 0 (side = -1), appending to `out`.
void clip_polygon(const DVec3* in, size_t count, const Plane& plane, double side, std::vector<DVec3>& out);

}  // namespace raysift::bsp
