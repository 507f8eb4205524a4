// The wavefront Whitted, distribution and path integrators of
// render/integrator.h (Whitted 1980; Cook, Porter and Carpenter 1984;
// Veach and Guibas 1995; pbrt-v4 ch. 13), with the normalised modified
// Phong lobe of Lafortune and Willems ("Using the Modified Phong
// Reflectance Model for Physically Based Rendering", 1994). Shading normals
// as pbrt-v4 (sec. 3.10.1, 10.1): the BSDFs see the interpolated normal
// turned to the geometric normal's side, while the geometric normal decides
// the side a ray arrives at, where secondary rays start and whether they
// may leave (none goes below the geometric surface it leaves from).
#include "raysift/render/integrator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/ray_files.h"
#include "raysift/render/camera.h"
#include "raysift/render/workloads.h"

namespace raysift {

namespace {

constexpr float kPi = std::numbers::pi_v<float>;
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr size_t kGrain = 256;  // paths per parallel chunk
constexpr int kTile = 8;        // paths are ordered in kTile x kTile pixel tiles, for coherent batches

float luminance(const Vec3& c) {
    return 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z;
}
float max_component(const Vec3& c) {
    return std::max(c.x, std::max(c.y, c.z));
}
bool is_black(const Vec3& c) {
    return c.x <= 0 && c.y <= 0 && c.z <= 0;
}
float power_heuristic(float pdf_a, float pdf_b) {
    const float a = pdf_a * pdf_a, b = pdf_b * pdf_b;
    return a + b > 0 ? a / (a + b) : 0.0f;
}

/// Two unit vectors completing n to an orthonormal basis (Duff et al., JCGT 2017).
void basis(const Vec3& n, Vec3& t, Vec3& b) {
    const float sign = std::copysign(1.0f, n.z);
    const float a = -1.0f / (sign + n.z), c = n.x * n.y * a;
    t = {1.0f + sign * n.x * n.x * a, sign * c, -sign * n.x};
    b = {c, sign + n.y * n.y * a, -n.y};
}

/// A direction at angle acos(cos_theta) from axis, at azimuth 2 pi u.
Vec3 around(const Vec3& axis, float cos_theta, float u) {
    Vec3 t, b;
    basis(axis, t, b);
    const float sin_theta = std::sqrt(std::max(0.0f, 1.0f - cos_theta * cos_theta));
    const float phi = 2.0f * kPi * u;
    return t * (sin_theta * std::cos(phi)) + b * (sin_theta * std::sin(phi)) + axis * cos_theta;
}

Vec3 reflect(const Vec3& wo, const Vec3& n) {
    return n * (2.0f * dot(n, wo)) - wo;
}

/// Unpolarised Fresnel reflectance of a dielectric for the cosine of
/// incidence and eta = eta_incident / eta_transmitted; 1 for total internal reflection.
float fresnel_dielectric(float cos_i, float eta, float& cos_t) {
    const float sin2_t = eta * eta * std::max(0.0f, 1.0f - cos_i * cos_i);
    if (sin2_t >= 1.0f) return 1.0f;
    cos_t = std::sqrt(1.0f - sin2_t);
    const float rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    const float rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return 0.5f * (rs * rs + rp * rp);
}

/// What a hit needs for shading, from the hit's prim, t, u, v and the ray's time only.
struct Surface {
    Vec3 p;        ///< the hit point, from the barycentrics
    Vec3 ng;       ///< the unit geometric normal (front side)
    Vec3 n;        ///< ng turned to face the incoming ray
    Vec3 ns;       ///< the shading normal on n's side (n where the triangle has none)
    bool front;    ///< whether the ray arrived at the front face
    float area;    ///< of the triangle at the ray's time
    Vec3 kd, ks;   ///< the diffuse and glossy albedos, kd + ks <= 1 per channel
    float exponent;
    Vec3 mirror, transmission, emission;
    float ior;
};

/// The hit's surface; `cone_width` is the ray cone's width at the hit, used
/// for texture lookups when the world filters textures by cones.
Surface surface_at(const World& world, const Ray& ray, const Hit& hit, float time, float cone_width) {
    const Triangle tri = world.scene.triangle_at(hit.prim, time);
    const Vec3 cross_n = cross(tri.v1 - tri.v0, tri.v2 - tri.v0);
    const float len = length(cross_n);
    Surface s;
    const float w = 1.0f - hit.u - hit.v;
    s.p = tri.v0 * w + tri.v1 * hit.u + tri.v2 * hit.v;
    s.ng = len > 0 ? cross_n * (1.0f / len) : Vec3{0, 0, 1};
    s.front = dot(s.ng, ray.dir) < 0;
    s.n = s.front ? s.ng : -s.ng;
    s.ns = s.n;
    if (world.has_normals(hit.prim)) {
        const Vec3 ns = world.shading_normal(hit.prim, hit.u, hit.v, time);
        s.ns = dot(ns, s.n) < 0 ? -ns : ns;
    }
    s.area = 0.5f * len;
    const Material& m = world.material(hit.prim);
    s.kd = m.diffuse;
    if (m.diffuse_texture >= 0 && size_t(m.diffuse_texture) < world.textures.size() && !world.uvs.empty()) {
        const auto& uv = world.uvs[hit.prim];
        const Texture& tex = world.textures[size_t(m.diffuse_texture)];
        const float tu = uv[0][0] * w + uv[1][0] * hit.u + uv[2][0] * hit.v;
        const float tv = uv[0][1] * w + uv[1][1] * hit.u + uv[2][1] * hit.v;
        if (world.texture_filter == TextureFilter::cones) {
            const float cos_theta = std::fabs(dot(s.ng, ray.dir)) / length(ray.dir);
            s.kd = s.kd * tex.lookup(tu, tv, ray_cone_lod(tex, uv, tri, cone_width, cos_theta));
        } else {
            s.kd = s.kd * tex.lookup(tu, tv);
        }
    }
    if (!world.vertex_colours.empty()) {
        const auto& idx = world.scene.indices[hit.prim];
        s.kd = s.kd * (world.vertex_colours[idx[0]] * w + world.vertex_colours[idx[1]] * hit.u +
                       world.vertex_colours[idx[2]] * hit.v);
    }
    s.ks = m.specular;
    const float sum = max_component(s.kd + s.ks);
    if (sum > 1.0f) {  // energy conservation of the two lobes together
        s.kd = s.kd * (1.0f / sum);
        s.ks = s.ks * (1.0f / sum);
    }
    s.exponent = std::max(0.0f, m.exponent);
    s.mirror = m.mirror;
    s.transmission = m.transmission;
    s.ior = m.ior > 0 ? m.ior : 1.0f;
    s.emission = s.front ? m.emission : Vec3{0, 0, 0};
    return s;
}

/// The four lobes' selection probabilities, by albedo luminance.
struct Lobes {
    float diffuse = 0, glossy = 0, mirror = 0, glass = 0;

    Lobes(const Surface& s, bool delta_only) {
        if (!delta_only) {
            diffuse = luminance(s.kd);
            glossy = luminance(s.ks);
        }
        mirror = luminance(s.mirror);
        glass = luminance(s.transmission);
        const float total = diffuse + glossy + mirror + glass;
        if (total <= 0) return;
        diffuse /= total;
        glossy /= total;
        mirror /= total;
        glass /= total;
    }
    bool smooth() const { return diffuse + glossy > 0; }
};

/// The diffuse + glossy BSDF (reflection only) for outgoing wo and incident
/// wi, in the shading normal's frame; 0 where wi is below the shading
/// hemisphere or below the geometric surface (no light leaks through it).
Vec3 bsdf_f(const Surface& s, const Vec3& wo, const Vec3& wi) {
    if (dot(s.n, wi) <= 0 || dot(s.ns, wi) <= 0) return {0, 0, 0};
    Vec3 f = s.kd * (1.0f / kPi);
    if (!is_black(s.ks)) {
        const float c = dot(reflect(wo, s.ns), wi);
        if (c > 0) f += s.ks * ((s.exponent + 2.0f) / (2.0f * kPi) * std::pow(c, s.exponent));
    }
    return f;
}

/// The solid-angle density of sampling wi from the smooth lobes (the mixture of lobes.diffuse and lobes.glossy).
float bsdf_pdf(const Surface& s, const Lobes& lobes, const Vec3& wo, const Vec3& wi) {
    const float cos_n = dot(s.ns, wi);
    if (cos_n <= 0) return 0;
    float pdf = lobes.diffuse * cos_n / kPi;
    if (lobes.glossy > 0) {
        const float c = dot(reflect(wo, s.ns), wi);
        if (c > 0) pdf += lobes.glossy * (s.exponent + 1.0f) / (2.0f * kPi) * std::pow(c, s.exponent);
    }
    return pdf;
}

/// A dielectric interface: the Fresnel reflectance and both directions.
struct Dielectric {
    float fr = 1;  ///< 1 for total internal reflection (refracted then unset)
    Vec3 reflected{0, 0, 1}, refracted{0, 0, -1};
};

/// Glass at s for outgoing wo, about the shading normal; about the
/// geometric normal where the shading normal would reflect below the
/// surface or refract above it (a ray to the wrong side of the triangle).
/// The side the ray arrived at (s.front) picks the relative index.
Dielectric dielectric(const Surface& s, const Vec3& wo) {
    const float eta = s.front ? 1.0f / s.ior : s.ior;
    Dielectric d;
    auto about = [&](const Vec3& n) {
        const float cos_i = dot(n, wo);
        if (!(cos_i > 0)) return false;
        float cos_t = 0;
        d.fr = fresnel_dielectric(cos_i, eta, cos_t);
        d.reflected = reflect(wo, n);
        if (dot(d.reflected, s.n) <= 0) return false;
        if (d.fr >= 1) return true;
        d.refracted = normalize(-wo * eta + n * (eta * cos_i - cos_t));
        return dot(d.refracted, s.n) < 0;
    };
    if (!about(s.ns)) about(s.n);
    return d;
}

/// The probability of following the reflection of a dielectric of
/// reflectance fr when only one of its two rays is followed: fr clamped to
/// [1/4, 3/4] (0 and 1 kept), so that neither branch is sampled rarely
/// with a large weight (the weights are fr / q and (1 - fr) / (1 - q)).
float reflect_probability(float fr) {
    if (fr <= 0 || fr >= 1) return fr <= 0 ? 0.0f : 1.0f;
    return std::clamp(fr, 0.25f, 0.75f);
}

/// Whitted's integrator follows both rays of glass while the weaker one
/// still carries at least this much of the camera ray's throughput, and one
/// chosen at random (reflect_probability) below it (Hall and Greenberg's
/// adaptive tree depth, 1983).
constexpr float kSplitThreshold = 0.01f;

/// The lights as one set, each chosen with probability proportional to its power.
class LightSet {
public:
    explicit LightSet(const World& world) : world_(world) {
        const BBox b = world.scene.bounds();
        const float radius = b.is_empty() ? 1.0f : 0.5f * length(b.diagonal());
        std::vector<float> weight;
        for (const Light& l : world.lights) {
            const float lum = std::max(0.0f, luminance(l.intensity));
            switch (l.kind) {
                case Light::Kind::point: weight.push_back(4 * kPi * lum); break;
                case Light::Kind::spot: weight.push_back(2 * kPi * (1 - 0.5f * (l.cos_inner + l.cos_outer)) * lum); break;
                case Light::Kind::directional: weight.push_back(kPi * radius * radius * lum); break;
            }
        }
        emitters_ = world.emitters();
        for (uint32_t prim : emitters_)
            weight.push_back(kPi * 0.5f * length(world.scene.triangle(prim).normal()) * luminance(world.material(prim).emission));
        double total = 0;
        for (float w : weight) total += std::max(0.0f, w);
        cdf_.assign(1, 0.0f);
        pmf_.clear();
        double run = 0;
        for (float w : weight) {
            const float p = total > 0 ? float(std::max(0.0f, w) / total) : 0.0f;
            pmf_.push_back(p);
            run += p;
            cdf_.push_back(float(run));
        }
        prim_pmf_.assign(world.scene.size(), 0.0f);
        for (size_t k = 0; k < emitters_.size(); ++k) prim_pmf_[emitters_[k]] = pmf_[world.lights.size() + k];
    }

    bool empty() const { return pmf_.empty() || cdf_.back() <= 0; }
    /// The probability that the emitter triangle prim is chosen.
    float prim_pmf(uint32_t prim) const { return prim_pmf_[prim]; }

    struct Sample {
        Vec3 wi;
        float distance;  ///< to the light point (inf for a directional light)
        Vec3 radiance;   ///< arriving at p along wi, unoccluded
        float pdf;       ///< solid-angle density (with the choice), or the choice's probability for a delta light
        bool delta;
    };

    /// A light sample for point p at `time`; pdf 0 when it cannot contribute.
    Sample sample(const Vec3& p, float time, float u_select, Sample2 u) const {
        size_t k = size_t(std::upper_bound(cdf_.begin() + 1, cdf_.end(), u_select) - cdf_.begin() - 1);
        k = std::min(k, pmf_.size() - 1);
        while (pmf_[k] <= 0 && k > 0) --k;  // past the end of the CDF (rounding): the last light with power
        const float pick = pmf_[k];
        Sample s{{0, 0, 1}, kInf, {0, 0, 0}, 0.0f, true};
        if (pick <= 0) return s;
        if (k < world_.lights.size()) return sample_delta(world_.lights[k], p, pick);
        const Triangle tri = world_.scene.triangle_at(emitters_[k - world_.lights.size()], time);
        const float su = std::sqrt(u.x), b0 = 1.0f - su, b1 = u.y * su;
        const Vec3 q = tri.v0 * b0 + tri.v1 * b1 + tri.v2 * (1.0f - b0 - b1);
        const Vec3 cn = cross(tri.v1 - tri.v0, tri.v2 - tri.v0);
        const float area = 0.5f * length(cn);
        const Vec3 d = q - p;
        const float dist = length(d);
        if (!(area > 0) || !(dist > 0)) return s;
        s.wi = d * (1.0f / dist);
        s.distance = dist;
        s.delta = false;
        const float cos_l = -dot(cn, s.wi) / (2.0f * area);
        if (cos_l <= 0) return s;  // its back: emits nothing this way
        s.radiance = world_.material(emitters_[k - world_.lights.size()]).emission;
        s.pdf = pick * dist * dist / (cos_l * area);
        return s;
    }

private:
    static Sample sample_delta(const Light& l, const Vec3& p, float pick) {
        Sample s{{0, 0, 1}, kInf, {0, 0, 0}, pick, true};
        if (l.kind == Light::Kind::directional) {
            s.wi = -normalize(l.direction);
            s.radiance = l.intensity;
            return s;
        }
        const Vec3 d = l.position - p;
        const float dist = length(d);
        if (!(dist > 0)) return {{0, 0, 1}, kInf, {0, 0, 0}, 0.0f, true};
        s.wi = d * (1.0f / dist);
        s.distance = dist;
        s.radiance = l.intensity * (1.0f / (dist * dist));
        if (l.kind == Light::Kind::spot) {
            const float c = dot(-s.wi, normalize(l.direction));
            const float span = l.cos_inner - l.cos_outer;
            float f = span > 0 ? std::clamp((c - l.cos_outer) / span, 0.0f, 1.0f) : (c >= l.cos_inner ? 1.0f : 0.0f);
            f = f * f * (3.0f - 2.0f * f);  // smoothstep from the outer to the inner cone
            s.radiance = s.radiance * f;
        }
        return s;
    }

    const World& world_;
    std::vector<uint32_t> emitters_;
    std::vector<float> cdf_, pmf_, prim_pmf_;
};

struct PathState {
    Vec3 throughput{1, 1, 1};
    Vec3 radiance{0, 0, 0};
    Vec3 pending{0, 0, 0};  ///< the light sample's contribution, added when its shadow ray is unoccluded
    float time = 0;
    float bsdf_pdf = 0;     ///< density of the BSDF sample that made the current ray; 0 after a delta lobe or the camera
    int depth = 0;
    bool emission_only = false;  ///< the distribution integrator's diffuse sample: it only looks for emitters
    uint32_t root = 0;           ///< the camera path (and so the pixel) this one adds to: itself, or a split's parent
    /// The ray cone (Akenine-Moller et al. 2019): its width at the ray's
    /// origin and its spread angle; the width at distance t is width + spread t.
    float cone_width = 0, cone_spread = 0;
};

/// The spread a lobe adds to a ray cone: the angle at which a Phong lobe
/// of exponent n falls to half its peak, acos(0.5^(1/n)) (n = 1, 60
/// degrees, for the Lambertian lobe), the cone's widening at a rough bounce.
float lobe_spread(float exponent) {
    return std::acos(std::pow(0.5f, 1.0f / std::max(exponent, 1.0f)));
}
/// The Lambertian lobe's spread, computed once.
const float kDiffuseSpread = lobe_spread(1.0f);

/// The second ray of a glass surface that Whitted's integrator splits at:
/// a path of its own from the next wave on.
struct Branch {
    Ray ray;
    Vec3 throughput{0, 0, 0};
    bool live = false;
};

/// A ray leaving a shaded hit, with the kind it is traced as; kind camera means none.
struct NextRay {
    Ray ray;
    RayKind kind = RayKind::camera;
};

}  // namespace

/// What every render of one world shares: its lights as a sampling distribution and its ray offset.
struct WorldRenderer::Prepared {
    explicit Prepared(const World& world) : lights(world), offset(ray_offset(world.scene)) {}
    LightSet lights;
    float offset;
};

namespace {

class Wavefront {
public:
    Wavefront(const World& world, const WorldRenderer::Prepared& prepared, const Camera& camera, const Accel& accel,
              const IntegratorOptions& options)
        : world_(world),
          accel_(accel),
          options_(options),
          sampler_(options.sampler, options.seed, options.spp),
          filter_(options.filter, options.filter_radius),
          camera_(camera),
          lights_(prepared.lights),
          offset_(prepared.offset),
          width_(camera.width),
          height_(camera.height),
          region_(options.region.empty() ? PixelRect{0, 0, width_, height_} : options.region),
          pixel_spread_(std::atan(2.0f * std::tan(0.5f * camera.view.fov_deg * std::numbers::pi_v<float> / 180.0f) /
                                  float(camera.height))),
          ray_cones_(world.texture_filter == TextureFilter::cones) {
        if (options.spp < 1) throw std::invalid_argument("render: spp must be at least 1");
        if (region_.x0 < 0 || region_.y0 < 0 || region_.x1 > width_ || region_.y1 > height_)
            throw std::invalid_argument("render: the region lies outside the film");
        if (options.max_depth < 0) throw std::invalid_argument("render: max depth must not be negative");
        order_pixels();
    }

    IntegratorResult run() {
        result_.image = FloatImage(region_.width(), region_.height());
        const size_t n = pixel_of_.size();
        paths_.resize(n);
        for (int pass = 0; pass < options_.spp; ++pass) {
            pass_ = pass;
            sample_pass(uint32_t(pass));
            if (options_.on_pass) options_.on_pass(pass + 1, options_.spp);
        }
        const float inv = 1.0f / float(options_.spp);
        for (Vec3& c : result_.image.pixels) c = c * inv;
        return std::move(result_);
    }

private:
    /// Path i renders pixel pixel_of_[i] of the film: the region's pixels
    /// in tiles, tiles row-major, each tile in 4x4 blocks (so a 16-ray
    /// packet is a square of pixels, an 8-ray one half of it); frustum (and
    /// stream) tracing gets tiles of kRayTile x kRayTile camera rays, one
    /// chunk each.
    void order_pixels() {
        const PixelRect& r = region_;
        const bool chunk_tiles =
            options_.coherent_mode == TraceMode::frustum || options_.coherent_mode == TraceMode::stream;
        const int tile = chunk_tiles ? kRayTile : kTile;
        pixel_of_.reserve(size_t(r.width()) * size_t(r.height()));
        for (int ty = r.y0; ty < r.y1; ty += tile)
            for (int tx = r.x0; tx < r.x1; tx += tile)
                for (int sy = ty; sy < std::min(ty + tile, r.y1); sy += 4)
                    for (int sx = tx; sx < std::min(tx + tile, r.x1); sx += 4)
                        for (int y = sy; y < std::min({sy + 4, ty + tile, r.y1}); ++y)
                            for (int x = sx; x < std::min({sx + 4, tx + tile, r.x1}); ++x)
                                pixel_of_.push_back(uint32_t(y) * uint32_t(width_) + uint32_t(x));
    }

    /// Where film pixel `pixel` lies in the result's image.
    Vec3& image_pixel(uint32_t pixel) {
        const int x = int(pixel % uint32_t(width_)), y = int(pixel / uint32_t(width_));
        return result_.image.at(x - region_.x0, y - region_.y0);
    }

    uint32_t bounce_dim(int depth, uint32_t which) const {
        return sample_dim::kFirstBounce + sample_dim::kPerBounce * uint32_t(depth) + which;
    }

    void sample_pass(uint32_t index) {
        const size_t n = pixel_of_.size();
        paths_.resize(n);  // the branches of the last pass are gone
        ids_.resize(n);
        rays_.resize(n);
        times_.resize(n);
        parallel_for(n, kGrain, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) {
                const uint32_t pixel = pixel_of_[i];
                const Sample2 film = filter_.sample(sampler_.get_2d(pixel, index, sample_dim::kFilm));
                const Sample2 lens = sampler_.get_2d(pixel, index, sample_dim::kLens);
                const float fx = float(pixel % uint32_t(width_)) + 0.5f + film.x;
                const float fy = float(pixel / uint32_t(width_)) + 0.5f + film.y;
                paths_[i] = PathState{};
                paths_[i].root = uint32_t(i);
                paths_[i].cone_spread = pixel_spread_;
                paths_[i].time = camera_.time(sampler_.get_1d(pixel, index, sample_dim::kTime));
                ids_[i] = uint32_t(i);
                rays_[i] = camera_.ray(fx, fy, lens.x, lens.y);
                times_[i] = paths_[i].time;
            }
        });
        hits_.resize(n);
        trace(RayKind::camera, Query::closest, 0, n);
        while (!ids_.empty()) {
            shade_wave(index);
            trace_shadows();
            gather_next();
        }
        for (size_t i = paths_.size(); i-- > n;) paths_[paths_[i].root].radiance += paths_[i].radiance;
        for (size_t i = 0; i < n; ++i) {
            const Vec3 c = paths_[i].radiance;
            if (is_finite(c)) image_pixel(pixel_of_[i]) += c;
            else ++result_.dropped;
        }
    }

    /// Traces rays_[lo, hi) into hits_ (or shadow batch), timing it under `kind`.
    void trace(RayKind kind, Query query, size_t lo, size_t hi) {
        std::vector<Ray>& rays = kind == RayKind::light ? shadow_rays_ : rays_;
        std::vector<float>& times = kind == RayKind::light ? shadow_times_ : times_;
        std::vector<Hit>& hits = kind == RayKind::light ? shadow_hits_ : hits_;
        if (hi <= lo) return;
        const std::span<const Ray> r(rays.data() + lo, hi - lo);
        const std::span<const float> t(times.data() + lo, hi - lo);  // a static structure ignores them
        const auto start = std::chrono::steady_clock::now();
        const bool coherent = kind == RayKind::camera || kind == RayKind::light;
        accel_.trace(query, r, t, std::span<Hit>(hits.data() + lo, hi - lo), {},
                     coherent ? options_.coherent_mode : TraceMode::single);
        RayKindStats& stats = result_.kinds[size_t(kind)];
        stats.trace_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        stats.rays += hi - lo;
        keep(kind, r, t);
    }

    void keep(RayKind kind, std::span<const Ray> rays, std::span<const float> times) {
        KeptRays& kept = result_.kept[size_t(kind)];
        if (pass_ != 0 || kept.rays.size() >= options_.keep_rays) return;
        const size_t take = std::min(rays.size(), options_.keep_rays - kept.rays.size());
        kept.rays.insert(kept.rays.end(), rays.begin(), rays.begin() + ptrdiff_t(take));
        if (world_.scene.moving()) kept.times.insert(kept.times.end(), times.begin(), times.begin() + ptrdiff_t(take));
        else kept.times.resize(kept.rays.size(), 0.0f);  // time plays no part in a static scene
    }

    void shade_wave(uint32_t index) {
        const size_t n = ids_.size();
        next_.resize(n);
        branch_.resize(n);
        shadow_of_.resize(n);
        parallel_for(n, kGrain, [&](size_t lo, size_t hi) {
            for (size_t k = lo; k < hi; ++k) shade(index, k);
        });
    }

    /// Shades wave slot k: adds emission, makes the light sample's shadow ray
    /// (shadow_of_[k], tmax < 0 when none) and the continuation (next_[k]).
    void shade(uint32_t index, size_t k) {
        PathState& path = paths_[ids_[k]];
        const uint32_t pixel = pixel_of_[path.root];
        const Ray& ray = rays_[k];
        const Hit& hit = hits_[k];
        next_[k].kind = RayKind::camera;
        branch_[k].live = false;
        shadow_of_[k].tmax = -1.0f;
        if (!hit.is_hit()) {
            path.radiance += path.throughput * world_.environment;
            return;
        }
        path.cone_width += path.cone_spread * hit.t * length(ray.dir);
        const Surface s = surface_at(world_, ray, hit, path.time, path.cone_width);
        const Vec3 wo = -ray.dir;
        if (!is_black(s.emission)) {
            float weight = 1.0f;
            if (path.bsdf_pdf > 0 && options_.integrator != IntegratorKind::whitted) {
                const float cos_l = std::fabs(dot(s.ng, ray.dir));
                const float light_pdf =
                    cos_l > 0 && s.area > 0 ? lights_.prim_pmf(hit.prim) * hit.t * hit.t / (cos_l * s.area) : 0.0f;
                weight = power_heuristic(path.bsdf_pdf, light_pdf);
            }
            path.radiance += path.throughput * s.emission * weight;
        }
        if (path.emission_only || path.depth >= options_.max_depth) return;
        const Lobes lobes(s, options_.integrator == IntegratorKind::whitted);
        const int depth = path.depth;
        sample_light(index, pixel, k, s, wo, path);
        continue_path(index, pixel, k, s, lobes, wo, path);
        path.depth = depth + 1;
    }

    void sample_light(uint32_t index, uint32_t pixel, size_t k, const Surface& s, const Vec3& wo, PathState& path) {
        const Lobes smooth(s, false);
        if (!smooth.smooth() || lights_.empty()) return;
        const float u_select = sampler_.get_1d(pixel, index, bounce_dim(path.depth, sample_dim::kLightSelect));
        const Sample2 u = sampler_.get_2d(pixel, index, bounce_dim(path.depth, sample_dim::kLightPosition));
        const LightSet::Sample ls = lights_.sample(s.p, path.time, u_select, u);
        if (!(ls.pdf > 0) || is_black(ls.radiance)) return;
        const Vec3 f = bsdf_f(s, wo, ls.wi) * dot(s.ns, ls.wi);
        if (is_black(f)) return;
        float weight = 1.0f;
        if (!ls.delta && options_.integrator != IntegratorKind::whitted)
            weight = power_heuristic(ls.pdf, bsdf_pdf(s, smooth, wo, ls.wi));
        path.pending = path.throughput * f * ls.radiance * (weight / ls.pdf);
        Ray& shadow = shadow_of_[k];
        shadow.org = s.p + s.n * offset_;
        shadow.dir = ls.wi;
        shadow.tmin = 0.0f;
        shadow.tmax = std::isinf(ls.distance) ? kInf : std::max(0.0f, ls.distance - 2.0f * offset_);
    }

    void continue_path(uint32_t index, uint32_t pixel, size_t k, const Surface& s, const Lobes& lobes,
                       const Vec3& wo, PathState& path) {
        const float u_lobe = sampler_.get_1d(pixel, index, bounce_dim(path.depth, sample_dim::kLobe));
        const Sample2 u = sampler_.get_2d(pixel, index, bounce_dim(path.depth, sample_dim::kDirection));
        NextRay& next = next_[k];
        Vec3 wi;
        if (u_lobe < lobes.diffuse + lobes.glossy) {
            if (u_lobe < lobes.diffuse) {
                const float r2 = u.y;
                wi = around(s.ns, std::sqrt(std::max(0.0f, 1.0f - r2)), u.x);
                next.kind = RayKind::bounce;
                if (ray_cones_) path.cone_spread += kDiffuseSpread;
            } else {
                wi = around(reflect(wo, s.ns), std::pow(u.y, 1.0f / (s.exponent + 1.0f)), u.x);
                next.kind = RayKind::glossy;
                if (ray_cones_) path.cone_spread += lobe_spread(s.exponent);
            }
            const float pdf = bsdf_pdf(s, lobes, wo, wi);
            const Vec3 f = bsdf_f(s, wo, wi);
            if (!(pdf > 0) || is_black(f)) return end_path(next);
            path.throughput = path.throughput * f * (dot(s.ns, wi) / pdf);
            path.bsdf_pdf = pdf;
            path.emission_only = options_.integrator == IntegratorKind::distribution && next.kind == RayKind::bounce;
        } else if (u_lobe < lobes.diffuse + lobes.glossy + lobes.mirror) {
            wi = reflect(wo, s.ns);
            if (dot(wi, s.n) <= 0) wi = reflect(wo, s.n);  // not below the surface
            path.throughput = path.throughput * s.mirror * (1.0f / lobes.mirror);
            path.bsdf_pdf = 0;
            next.kind = RayKind::glossy;
        } else if (lobes.glass > 0) {
            const Dielectric d = dielectric(s, wo);
            const Vec3 t = path.throughput * s.transmission * (1.0f / lobes.glass);
            if (options_.integrator == IntegratorKind::whitted && d.fr < 1 &&
                std::min(d.fr, 1.0f - d.fr) * max_component(t) >= kSplitThreshold) {
                // Both rays: the refraction goes on as this path, the reflection as a branch.
                Branch& b = branch_[k];
                b.live = true;
                b.throughput = t * d.fr;
                b.ray.org = s.p + s.n * offset_;
                b.ray.dir = d.reflected;
                b.ray.tmin = 0.0f;
                b.ray.tmax = kInf;
                wi = d.refracted;
                path.throughput = t * (1.0f - d.fr);
            } else {
                const float q = reflect_probability(d.fr);
                const float u_glass = (u_lobe - (1.0f - lobes.glass)) / lobes.glass;
                const bool reflects = u_glass < q;
                wi = reflects ? d.reflected : d.refracted;
                path.throughput = t * (reflects ? d.fr / q : (1.0f - d.fr) / (1.0f - q));
            }
            path.bsdf_pdf = 0;
            next.kind = RayKind::glossy;
        } else {
            return end_path(next);
        }
        if (!roulette(index, pixel, path)) return end_path(next);
        next.ray.org = s.p + (dot(wi, s.n) > 0 ? s.n : -s.n) * offset_;
        next.ray.dir = wi;
        next.ray.tmin = 0.0f;
        next.ray.tmax = kInf;
    }

    static void end_path(NextRay& next) { next.kind = RayKind::camera; }

    /// The path tracer's Russian roulette from roulette_depth on: survives
    /// with the throughput's largest component (at most 1), reweighted.
    bool roulette(uint32_t index, uint32_t pixel, PathState& path) const {
        if (options_.integrator != IntegratorKind::path || path.depth + 1 < options_.roulette_depth) return true;
        const float survive = std::min(1.0f, max_component(path.throughput));
        if (survive >= 1.0f) return true;
        if (sampler_.get_1d(pixel, index, bounce_dim(path.depth, sample_dim::kRoulette)) >= survive) return false;
        path.throughput = path.throughput * (1.0f / survive);
        return true;
    }

    void trace_shadows() {
        shadow_rays_.clear();
        shadow_times_.clear();
        shadow_ids_.clear();
        for (size_t k = 0; k < ids_.size(); ++k) {
            if (!(shadow_of_[k].tmax >= 0.0f)) continue;
            shadow_rays_.push_back(shadow_of_[k]);
            shadow_times_.push_back(paths_[ids_[k]].time);
            shadow_ids_.push_back(ids_[k]);
        }
        shadow_hits_.resize(shadow_rays_.size());
        trace(RayKind::light, Query::any, 0, shadow_rays_.size());
        for (size_t j = 0; j < shadow_ids_.size(); ++j)
            if (!shadow_hits_[j].is_hit()) paths_[shadow_ids_[j]].radiance += paths_[shadow_ids_[j]].pending;
    }

    /// The next wave: the glossy continuations, then the diffuse bounces, each traced as one batch.
    void gather_next() {
        std::vector<uint32_t>& ids = spare_ids_;
        std::vector<Ray>& rays = spare_rays_;
        ids.clear();
        rays.clear();
        for (RayKind kind : {RayKind::glossy, RayKind::bounce}) {
            for (size_t k = 0; k < ids_.size(); ++k)
                if (next_[k].kind == kind) {
                    ids.push_back(ids_[k]);
                    rays.push_back(next_[k].ray);
                }
            if (kind != RayKind::glossy) continue;
            for (size_t k = 0; k < ids_.size(); ++k) {  // the branches, as new paths
                if (!branch_[k].live) continue;
                const PathState& parent = paths_[ids_[k]];
                PathState branch;
                branch.throughput = branch_[k].throughput;
                branch.time = parent.time;
                branch.depth = parent.depth;
                branch.root = parent.root;
                branch.cone_width = parent.cone_width;
                branch.cone_spread = parent.cone_spread;
                ids.push_back(uint32_t(paths_.size()));
                rays.push_back(branch_[k].ray);
                paths_.push_back(branch);
            }
        }
        size_t glossy = 0;
        for (size_t k = 0; k < ids_.size(); ++k) glossy += (next_[k].kind == RayKind::glossy) + branch_[k].live;
        ids_.swap(ids);
        rays_.swap(rays);
        times_.resize(ids_.size());
        for (size_t k = 0; k < ids_.size(); ++k) times_[k] = paths_[ids_[k]].time;
        hits_.resize(ids_.size());
        trace(RayKind::glossy, Query::closest, 0, glossy);
        trace(RayKind::bounce, Query::closest, glossy, ids_.size());
    }

    const World& world_;
    const Accel& accel_;
    const IntegratorOptions& options_;
    Sampler sampler_;
    Filter filter_;
    LensCamera camera_;
    const LightSet& lights_;
    float offset_;
    int width_, height_;
    PixelRect region_;
    float pixel_spread_;  ///< a camera ray cone's spread angle: a pixel's angular height (the paper's eq. 30)
    bool ray_cones_;      ///< whether textures are filtered by ray cones, so that paths carry their cones
    int pass_ = 0;
    std::vector<uint32_t> pixel_of_;
    std::vector<PathState> paths_;
    // The current wave: path ids, their rays, times and hits, and what shading made of them.
    std::vector<uint32_t> ids_;
    std::vector<Ray> rays_;
    std::vector<float> times_;
    std::vector<Hit> hits_;
    std::vector<NextRay> next_;
    std::vector<Branch> branch_;
    std::vector<Ray> shadow_of_;
    std::vector<uint32_t> spare_ids_;  // the next wave is gathered here, then swapped in
    std::vector<Ray> spare_rays_;
    // The shadow batch.
    std::vector<Ray> shadow_rays_;
    std::vector<float> shadow_times_;
    std::vector<uint32_t> shadow_ids_;
    std::vector<Hit> shadow_hits_;
    IntegratorResult result_;
};

}  // namespace

IntegratorKind parse_integrator(const std::string& s) {
    if (s == "whitted") return IntegratorKind::whitted;
    if (s == "distribution") return IntegratorKind::distribution;
    if (s == "path") return IntegratorKind::path;
    throw std::invalid_argument("unknown integrator '" + s + "' (expected whitted, distribution or path)");
}

const char* to_string(IntegratorKind kind) {
    switch (kind) {
        case IntegratorKind::whitted: return "whitted";
        case IntegratorKind::distribution: return "distribution";
        case IntegratorKind::path: return "path";
    }
    return "?";
}

const char* to_string(RayKind kind) {
    switch (kind) {
        case RayKind::camera: return "camera";
        case RayKind::light: return "light";
        case RayKind::glossy: return "glossy";
        case RayKind::bounce: return "bounce";
    }
    return "?";
}

IntegratorResult render_world(const World& world, const Accel& accel, const IntegratorOptions& options) {
    return WorldRenderer(world, accel).render(world.camera, options);
}

WorldRenderer::WorldRenderer(const World& world, const Accel& accel)
    : world_(world), accel_(accel), prepared_(std::make_unique<Prepared>(world)) {}

WorldRenderer::~WorldRenderer() = default;

IntegratorResult WorldRenderer::render(const Camera& camera, const IntegratorOptions& options) const {
    return Wavefront(world_, *prepared_, camera, accel_, options).run();
}

void write_kept_rays(const std::string& dir, const IntegratorResult& result) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) throw InputError::at(dir, "cannot make the folder: " + ec.message());
    for (size_t k = 0; k < kRayKinds; ++k) {
        const KeptRays& kept = result.kept[k];
        write_rays((std::filesystem::path(dir) / (std::string(to_string(RayKind(k))) + ".rays")).string(), kept.rays,
                   kept.times);
    }
}

}  // namespace raysift
