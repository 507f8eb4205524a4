// The renderer's integrators over a World, in a wavefront design: each
// sample pass makes a batch of camera rays for every pixel, traces it
// (closest hits), shades every hit in parallel, then traces the batch of
// shadow rays (occlusion) and the batches of continuation rays the shading
// made, and so on until no path is left. Every trace is one large
// Accel::trace call with a time per ray.
//   whitted       direct light (lights and sampled area lights) and the
//                 perfect mirror and glass recursion (Whitted, "An Improved
//                 Illumination Model for Shaded Display", 1980), glass
//                 splitting into its reflected and refracted rays
//   distribution  Cook's distribution ray tracing (Cook, Porter and Carpenter
//                 1984): soft shadows, glossy reflection, depth of field and
//                 motion blur, with area lights sampled by multiple importance
//                 sampling between light and BSDF samples (Veach and Guibas,
//                 "Optimally Combining Sampling Techniques", 1995, power
//                 heuristic); no diffuse interreflection
//   path          the unidirectional path tracer with next-event estimation,
//                 the same MIS and Russian roulette (pbrt-v4 sec. 13.4): the
//                 ground truth
// Every integrator shades with the interpolated shading normal of
// World::normals where a triangle has them (docs/rendering.md).
// Every random number is a sample of the Sampler keyed by (pixel, sample
// index, dimension), so the image is the same for any thread count and any
// structure. The dimensions, in order:
//   0-1 film position, 2-3 lens, 4 time, then for bounce b from 5 + 7 b:
//   light selection (1), light position (2), BSDF lobe (1), BSDF direction (2),
//   Russian roulette (1).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/render/filter.h"
#include "raysift/render/image.h"
#include "raysift/render/sampler.h"
#include "raysift/render/world.h"

namespace raysift {

enum class IntegratorKind { whitted, distribution, path };
/// "whitted", "distribution" or "path"; throws std::invalid_argument.
IntegratorKind parse_integrator(const std::string& s);
const char* to_string(IntegratorKind kind);

/// What a traced ray is for: camera rays, shadow rays to lights, rays
/// leaving a glossy or perfectly specular surface, and diffuse bounces.
enum class RayKind { camera, light, glossy, bounce };
inline constexpr size_t kRayKinds = 4;
const char* to_string(RayKind kind);

/// The sampler dimensions of each effect.
namespace sample_dim {
inline constexpr uint32_t kFilm = 0, kLens = 2, kTime = 4, kFirstBounce = 5, kPerBounce = 7;
inline constexpr uint32_t kLightSelect = 0, kLightPosition = 1, kLobe = 3, kDirection = 4, kRoulette = 6;
}  // namespace sample_dim

/// The pixels [x0, x1) x [y0, y1) of an image.
struct PixelRect {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    int width() const { return x1 - x0; }
    int height() const { return y1 - y0; }
    bool empty() const { return x1 <= x0 || y1 <= y0; }
    bool operator==(const PixelRect&) const = default;
};

struct IntegratorOptions {
    IntegratorKind integrator = IntegratorKind::path;
    int spp = 16;
    uint64_t seed = 1;
    SamplerKind sampler = SamplerKind::sobol;
    FilterKind filter = FilterKind::box;
    float filter_radius = 0.5f;  ///< pixels
    int max_depth = 5;           ///< bounces after the camera ray (1 = direct light only)
    int roulette_depth = 3;      ///< the path tracer's first bounce that may end by Russian roulette
    /// How the coherent batches (camera and light rays) are traced: packet
    /// runs the structure's packet kernel where it has one. Glossy and
    /// bounce rays are always traced as single rays.
    TraceMode coherent_mode = TraceMode::packet;
    /// When > 0, the rays of each kind of the first sample pass are kept, up to this many per kind.
    size_t keep_rays = 0;
    /// When not empty, only these pixels are rendered, into an image of the
    /// rectangle's size. Every pixel's value depends only on the pixel, the
    /// seed and the options, so the tiles of an image rendered apart and
    /// joined are the image rendered whole, bit for bit. Must lie within the camera's film.
    PixelRect region{};
    /// Called after each sample pass with the passes done and their count.
    std::function<void(int, int)> on_pass{};
};

struct RayKindStats {
    uint64_t rays = 0;
    double trace_seconds = 0;
};

/// Rays kept for a dump, with their times (all 0 for a static scene).
struct KeptRays {
    std::vector<Ray> rays;
    std::vector<float> times;
};

struct IntegratorResult {
    FloatImage image;  ///< the film (or its region): the average of each pixel's samples
    std::array<RayKindStats, kRayKinds> kinds{};
    std::array<KeptRays, kRayKinds> kept{};  ///< see IntegratorOptions::keep_rays
    uint64_t dropped = 0;                    ///< samples dropped for a non-finite radiance
};

/// Renders the world's camera view through `accel` (built over world.scene).
/// Throws std::invalid_argument for bad options or camera, or a region outside the film.
IntegratorResult render_world(const World& world, const Accel& accel, const IntegratorOptions& options);

/// A world made ready to render many times — the tiles and frames of a
/// distributed render — without preparing its lights for every call.
/// Holds references to the world and the structure.
class WorldRenderer {
public:
    WorldRenderer(const World& world, const Accel& accel);
    ~WorldRenderer();
    WorldRenderer(const WorldRenderer&) = delete;
    WorldRenderer& operator=(const WorldRenderer&) = delete;
    /// Renders through `camera` (world.camera, or an animation frame's with its own shutter).
    IntegratorResult render(const Camera& camera, const IntegratorOptions& options) const;

    struct Prepared;

private:
    const World& world_;
    const Accel& accel_;
    std::unique_ptr<Prepared> prepared_;
};

/// Writes DIR/camera.rays, light.rays, glossy.rays and bounce.rays from the
/// kept rays (version 2 files when any time is not 0); InputError naming a
/// path that cannot be written.
void write_kept_rays(const std::string& dir, const IntegratorResult& result);

}  // namespace raysift
