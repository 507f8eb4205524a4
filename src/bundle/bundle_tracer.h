// BundleTracer: the one interface of the tracers that follow a bundle of
// rays as a whole rather than ray by ray, the exact polygonal beams of
// Heckbert and Hanrahan ("Beam Tracing Polygonal Objects", 1984) in
// bundle/beam/ and the cones of Amanatides ("Ray Tracing with Cones", 1984)
// in bundle/cone/. A renderer asks two things of them: which triangles a
// pixel sees, and how much of each (antialiasing by coverage), and how much
// of a polygonal area light a point sees (soft shadows). A virtual call per
// pixel or per shading point, never per ray.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "raysift/core/vec.h"

namespace raysift::bundle {

/// A pixel's pyramid: the eye and the directions from it through the
/// pixel's four corners on the film, in order around the pixel (not
/// necessarily unit length).
struct PixelBeam {
    Vec3 apex;
    std::array<Vec3, 4> corners;
};

/// A piece of one triangle that is the nearest surface within a pixel.
struct Fragment {
    uint32_t prim = 0;      ///< the triangle
    float coverage = 0.0f;  ///< its share of the pixel's film area, in (0, 1]
    Vec3 point{};           ///< a point of the visible piece on the triangle (its centroid), to shade
};

class BundleTracer {
public:
    virtual ~BundleTracer() = default;

    /// The visible pieces of `pixel`, one or more per triangle seen, in
    /// `out` (cleared first). The coverages sum to at most 1; the rest of
    /// the pixel sees the background. Supersampling the pixel's film area
    /// uniformly with a box filter converges to the same shares. Safe to
    /// call from many threads at once.
    virtual void pixel_coverage(const PixelBeam& pixel, std::vector<Fragment>& out) const = 0;

    /// The fraction in [0, 1] of the area of the planar convex polygon
    /// `light` (world-space vertices in order) that is visible from `point`:
    /// 1 when nothing lies between them, 0 when the light is hidden. Uniform
    /// points on the light, tested with shadow rays, converge to it. Safe to
    /// call from many threads at once.
    virtual float light_visibility(const Vec3& point, std::span<const Vec3> light) const = 0;
};

}  // namespace raysift::bundle
