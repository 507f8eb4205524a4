// BeamTracer: exact polygonal beams through the scene's BVH (Heckbert and
// Hanrahan, "Beam Tracing Polygonal Objects", SIGGRAPH 1984), for exact
// pixel coverage, and shadow beams from a point to a polygonal light
// (Overbeck, Ramamoorthi and Mark, "A Real-time Beam Tracer with
// Application to Exact Soft Shadows", EGSR 2007), for exact soft shadows.
//
// A beam is a pyramid from an apex through a convex cross-section polygon
// on a plane (a pixel on the film; the light itself). The BVH is walked
// with a conservative beam/box test (a box is skipped when it lies wholly
// outside one of the pyramid's planes, or, for a pixel, wholly behind the
// farthest visible surface once the pixel is covered), front to back.
// Each triangle reached is projected from the apex onto the cross-section
// plane, clipped (in homogeneous coordinates against the near plane, then
// against the cross-section) and inserted into the beam's subdivision:
// convex pieces of the cross-section, each with the nearest triangle seen
// through it. A triangle that covers a piece partly splits it (the piece's
// sub-beams), and where two triangles cross in depth the piece is split
// along the line where their depths are equal (on the film a plane's
// inverse depth is affine, so that line is straight): the answer is exact
// up to double rounding, interpenetration included.
#pragma once

#include <vector>

#include "accel/bvh/binary_bvh.h"
#include "bundle/bundle_tracer.h"
#include "raysift/geometry/scene.h"

namespace raysift::bundle::beam {

class BeamTracer final : public BundleTracer {
public:
    /// Builds the binned SAH BVH of a static scene (InputError for a moving
    /// one); the scene must outlive the tracer.
    explicit BeamTracer(const Scene& scene);

    /// Coverage is the film-area share: the four corner directions should
    /// reach one plane (the film) at equal depth along its normal, as a
    /// camera's film corners do; the cross-section is the plane through them.
    void pixel_coverage(const PixelBeam& pixel, std::vector<Fragment>& out) const override;
    /// Occluders strictly between the point and the light's plane (a
    /// relative margin of kShadowMargin at both ends) count. A light of
    /// fewer than three vertices, zero area or not convex throws
    /// InputError; a point in the light's plane sees all of it (1).
    float light_visibility(const Vec3& point, std::span<const Vec3> light) const override;

    /// The share of the distance from the point to the light left out at
    /// each end of a shadow beam (shadow rays should use the same window).
    static constexpr double kShadowMargin = 1e-4;

private:
    const Scene& scene_;
    bvh::BinaryBvh bvh_;
};

}  // namespace raysift::bundle::beam
