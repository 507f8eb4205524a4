// ConeTracer: cone tracing after Amanatides, "Ray Tracing with Cones"
// (SIGGRAPH 1984). A pixel is traced as one cone whose cross-section is the
// disc of the pixel's area; a triangle's share of it is the area of that
// disc (a regular 16-gon of the same area) clipped by the triangle's three
// edge planes through the apex, composed front to back. Where two partly
// covering triangles overlap within the disc, so that their shares cannot be
// composed exactly, the cell is split in four and each quarter traced as its
// own cone, down to a bound. A light is traced the same way, one cone from
// the shading point over each piece of the polygon. Candidates come from a
// binned SAH BVH walked with a conservative cone/box test (the box's
// bounding sphere against the cone).
#pragma once

#include <vector>

#include "accel/bvh/binary_bvh.h"
#include "bundle/bundle_tracer.h"
#include "raysift/geometry/scene.h"

namespace raysift::bundle {

class ConeTracer final : public BundleTracer {
public:
    struct Config {
        /// Levels of four-way subdivision below a pixel's (or light piece's)
        /// cone where coverage is ambiguous (pieces that overlap in part):
        /// a leaf is 4^-max_depth of it. 0..8.
        int max_depth = 3;
        /// Levels down to which a cell that any visible piece covers in part
        /// is split even when its composition is exact for the disc: each
        /// level halves the disc's error against the cell's true shape. 0..max_depth.
        int min_depth = 1;
    };

    /// Builds the tree over the scene's triangles (time step 0 of a moving
    /// scene). Throws InputError for a max_depth outside 0..8 or a min_depth outside 0..max_depth.
    explicit ConeTracer(const Scene& scene, const Config& config);
    explicit ConeTracer(const Scene& scene) : ConeTracer(scene, Config{}) {}

    /// Throws InputError for a non-finite pixel or one whose corners do not
    /// all lie within 90 degrees of its centre direction.
    void pixel_coverage(const PixelBeam& pixel, std::vector<Fragment>& out) const override;
    /// Throws InputError for fewer than 3 vertices, non-finite ones, or a
    /// polygon of zero area or not convex. A point in the light's plane sees 0.
    float light_visibility(const Vec3& point, std::span<const Vec3> light) const override;

    struct Frame;
    struct Query;

private:
    void gather(const Frame& frame, Query& query) const;

    Config config_;
    std::vector<Triangle> triangles_;  ///< in the tree's leaf order
    std::vector<uint32_t> prims_;      ///< scene id of triangles_[i]
    bvh::BinaryBvh bvh_;               ///< leaves index triangles_ directly
};

}  // namespace raysift::bundle
