// The picture modes of render.h: eye light, normals, ambient occlusion and
// the traversal-cost heatmap (nodes + triangles per primary ray, or cycles
// per ray), the last with a labelled colour bar as in the classic pictures
// of grids and kd-trees (e.g. Havran's thesis, "Heuristic Ray Shooting
// Algorithms", 2000). Every mode but the cycles heatmap is deterministic.
#include "raysift/render/render.h"

#include <stb_easy_font.h>
#include <x86intrin.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <stdexcept>

#include "raysift/core/parallel.h"
#include "raysift/render/workloads.h"

namespace raysift {

RenderMode parse_render_mode(const std::string& s) {
    if (s == "eyelight") return RenderMode::eyelight;
    if (s == "normals") return RenderMode::normals;
    if (s == "ao") return RenderMode::ao;
    if (s == "heatmap") return RenderMode::heatmap;
    throw std::invalid_argument("unknown render mode '" + s + "' (expected eyelight, normals, ao or heatmap)");
}

namespace {

constexpr size_t kGrain = 1024;                // pixels per parallel chunk
const Vec3 kBackground{0.03f, 0.035f, 0.05f};  // misses: dark slate, apart from grazing surfaces
constexpr float kAoRadiusFraction = 0.1f;      // AO ray length as a fraction of the scene diagonal

/// The geometric normal of the hit triangle, turned towards the viewer.
Vec3 facing_normal(const Scene& scene, const Ray& ray, const Hit& hit) {
    Vec3 n = scene.triangle(hit.prim).normal();
    float len = length(n);
    n = len > 0 ? n * (1.0f / len) : Vec3{0, 0, 1};
    return dot(n, ray.dir) > 0 ? -n : n;
}

/// SplitMix64 (Steele, Lea and Flood, "Fast Splittable Pseudorandom Number
/// Generators", 2014): one independent stream per pixel from the seed.
struct PixelRng {
    uint64_t state;
    PixelRng(uint64_t seed, uint64_t pixel)
        : state(seed * 0x9E3779B97F4A7C15ull ^ (pixel + 1) * 0xBF58476D1CE4E5B9ull) {}
    uint64_t next() {
        uint64_t z = (state += 0x9E3779B97F4A7C15ull);
        z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
        z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
        return z ^ (z >> 31);
    }
    float uniform() { return float(next() >> 40) * (1.0f / 16777216.0f); }  // [0, 1)
};

/// A cosine-weighted direction about n (Malley's method), with the
/// orthonormal basis of Duff et al., "Building an Orthonormal Basis, Revisited", JCGT 2017.
Vec3 cosine_direction(const Vec3& n, float r1, float r2) {
    float sign = std::copysign(1.0f, n.z);
    float a = -1.0f / (sign + n.z), b = n.x * n.y * a;
    Vec3 t{1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x};
    Vec3 bt{b, sign + n.y * n.y * a, -n.y};
    float phi = 2.0f * std::numbers::pi_v<float> * r1, r = std::sqrt(r2);
    return t * (r * std::cos(phi)) + bt * (r * std::sin(phi)) + n * std::sqrt(std::max(0.0f, 1.0f - r2));
}

std::vector<Hit> trace_primary(const Accel& accel, const std::vector<Ray>& rays) {
    std::vector<Hit> hits(rays.size());
    accel.trace(Query::closest, rays, hits);
    return hits;
}

/// Paints every pixel: the background where the primary ray missed, else
/// shade(i) for the pixel of ray i (row-major, as primary_rays makes them).
template <class Shade>
void paint_hits(Image& img, const std::vector<Hit>& hits, Shade&& shade) {
    parallel_for(hits.size(), kGrain, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            int x = int(i % size_t(img.width)), y = int(i / size_t(img.width));
            if (hits[i].is_hit()) shade(x, y, i);
            else img.set(x, y, kBackground);
        }
    });
}

void shade_eyelight(Image& img, const Scene& scene, const std::vector<Ray>& rays, const std::vector<Hit>& hits) {
    paint_hits(img, hits, [&](int x, int y, size_t i) {
        float c = std::fabs(dot(facing_normal(scene, rays[i], hits[i]), normalize(rays[i].dir)));
        img.set(x, y, Vec3(0.08f + 0.92f * c));  // a floor, so grazing faces stay apart from the background
    });
}

void shade_normals(Image& img, const Scene& scene, const std::vector<Ray>& rays, const std::vector<Hit>& hits) {
    auto byte = [](float c) {
        return static_cast<uint8_t>(std::lround(std::clamp(c * 0.5f + 0.5f, 0.0f, 1.0f) * 255));
    };
    paint_hits(img, hits, [&](int x, int y, size_t i) {
        Vec3 n = facing_normal(scene, rays[i], hits[i]);
        img.set_srgb(x, y, byte(n.x), byte(n.y), byte(n.z));  // the usual normal-map encoding, no gamma
    });
}

void shade_ao(Image& img, const Scene& scene, const Accel& accel, const std::vector<Ray>& rays,
              const std::vector<Hit>& hits, const RenderOptions& options) {
    const size_t samples = size_t(std::max(1, options.ao_samples));
    const float offset = ray_offset(scene), radius = kAoRadiusFraction * length(scene.bounds().diagonal());
    std::vector<Ray> ao_rays(rays.size() * samples);  // untraceable (zero) rays for misses: they miss
    parallel_for(rays.size(), kGrain, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            if (!hits[i].is_hit()) continue;
            Vec3 n = facing_normal(scene, rays[i], hits[i]);
            Vec3 p = rays[i].at(hits[i].t) + n * offset;
            PixelRng rng(options.seed, i);
            for (size_t s = 0; s < samples; ++s) {
                float r1 = rng.uniform(), r2 = rng.uniform();
                ao_rays[i * samples + s] = Ray{p, 0.0f, cosine_direction(n, r1, r2), radius};
            }
        }
    });
    std::vector<Hit> occluded(ao_rays.size());
    accel.trace(Query::any, ao_rays, occluded);
    paint_hits(img, hits, [&](int x, int y, size_t i) {
        size_t open = 0;
        for (size_t s = 0; s < samples; ++s) open += !occluded[i * samples + s].is_hit();
        img.set(x, y, Vec3(float(open) / float(samples)));
    });
}

// ---- heatmap ---------------------------------------------------------------

/// Key colours of a perceptually ordered map from black through purple and
/// orange to pale yellow (after matplotlib's "inferno", van der Walt and
/// Smith, 2015), interpolated linearly in display space.
constexpr std::array<std::array<uint8_t, 3>, 9> kHeatKeys{{{0, 0, 4},
                                                           {31, 12, 72},
                                                           {85, 15, 109},
                                                           {136, 34, 106},
                                                           {186, 54, 85},
                                                           {227, 89, 51},
                                                           {249, 140, 10},
                                                           {249, 201, 50},
                                                           {252, 255, 164}}};

std::array<uint8_t, 3> heat_colour(float f) {
    f = std::isnan(f) ? 0.0f : std::clamp(f, 0.0f, 1.0f) * float(kHeatKeys.size() - 1);
    size_t k = std::min(size_t(f), kHeatKeys.size() - 2);
    float w = f - float(k);
    std::array<uint8_t, 3> c;
    for (int j = 0; j < 3; ++j)
        c[j] = static_cast<uint8_t>(std::lround(kHeatKeys[k][j] * (1 - w) + kHeatKeys[k + 1][j] * w));
    return c;
}

/// Nodes + triangles per primary ray, from the structure's own counters.
std::vector<float> cost_per_ray(const Accel& accel, const Camera& camera, const std::vector<Ray>& rays,
                                TraceMode mode) {
    const bool tiled = mode == TraceMode::frustum || mode == TraceMode::stream;
    const std::vector<uint32_t> pixel = ray_order_pixels(camera, tiled ? RayOrder::tiles : RayOrder::rows);
    std::vector<Ray> ordered(rays.size());
    for (size_t k = 0; k < rays.size(); ++k) ordered[k] = rays[pixel[k]];
    std::vector<Hit> hits(rays.size());
    std::vector<TraversalCounters> counters(rays.size());
    accel.trace(Query::closest, ordered, hits, counters, mode);
    std::vector<float> heat(rays.size());
    for (size_t k = 0; k < rays.size(); ++k) heat[pixel[k]] = float(counters[k].total());
    return heat;
}

/// Time-stamp-counter cycles of a one-ray trace call, for structures that
/// cannot count: the least of a few timings, so that an interrupt or a
/// migration in one of them does not paint the pixel.
std::vector<float> cycles_per_ray(const Accel& accel, const std::vector<Ray>& rays) {
    constexpr int kTimings = 3;
    std::vector<float> heat(rays.size());
    parallel_for(rays.size(), 64, [&](size_t lo, size_t hi) {
        Hit hit;
        for (size_t i = lo; i < hi; ++i) {
            uint64_t best = UINT64_MAX;
            for (int k = 0; k < kTimings; ++k) {
                uint64_t t0 = __rdtsc();
                accel.trace(Query::closest, std::span<const Ray>(&rays[i], 1), std::span<Hit>(&hit, 1));
                best = std::min<uint64_t>(best, __rdtsc() - t0);
            }
            heat[i] = float(best);
        }
    });
    return heat;
}

float percentile(std::vector<float> v, double p) {
    if (v.empty()) return 0;
    size_t k = std::min(v.size() - 1, size_t(p * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
    return v[k];
}

/// Fills the axis-aligned quads stb_easy_font makes of `text`, scaled, with its top-left at (x, y).
void draw_text(Image& img, int x, int y, int scale, const std::string& text, std::array<uint8_t, 3> colour) {
    static thread_local std::vector<char> buffer(64 * 1024);
    std::string s = text;
    int quads = stb_easy_font_print(0, 0, s.data(), nullptr, buffer.data(), int(buffer.size()));
    for (int q = 0; q < quads; ++q) {
        const float* v0 = reinterpret_cast<const float*>(buffer.data() + q * 64);       // first corner
        const float* v2 = reinterpret_cast<const float*>(buffer.data() + q * 64 + 32);  // opposite corner
        int x0 = x + int(std::lround(v0[0] * scale)), y0 = y + int(std::lround(v0[1] * scale));
        int x1 = x + int(std::lround(v2[0] * scale)), y1 = y + int(std::lround(v2[1] * scale));
        for (int py = std::min(y0, y1); py < std::max(y0, y1); ++py)
            for (int px = std::min(x0, x1); px < std::max(x0, x1); ++px)
                img.set_srgb(px, py, colour[0], colour[1], colour[2]);
    }
}

int text_width(const std::string& text, int scale) {
    std::string s = text;
    return stb_easy_font_width(s.data()) * scale;
}

/// A round tick spacing giving about `count` intervals over [0, top] (1, 2 or 5 times a power of ten).
double tick_step(double top, int count) {
    double raw = top / count, mag = std::pow(10.0, std::floor(std::log10(raw))), norm = raw / mag;
    return (norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10) * mag;
}

/// "850", "12k", "1.5M", "0.25": short enough for a narrow bar.
std::string tick_label(double v) {
    char buf[32];
    if (v >= 1e6)
        std::snprintf(buf, sizeof buf, "%gM", std::round(v / 1e5) / 10);
    else if (v >= 1e4)
        std::snprintf(buf, sizeof buf, "%gk", std::round(v / 1e2) / 10);
    else
        std::snprintf(buf, sizeof buf, "%g", std::round(v * 1000) / 1000);
    return buf;
}

/// A vertical colour bar in a dark panel at the right edge: 0 at the bottom,
/// `top` at the top, round ticks with labels, and the unit above it.
void draw_colour_bar(Image& img, double top, const std::string& unit) {
    if (img.width < 120 || img.height < 80 || !(top > 0)) return;  // too small to read: the picture alone
    const int s = std::max(1, int(std::lround(img.height / 320.0)));
    const int margin = 6 * s, bar_w = 10 * s, tick_w = 4 * s, gap = 4 * s, text_h = 7 * s;
    const double step = tick_step(top, 5);
    std::vector<double> ticks;
    for (int k = 0; k * step <= top * (1 + 1e-9); ++k) ticks.push_back(k * step);
    int label_w = 0;
    for (double t : ticks) label_w = std::max(label_w, text_width(tick_label(t), s));
    const int panel_w = std::max(text_width(unit, s), bar_w + tick_w + gap + label_w) + 2 * margin;
    const int x_panel = img.width - panel_w;
    for (int y = 0; y < img.height; ++y)
        for (int x = x_panel; x < img.width; ++x) img.set_srgb(x, y, 24, 24, 28);
    draw_text(img, img.width - margin - text_width(unit, s), margin, s, unit, {230, 230, 230});
    const int y_top = 2 * margin + text_h + text_h / 2, y_bot = img.height - margin - text_h / 2;
    const int x_bar = x_panel + margin;
    for (int y = y_top; y <= y_bot; ++y) {
        auto c = heat_colour(float(y_bot - y) / float(y_bot - y_top));
        for (int x = x_bar; x < x_bar + bar_w; ++x) img.set_srgb(x, y, c[0], c[1], c[2]);
    }
    for (double t : ticks) {
        int y = y_bot - int(std::lround((y_bot - y_top) * (t / top)));
        for (int dy = 0; dy < s; ++dy)
            for (int x = x_bar + bar_w - tick_w; x < x_bar + bar_w + tick_w; ++x)  // a notch joined to the bar
                img.set_srgb(x, y - s / 2 + dy, 230, 230, 230);
        draw_text(img, x_bar + bar_w + tick_w + gap, y - text_h / 2 - s, s, tick_label(t), {230, 230, 230});
    }
}

void shade_heatmap(RenderResult& out, const Accel& accel, const Camera& camera, const std::vector<Ray>& rays,
                   const RenderOptions& options) {
    const bool cycles = options.metric == HeatmapMetric::cycles || !accel.counts_traversal();
    std::vector<float> heat =
        cycles ? cycles_per_ray(accel, rays) : cost_per_ray(accel, camera, rays, options.trace_mode);
    double sum = 0;
    for (float h : heat) sum += h;
    out.heat_mean = heat.empty() ? 0 : sum / double(heat.size());
    out.heat_max = options.heat_max > 0 ? options.heat_max : std::max(1.0f, percentile(heat, 0.99));
    out.heat_unit = cycles ? "cycles" : "nodes+triangles";
    Image& img = out.image;
    for (size_t i = 0; i < heat.size(); ++i) {
        auto c = heat_colour(float(heat[i] / out.heat_max));
        img.set_srgb(int(i % size_t(img.width)), int(i / size_t(img.width)), c[0], c[1], c[2]);
    }
    draw_colour_bar(img, out.heat_max, cycles ? "cycles" : "nodes+tris");
}

}  // namespace

RenderResult render(const Scene& scene, const Accel& accel, const Camera& camera, const RenderOptions& options) {
    if (camera.width <= 0 || camera.height <= 0)
        throw std::invalid_argument("render: the resolution must be positive, not " + std::to_string(camera.width) +
                                    "x" + std::to_string(camera.height));
    RenderResult out;
    out.image = Image(camera.width, camera.height);
    std::vector<Ray> rays = primary_rays(camera);
    if (rays.size() != size_t(camera.width) * size_t(camera.height))
        throw std::logic_error("render: primary_rays gave a ray count other than width x height");
    if (options.mode == RenderMode::heatmap) {
        shade_heatmap(out, accel, camera, rays, options);
        return out;
    }
    std::vector<Hit> hits = trace_primary(accel, rays);
    switch (options.mode) {
        case RenderMode::eyelight:
            shade_eyelight(out.image, scene, rays, hits);
            break;
        case RenderMode::normals:
            shade_normals(out.image, scene, rays, hits);
            break;
        case RenderMode::ao:
            shade_ao(out.image, scene, accel, rays, hits, options);
            break;
        case RenderMode::heatmap:
            break;
    }
    return out;
}

}  // namespace raysift
