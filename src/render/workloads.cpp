// The primary, shadow and diffuse workloads (docs/workloads.md). Random
// numbers come from a counter-based hash of (seed, pixel), in the spirit of
// Salmon et al., "Parallel Random Numbers: As Easy as 1, 2, 3" (SC 2011), so
// every ray depends on its pixel alone and never on the thread that made it.
// The diffuse frame is the branchless orthonormal basis of Duff et al.,
// "Building an Orthonormal Basis, Revisited", JCGT 6(1), 2017.
#include "raysift/render/workloads.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>

#include "raysift/core/parallel.h"

namespace raysift {
namespace {

/// Where the light sits along the up axis, in half-extents of the bounds above
/// their centre (1 = the top face): inside, near the top, when the camera is
/// inside the scene (the Sponza atria); one half-extent over the top face
/// when the camera looks at a model from outside, since a light inside a
/// closed model (the teapot, the Armadillo) would leave every point in shadow.
constexpr float kLightHeightInside = 0.9f;
constexpr float kLightHeightOutside = 2.0f;
/// Shadow rays stop this far (in units of the light distance) short of the light.
constexpr float kShadowEnd = 1.0f - 1e-4f;

/// The splitmix64 finaliser (Steele, Lea and Flood, "Fast Splittable
/// Pseudorandom Number Generators", OOPSLA 2014): a bijective 64-bit mix.
uint64_t mix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

/// Two uniform numbers in [0, 1) for one pixel, 24 bits each.
std::pair<float, float> uniform2(uint64_t seed, uint64_t pixel) {
    const uint64_t h = mix64(mix64(seed) ^ pixel);
    constexpr float kUnit = 1.0f / float(1u << 24);
    return {float(h >> 40) * kUnit, float((h >> 8) & 0xFFFFFFu) * kUnit};
}

/// A primary hit made ready for secondary rays: the offset origin and the
/// unit geometric normal facing the incoming ray.
struct SurfacePoint {
    Vec3 origin;
    Vec3 normal;
};

SurfacePoint surface_point(const Scene& scene, const Ray& ray, const Hit& hit, float offset) {
    const Triangle tri = scene.triangle(hit.prim);
    // The point from the barycentrics lies on the triangle's plane to float
    // precision, where org + t * dir drifts with t.
    const Vec3 p = tri.v0 * (1.0f - hit.u - hit.v) + tri.v1 * hit.u + tri.v2 * hit.v;
    const Vec3 n = tri.normal();
    Vec3 facing = length(n) > 0.0f ? normalize(n) : -normalize(ray.dir);
    if (dot(facing, ray.dir) > 0.0f) facing = -facing;
    return {p + facing * offset, facing};
}

Ray shadow_ray(const SurfacePoint& s, const Vec3& light) {
    return {s.origin, 0.0f, light - s.origin, kShadowEnd};
}

Ray diffuse_ray(const SurfacePoint& s, uint64_t seed, uint64_t pixel) {
    const Vec3& n = s.normal;
    const float sign = std::copysign(1.0f, n.z);
    const float a = -1.0f / (sign + n.z);
    const float b = n.x * n.y * a;
    const Vec3 t{1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x};
    const Vec3 bt{b, sign + n.y * n.y * a, -n.y};
    // Cosine-weighted (Malley's method): a uniform point on the unit disc lifted to the hemisphere.
    const auto [r1, r2] = uniform2(seed, pixel);
    const float r = std::sqrt(r1);
    const float phi = 2.0f * std::numbers::pi_v<float> * r2;
    const float z = std::sqrt(std::max(0.0f, 1.0f - r1));  // > 0: r1 < 1 always
    const Vec3 dir = normalize(t * (r * std::cos(phi)) + bt * (r * std::sin(phi)) + n * z);
    return {s.origin, 0.0f, dir, std::numeric_limits<float>::infinity()};
}

}  // namespace

Vec3 default_light(const Scene& scene, const View& view) {
    const BBox b = scene.bounds();
    if (b.is_empty()) return view.look_at;
    const Vec3 up = length(view.up) > 0.0f ? normalize(view.up) : Vec3{0, 1, 0};
    // Half the extent of the box along up: the support of the box in that direction.
    const float half = 0.5f * dot(abs(up), b.diagonal());
    const float height = b.contains(view.eye) ? kLightHeightInside : kLightHeightOutside;
    return b.center() + up * (height * half);
}

float ray_offset(const Scene& scene) {
    const BBox b = scene.bounds();
    if (b.is_empty()) return 0.0f;
    const Vec3 d = b.diagonal();
    return 1e-4f * std::max({d.x, d.y, d.z});
}

Workloads make_workloads(const Scene& scene, const Accel& tracer, const Camera& camera, uint64_t seed,
                         RayOrder order) {
    Workloads w;
    w.primary = primary_rays(camera, order);
    const std::vector<uint32_t> pixel = ray_order_pixels(camera, order);
    std::vector<Hit> hits(w.primary.size());
    tracer.intersect(w.primary, hits);

    // Missed primary rays make no secondary rays: slot[i] is the index of
    // pixel i's shadow and diffuse rays among the hits, in pixel order.
    std::vector<size_t> slot(hits.size());
    size_t count = 0;
    for (size_t i = 0; i < hits.size(); ++i) {
        slot[i] = count;
        if (hits[i].is_hit()) {
            if (hits[i].prim >= scene.size())
                throw std::runtime_error("make_workloads: the tracer returned primitive " +
                                         std::to_string(hits[i].prim) + " of a scene with " +
                                         std::to_string(scene.size()));
            ++count;
        }
    }
    w.shadow.resize(count);
    w.diffuse.resize(count);

    const Vec3 light = default_light(scene, camera.view);
    const float offset = ray_offset(scene);
    parallel_for(hits.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            if (!hits[i].is_hit()) continue;
            const SurfacePoint s = surface_point(scene, w.primary[i], hits[i], offset);
            w.shadow[slot[i]] = shadow_ray(s, light);
            w.diffuse[slot[i]] = diffuse_ray(s, seed, pixel[i]);
        }
    });
    return w;
}

}  // namespace raysift
