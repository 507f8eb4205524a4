// The coverage renderer: supersampling against bundle tracing, with a
// shading whose only error is coverage or light visibility; see
// coverage_render.h.
#include "bundle/coverage_render.h"

#include <cmath>
#include <numbers>

#include "bundle/beam/beam_tracer.h"
#include "bundle/cone/cone.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/render/camera.h"
#include "raysift/render/sampler.h"
#include "raysift/render/workloads.h"

namespace raysift::bundle {

namespace {

bool names_tracer(const std::string& method) {
    return method != "rays" && method != "none";
}

/// The flat eye-light colour of every triangle (see coverage_render.h).
std::vector<Vec3> flat_colours(const World& world) {
    const Scene& scene = world.scene;
    std::vector<Vec3> colours(scene.size());
    for (size_t i = 0; i < scene.size(); ++i) {
        const Triangle tri = scene.triangle(i);
        const Vec3 n = tri.normal(), to_eye = world.camera.view.eye - tri.centroid();
        const float ln = length(n), le = length(to_eye);
        const float cosine = ln > 0 && le > 0 ? std::fabs(dot(n, to_eye)) / (ln * le) : 0.0f;
        colours[i] = world.material(uint32_t(i)).diffuse * cosine;
    }
    return colours;
}

/// The part of the convex polygon above the plane through x with normal n.
std::vector<Vec3> above(const std::vector<Vec3>& polygon, const Vec3& x, const Vec3& n) {
    std::vector<Vec3> out;
    for (size_t i = 0, j = polygon.size() - 1; i < polygon.size(); j = i++) {
        const float dj = dot(polygon[j] - x, n), di = dot(polygon[i] - x, n);
        if ((dj > 0) != (di > 0)) out.push_back(polygon[j] + (polygon[i] - polygon[j]) * (dj / (dj - di)));
        if (di > 0) out.push_back(polygon[i]);
    }
    return out;
}

/// The irradiance at x (unit normal n) from a uniform polygonal emitter of
/// radiance 1, unoccluded: Lambert's formula over the part above x's plane.
float unoccluded_irradiance(const std::vector<Vec3>& polygon, const Vec3& x, const Vec3& n) {
    const std::vector<Vec3> seen = above(polygon, x, n);
    if (seen.size() < 3) return 0.0f;
    double sum = 0;
    for (size_t i = 0, j = seen.size() - 1; i < seen.size(); j = i++) {
        const Vec3 a = normalize(seen[j] - x), b = normalize(seen[i] - x);
        const Vec3 c = cross(a, b);
        const float lc = length(c);
        if (!(lc > 0)) continue;
        const double angle = std::atan2(double(lc), double(dot(a, b)));
        sum += angle * dot(n, c) / lc;
    }
    return float(0.5 * std::fabs(sum));
}

/// A uniform point of the convex polygon for u in [0, 1)^2: the fan's
/// triangles chosen by area along u.x, then a uniform point of the triangle.
Vec3 point_on(const std::vector<Vec3>& polygon, const std::vector<float>& fan_cdf, Sample2 u) {
    size_t k = 0;
    while (k + 1 < fan_cdf.size() && u.x >= fan_cdf[k]) ++k;
    const float lo = k ? fan_cdf[k - 1] : 0.0f;
    const float w = fan_cdf[k] > lo ? (u.x - lo) / (fan_cdf[k] - lo) : 0.0f;
    const float su = std::sqrt(std::clamp(w, 0.0f, 1.0f));
    const Vec3 a = polygon[0], b = polygon[k + 1], c = polygon[k + 2];
    return a * (1.0f - su) + b * (su * (1.0f - u.y)) + c * (su * u.y);
}

std::vector<float> fan_cdf(const std::vector<Vec3>& polygon) {
    std::vector<float> cdf;
    float total = 0;
    for (size_t k = 1; k + 1 < polygon.size(); ++k) {
        total += length(cross(polygon[k] - polygon[0], polygon[k + 1] - polygon[0]));
        cdf.push_back(total);
    }
    for (float& c : cdf) c /= total;
    return cdf;
}

/// Whether two emitters merge into one convex quad: coplanar, facing the
/// same way, sharing an edge. The quad goes to `quad`.
bool merge_quad(const Triangle& s, const Triangle& t, std::vector<Vec3>& quad) {
    const std::array<Vec3, 3> a{s.v0, s.v1, s.v2}, b{t.v0, t.v1, t.v2};
    const Vec3 na = normalize(s.normal()), nb = normalize(t.normal());
    if (dot(na, nb) < 1.0f - 1e-5f) return false;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            // edge a[i] -> a[i+1] of s is edge b[j+1] -> b[j] of t (opposite winding)
            if (a[i] == b[(j + 1) % 3] && a[(i + 1) % 3] == b[j]) {
                quad = {a[i], b[(j + 2) % 3], a[(i + 1) % 3], a[(i + 2) % 3]};
                for (size_t k = 0; k < 4; ++k) {  // convex: every turn the same way as the normal
                    const Vec3 e0 = quad[(k + 1) % 4] - quad[k], e1 = quad[(k + 2) % 4] - quad[(k + 1) % 4];
                    if (dot(cross(e0, e1), na) <= 0) return false;
                }
                return true;
            }
    return false;
}

/// The per-render constants of the shading.
struct Shading {
    const World& world;
    const Accel& accel;
    const BundleTracer* tracer;
    const CoverageOptions& options;
    std::vector<Vec3> flat;
    std::vector<AreaLight> lights;
    std::vector<std::vector<float>> light_cdfs;
    float offset;
    bool shadows;
    Sampler light_sampler;

    Shading(const World& w, const Accel& a, const BundleTracer* t, const CoverageOptions& o)
        : world(w),
          accel(a),
          tracer(t),
          options(o),
          flat(flat_colours(w)),
          offset(ray_offset(w.scene)),
          shadows(o.shadows != "none"),
          light_sampler(SamplerKind::stratified, o.seed ^ 0x5eed, o.shadow_rays) {
        if (shadows) lights = area_lights(w);
        if (shadows && lights.empty())
            throw InputError("--shadows: the world has no polygonal area light (emissive triangles; see --area-light)");
        for (const AreaLight& l : lights) light_cdfs.push_back(fan_cdf(l.polygon));
    }

    /// The visible fraction of light `l` from x, by the chosen method; `key` seeds its shadow rays.
    float visibility(size_t l, const Vec3& x, uint64_t key, std::vector<Ray>& rays, std::vector<Hit>& hits) const {
        const std::vector<Vec3>& polygon = lights[l].polygon;
        if (options.shadows != "rays") return tracer->light_visibility(x, polygon);
        const auto n = size_t(options.shadow_rays);
        rays.resize(n);
        hits.resize(n);
        for (uint32_t i = 0; i < n; ++i) {
            const Vec3 y = point_on(polygon, light_cdfs[l], light_sampler.get_2d(key, i, uint32_t(2 * l)));
            rays[i] = {x, float(beam::BeamTracer::kShadowMargin), y - x, float(1.0 - beam::BeamTracer::kShadowMargin)};
        }
        accel.occluded(rays, hits);
        size_t open = 0;
        for (const Hit& h : hits) open += h.is_hit() ? 0 : 1;
        return float(open) / float(n);
    }

    /// The colour of triangle prim at point p seen from the eye.
    Vec3 shade(uint32_t prim, const Vec3& p, uint64_t key, std::vector<Ray>& rays, std::vector<Hit>& hits) const {
        if (!shadows) return flat[prim];
        const Material& m = world.material(prim);
        if (m.emits()) return m.emission;
        const Triangle tri = world.scene.triangle(prim);
        Vec3 n = normalize(tri.normal());
        if (dot(n, world.camera.view.eye - p) < 0) n = -n;
        const Vec3 x = p + n * offset;
        Vec3 colour = flat[prim] * 0.05f;  // a little flat light where no area light reaches
        for (size_t l = 0; l < lights.size(); ++l) {
            const float e = unoccluded_irradiance(lights[l].polygon, x, n);
            if (!(e > 0)) continue;
            colour += m.diffuse * lights[l].radiance *
                      (e * std::numbers::inv_pi_v<float>)*visibility(l, x, key * 31 + l, rays, hits);
        }
        return colour;
    }
};

/// Pixel (px, py) by supersampling: stratified film samples, box filter.
Vec3 supersampled_pixel(const Shading& s, const LensCamera& camera, const Sampler& film, int px, int py, uint64_t key,
                        std::vector<Ray>& rays, std::vector<Hit>& hits, std::vector<Ray>& shadow_rays,
                        std::vector<Hit>& shadow_hits) {
    const auto n = size_t(s.options.samples);
    rays.resize(n);
    hits.resize(n);
    for (uint32_t i = 0; i < n; ++i) {
        const Sample2 u = film.get_2d(key, i, 0);
        rays[i] = camera.ray(float(px) + u.x, float(py) + u.y, 0.5f, 0.5f);
    }
    s.accel.intersect(rays, hits);
    Vec3 sum{};
    for (uint32_t i = 0; i < n; ++i)
        sum += hits[i].is_hit() ? s.shade(hits[i].prim, rays[i].at(hits[i].t), key * 1024 + i, shadow_rays, shadow_hits)
                                : s.world.environment;
    return sum * (1.0f / float(n));
}

/// Pixel (px, py) from its exact fragments.
Vec3 bundle_pixel(const Shading& s, const LensCamera& camera, const Vec3& forward, int px, int py, uint64_t key,
                  std::vector<Fragment>& fragments, std::vector<Ray>& shadow_rays, std::vector<Hit>& shadow_hits) {
    PixelBeam beam;
    beam.apex = s.world.camera.view.eye;
    const float xs[4] = {0, 1, 1, 0}, ys[4] = {0, 0, 1, 1};
    for (int c = 0; c < 4; ++c) {
        const Vec3 d = camera.ray(float(px) + xs[c], float(py) + ys[c], 0.5f, 0.5f).dir;
        beam.corners[c] = d * (1.0f / dot(d, forward));  // on the film, at depth 1 along the view axis
    }
    s.tracer->pixel_coverage(beam, fragments);
    Vec3 sum{};
    float covered = 0;
    for (size_t i = 0; i < fragments.size(); ++i) {
        const Fragment& f = fragments[i];
        sum += s.shade(f.prim, f.point, key * 1024 + i, shadow_rays, shadow_hits) * f.coverage;
        covered += f.coverage;
    }
    return sum + s.world.environment * std::max(0.0f, 1.0f - covered);
}

void check_method(const std::string& method, const std::string& flag, bool allow_none) {
    if (method == "rays" || (allow_none && method == "none")) return;
    for (const auto& name : bundle_tracer_names())
        if (method == name) return;
    std::string expected = allow_none ? "none, rays" : "rays";
    for (const auto& name : bundle_tracer_names()) expected += ", " + name;
    throw InputError(flag + ": unknown method '" + method + "' (expected " + expected + ")");
}

void check_count(int n, const std::string& flag) {
    if (n < 1 || n > CoverageOptions::kMaxSamples)
        throw InputError(flag + ": " + std::to_string(n) + " is out of range (1 to " +
                         std::to_string(CoverageOptions::kMaxSamples) + ")");
}

}  // namespace

std::vector<std::string> bundle_tracer_names() {
    return {"beam", "cone"};
}

std::unique_ptr<BundleTracer> make_bundle_tracer(const std::string& name, const Scene& scene, const std::string& flag) {
    if (name == "beam") return std::make_unique<beam::BeamTracer>(scene);
    if (name == "cone") return std::make_unique<ConeTracer>(scene);
    check_method(name, flag, false);
    throw InputError(flag + ": '" + name + "' is not a bundle tracer");
}

void check_coverage_options(const CoverageOptions& options) {
    check_method(options.visibility, "--visibility", false);
    check_method(options.shadows, "--shadows", true);
    check_count(options.samples, "--spp");
    check_count(options.shadow_rays, "--shadow-rays");
}

std::vector<AreaLight> area_lights(const World& world) {
    std::vector<uint32_t> emitters;
    for (uint32_t prim : world.emitters()) {
        const Triangle t = world.scene.triangle(prim);
        if (length(t.normal()) > 0) emitters.push_back(prim);
    }
    std::vector<AreaLight> lights;
    std::vector<bool> used(emitters.size(), false);
    for (size_t i = 0; i < emitters.size(); ++i) {
        if (used[i]) continue;
        const Triangle s = world.scene.triangle(emitters[i]);
        const Vec3 radiance = world.material(emitters[i]).emission;
        AreaLight light{{s.v0, s.v1, s.v2}, radiance};
        for (size_t j = i + 1; j < emitters.size(); ++j) {
            std::vector<Vec3> quad;
            if (!used[j] && world.material(emitters[j]).emission == radiance &&
                merge_quad(s, world.scene.triangle(emitters[j]), quad)) {
                light.polygon = quad;
                used[j] = true;
                break;
            }
        }
        lights.push_back(light);
    }
    return lights;
}

FloatImage render_coverage(const World& world, const Accel& accel, const BundleTracer* tracer,
                           const CoverageOptions& options, CoverageStats* stats) {
    check_coverage_options(options);
    if ((names_tracer(options.visibility) || names_tracer(options.shadows)) && !tracer)
        throw InputError("coverage render: the methods name a bundle tracer but none was given");
    const Shading shading(world, accel, tracer, options);
    const LensCamera camera(world.camera);
    const Vec3 forward = normalize(world.camera.view.look_at - world.camera.view.eye);
    const Sampler film(SamplerKind::stratified, options.seed, options.samples);
    const int width = world.camera.width, height = world.camera.height;
    FloatImage image(width, height);
    const bool beams = names_tracer(options.visibility);
    std::vector<uint64_t> row_fragments(size_t(height), 0);
    parallel_for(size_t(height), 1, [&](size_t begin, size_t end) {
        std::vector<Ray> rays, shadow_rays;
        std::vector<Hit> hits, shadow_hits;
        std::vector<Fragment> fragments;
        for (size_t y = begin; y < end; ++y)
            for (int x = 0; x < width; ++x) {
                const uint64_t key = uint64_t(y) * uint64_t(width) + uint64_t(x);
                image.at(x, int(y)) =
                    beams ? bundle_pixel(shading, camera, forward, x, int(y), key, fragments, shadow_rays, shadow_hits)
                          : supersampled_pixel(shading, camera, film, x, int(y), key, rays, hits, shadow_rays,
                                               shadow_hits);
                row_fragments[y] += beams ? fragments.size() : 0;
            }
    });
    if (stats) {
        uint64_t total = 0;
        for (uint64_t n : row_fragments) total += n;
        stats->fragments_per_pixel = double(total) / double(size_t(width) * size_t(height));
    }
    return image;
}

double rmse(const FloatImage& a, const FloatImage& b) {
    if (a.width != b.width || a.height != b.height)
        throw InputError("rmse: the images differ in size (" + std::to_string(a.width) + "x" +
                         std::to_string(a.height) + " and " + std::to_string(b.width) + "x" + std::to_string(b.height) +
                         ")");
    double sum = 0;
    for (size_t i = 0; i < a.pixels.size(); ++i) {
        const Vec3 d = a.pixels[i] - b.pixels[i];
        sum += double(d.x) * d.x + double(d.y) * d.y + double(d.z) * d.z;
    }
    return a.pixels.empty() ? 0.0 : std::sqrt(sum / (3.0 * double(a.pixels.size())));
}

}  // namespace raysift::bundle
