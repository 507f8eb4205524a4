// The coverage renderer: one picture of a world made two ways so that the
// two can be compared, by supersampling (N stratified film samples per
// pixel through an ordinary Accel, a box filter, and N stratified shadow
// rays per shading point towards each polygonal area light) or by a
// BundleTracer (a pixel's exact visible fragments with their coverage; the
// exact visible fraction of each light), after the beam tracing of
// Heckbert and Hanrahan (1984) and the exact soft shadows of Overbeck,
// Ramamoorthi and Mark (2007).
//
// The shading is chosen so that each study has one source of error:
//   without shadows, a triangle's colour is flat: its diffuse colour times
//     |cos| between its normal and the direction from its centroid to the
//     eye, so a pixel is exactly the coverage-weighted sum of its
//     triangles' colours plus the background's share of the environment;
//   with shadows, a point adds diffuse / pi times, per area light, the
//     light's unoccluded irradiance there (Lambert's polygon formula,
//     exact) times the light's visible fraction (the one estimated part),
//     and an emitter shows its emission.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "bundle/bundle_tracer.h"
#include "raysift/accel/accel.h"
#include "raysift/render/image.h"
#include "raysift/render/world.h"

namespace raysift::bundle {

struct CoverageOptions {
    /// "rays" (supersampling) or the name of a bundle tracer (bundle_tracer_names()).
    std::string visibility = "rays";
    /// "none", "rays" (shadow rays) or the name of a bundle tracer.
    std::string shadows = "none";
    int samples = 16;      ///< film samples per pixel when visibility is "rays", 1 .. kMaxSamples
    int shadow_rays = 16;  ///< shadow rays per shading point and light when shadows is "rays", 1 .. kMaxSamples
    uint64_t seed = 1;
    static constexpr int kMaxSamples = 1 << 16;
};

/// The bundle tracers a renderer can be given by name ("beam").
std::vector<std::string> bundle_tracer_names();
/// The named bundle tracer over a static scene (which must outlive it);
/// InputError naming `flag` for an unknown name.
std::unique_ptr<BundleTracer> make_bundle_tracer(const std::string& name, const Scene& scene,
                                                 const std::string& flag = "--visibility");

/// Checks the options (InputError with a one-line message naming the flag).
void check_coverage_options(const CoverageOptions& options);

/// The world's area lights as convex polygons: each emissive triangle,
/// or the quad of two coplanar emitters that share an edge; degenerate
/// emitters are left out.
struct AreaLight {
    std::vector<Vec3> polygon;  ///< counter-clockwise seen from the side it lights
    Vec3 radiance;
};
std::vector<AreaLight> area_lights(const World& world);

/// What a render counted: the mean number of fragments (visible triangles)
/// per pixel when visibility is a bundle tracer, else 0.
struct CoverageStats {
    double fragments_per_pixel = 0;
};

/// Renders the world's camera (pinhole; every pixel in parallel, the same
/// picture for any thread count). `accel` traces the rays of the "rays"
/// methods and the camera rays of the shading points; `tracer` (required
/// when a method names one) answers the bundle queries.
FloatImage render_coverage(const World& world, const Accel& accel, const BundleTracer* tracer,
                           const CoverageOptions& options, CoverageStats* stats = nullptr);

/// Root mean square difference over every pixel and channel (InputError when the sizes differ).
double rmse(const FloatImage& a, const FloatImage& b);

}  // namespace raysift::bundle
