// The cone tracer's own study (bundle/cone/cone.h, after Amanatides, "Ray
// Tracing with Cones", 1984): per-pixel coverage and soft-shadow error
// against a converged stratified reference (32 x 32 rays per pixel or per
// point, through bvh8), next to stratified supersampling with N = 4, 16 and
// 64 rays through bvh8 and embree, in one thread's time per pixel.
//
// Counters: rmse (the root mean square over pixels of each pixel's L2
// distance between coverage vectors, background included; for shadows, of
// the visible fraction), tris_px (the reference's mean count of distinct
// triangles seen per covered pixel) and items_per_second (pixels or points).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "bundle/cone/cone.h"
#include "raysift/accel/accel.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/camera.h"

using namespace raysift;

namespace {

using Shares = std::vector<std::pair<uint32_t, float>>;  ///< (prim or kInvalidPrim, share), by prim

struct Study {
    Scene scene;
    int width = 0, height = 0;
    std::vector<bundle::PixelBeam> pixels;
    std::vector<Shares> reference;  ///< per pixel
    std::vector<Vec3> points;       ///< shading points (primary hits) for the shadow study
    std::vector<float> visible;     ///< their reference visible fraction
    std::array<Vec3, 4> light;
    std::unique_ptr<Accel> bvh8;
    double tris_per_pixel = 0;
};

Shares to_shares(std::map<uint32_t, float>& m) {
    return {m.begin(), m.end()};
}

/// Stratified jittered film points (n x n) of pixel (x, y); jitter 0 = stratum centres.
template <class F>
void strata(int n, uint32_t seed, bool jitter, F&& f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i)
            f((float(i) + (jitter ? u(rng) : 0.5f)) / float(n), (float(j) + (jitter ? u(rng) : 0.5f)) / float(n));
}

/// Coverage of every pixel by n x n rays through `accel`, traced a row of pixels at a time.
std::vector<Shares> supersample(const Study& s, const LensCamera& cam, const Accel& accel, int n, bool jitter) {
    std::vector<Shares> out(s.pixels.size());
    std::vector<Ray> rays;
    std::vector<Hit> hits;
    const size_t per_pixel = size_t(n) * size_t(n);
    for (int y = 0; y < s.height; ++y) {
        rays.clear();
        for (int x = 0; x < s.width; ++x)
            strata(n, uint32_t(y * s.width + x), jitter,
                   [&](float u, float v) { rays.push_back(cam.ray(float(x) + u, float(y) + v, 0.5f, 0.5f)); });
        hits.resize(rays.size());
        accel.intersect(rays, hits);
        for (int x = 0; x < s.width; ++x) {
            std::map<uint32_t, float> m;
            for (size_t k = 0; k < per_pixel; ++k) m[hits[size_t(x) * per_pixel + k].prim] += 1.0f / float(per_pixel);
            out[size_t(y * s.width + x)] = to_shares(m);
        }
    }
    return out;
}

/// The visible fraction of the light from every point, by n x n shadow rays, traced 256 points at a time.
std::vector<float> shadow_rays(const Study& s, const Accel& accel, int n, bool jitter) {
    std::vector<float> out(s.points.size());
    std::vector<Ray> rays;
    std::vector<Hit> hits;
    const size_t per_point = size_t(n) * size_t(n);
    for (size_t lo = 0; lo < s.points.size(); lo += 256) {
        const size_t hi = std::min(s.points.size(), lo + 256);
        rays.clear();
        for (size_t p = lo; p < hi; ++p)
            strata(n, uint32_t(p), jitter, [&](float u, float v) {
                const Vec3 q = lerp(lerp(s.light[0], s.light[1], u), lerp(s.light[3], s.light[2], u), v);
                rays.push_back({s.points[p], 0.0f, q - s.points[p], 0.9999f});
            });
        hits.resize(rays.size());
        accel.occluded(rays, hits);
        for (size_t p = lo; p < hi; ++p) {
            float seen = 0;
            for (size_t k = 0; k < per_point; ++k) seen += hits[(p - lo) * per_point + k].is_hit() ? 0.0f : 1.0f;
            out[p] = seen / float(per_point);
        }
    }
    return out;
}

double coverage_rmse(const std::vector<Shares>& a, const std::vector<Shares>& ref) {
    double sum = 0;
    for (size_t p = 0; p < ref.size(); ++p) {
        std::map<uint32_t, float> d;
        for (const auto& [prim, share] : a[p]) d[prim] += share;
        for (const auto& [prim, share] : ref[p]) d[prim] -= share;
        for (const auto& [prim, diff] : d) sum += double(diff) * diff;
    }
    return std::sqrt(sum / double(ref.size()));
}

double shadow_rmse(const std::vector<float>& a, const std::vector<float>& ref) {
    double sum = 0;
    for (size_t p = 0; p < ref.size(); ++p) sum += double(a[p] - ref[p]) * (a[p] - ref[p]);
    return std::sqrt(sum / double(ref.size()));
}

Camera camera_of(const Scene& scene, int width, int height) {
    Camera c;
    c.view = scene.view ? *scene.view : default_view(scene);
    c.width = width;
    c.height = height;
    return c;
}

/// The scene, its pixels' beams and the converged references (built once per scene and size).
const Study& study(const std::string& spec, int width, int height) {
    static std::map<std::string, std::unique_ptr<Study>> cache;
    const std::string key = spec + "@" + std::to_string(width) + "x" + std::to_string(height);
    auto& slot = cache[key];
    if (slot) return *slot;
    slot = std::make_unique<Study>();
    Study& s = *slot;
    s.scene = load_scene(spec);
    s.width = width, s.height = height;
    const LensCamera cam(camera_of(s.scene, width, height));
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) {
            const float fx = float(x), fy = float(y);
            const Ray c = cam.ray(fx, fy, 0.5f, 0.5f);
            s.pixels.push_back({c.org,
                                {{c.dir, cam.ray(fx + 1, fy, 0.5f, 0.5f).dir, cam.ray(fx + 1, fy + 1, 0.5f, 0.5f).dir,
                                  cam.ray(fx, fy + 1, 0.5f, 0.5f).dir}}});
        }
    s.bvh8 = build_accel("bvh8", s.scene);
    s.reference = supersample(s, cam, *s.bvh8, 32, false);
    size_t covered = 0, seen = 0;
    for (const Shares& sh : s.reference) {
        const size_t tris =
            size_t(std::count_if(sh.begin(), sh.end(), [](const auto& e) { return e.first != kInvalidPrim; }));
        if (tris) ++covered, seen += tris;
    }
    s.tris_per_pixel = covered ? double(seen) / double(covered) : 0.0;
    // A square light above the scene, a quarter of its size; the points are the pixels' centre hits.
    const BBox b = s.scene.bounds();
    const Vec3 e = b.hi - b.lo, mid = (b.lo + b.hi) * 0.5f;
    const float h = 0.15f * std::max({e.x, e.y, e.z}), top = b.hi.y + 0.5f * e.y;
    s.light = {Vec3{mid.x - h, top, mid.z - h}, Vec3{mid.x + h, top, mid.z - h}, Vec3{mid.x + h, top, mid.z + h},
               Vec3{mid.x - h, top, mid.z + h}};
    std::vector<Ray> centres;
    for (int y = 0; y < height; ++y)
        for (int x = 0; x < width; ++x) centres.push_back(cam.ray(float(x) + 0.5f, float(y) + 0.5f, 0.5f, 0.5f));
    std::vector<Hit> hits(centres.size());
    s.bvh8->intersect(centres, hits);
    for (size_t i = 0; i < hits.size(); ++i)
        if (hits[i].is_hit()) {
            const Triangle t = s.scene.triangle(hits[i].prim);
            const Vec3 n = normalize(t.normal());
            const Vec3 p = centres[i].at(hits[i].t);
            s.points.push_back(p + n * (dot(n, centres[i].dir) < 0 ? 1e-4f : -1e-4f) * std::max({e.x, e.y, e.z}));
        }
    s.visible = shadow_rays(s, *s.bvh8, 32, false);
    return s;
}

struct Case {
    std::string spec;
    int width, height;
};

/// The builtins, and the Stanford bunny of the shared scenes (RAYSIFT_SCENES, default ../shared/scenes) when there.
const std::vector<Case>& cases() {
    static const std::vector<Case> c = [] {
        std::vector<Case> out{{"builtin:cornell", 64, 64},
                              {"builtin:teapot", 96, 72},
                              {"builtin:bunny", 32, 24},
                              {"builtin:bunny", 64, 48},
                              {"builtin:bunny", 128, 96}};
        const char* env = std::getenv("RAYSIFT_SCENES");
        const std::filesystem::path bunny =
            std::filesystem::path(env ? env : "../shared/scenes") / "stanford-bunny/stanford-bunny.obj";
        if (std::filesystem::exists(bunny))
            for (int w : {64, 128, 256}) out.push_back({bunny.string(), w, w * 3 / 4});
        return out;
    }();
    return c;
}

std::string label(const Case& c) {
    const std::string name =
        c.spec.rfind("builtin:", 0) == 0 ? c.spec.substr(8) : std::filesystem::path(c.spec).stem().string();
    return name + "/" + std::to_string(c.width) + "x" + std::to_string(c.height);
}

void set_common(benchmark::State& state, const Study& s, double rmse, size_t items) {
    state.counters["rmse"] = rmse;
    state.counters["tris_px"] = s.tris_per_pixel;
    state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(items));
}

void cone_coverage(benchmark::State& state, Case c, bundle::ConeTracer::Config config) {
    const Study& s = study(c.spec, c.width, c.height);
    const bundle::ConeTracer tracer(s.scene, config);
    std::vector<Shares> out(s.pixels.size());
    std::vector<bundle::Fragment> frags;
    for (auto _ : state)
        for (size_t p = 0; p < s.pixels.size(); ++p) {  // one thread: the tracer has no parallel loop
            tracer.pixel_coverage(s.pixels[p], frags);
            std::map<uint32_t, float> m;
            float sum = 0;
            for (const bundle::Fragment& f : frags) m[f.prim] += f.coverage, sum += f.coverage;
            if (sum < 1) m[kInvalidPrim] += 1 - sum;
            out[p] = to_shares(m);
        }
    set_common(state, s, coverage_rmse(out, s.reference), s.pixels.size());
}

void ray_coverage(benchmark::State& state, Case c, std::string accel_name, int n) {
    const Study& s = study(c.spec, c.width, c.height);
    const auto accel = build_accel(accel_name, s.scene);
    const LensCamera cam(camera_of(s.scene, c.width, c.height));
    std::vector<Shares> out;
    for (auto _ : state) with_threads(1, [&] { out = supersample(s, cam, *accel, n, true); });
    set_common(state, s, coverage_rmse(out, s.reference), s.pixels.size());
}

void cone_shadow(benchmark::State& state, Case c, bundle::ConeTracer::Config config) {
    const Study& s = study(c.spec, c.width, c.height);
    const bundle::ConeTracer tracer(s.scene, config);
    std::vector<float> out(s.points.size());
    for (auto _ : state)
        for (size_t p = 0; p < s.points.size(); ++p) out[p] = tracer.light_visibility(s.points[p], s.light);
    set_common(state, s, shadow_rmse(out, s.visible), s.points.size());
}

void ray_shadow(benchmark::State& state, Case c, std::string accel_name, int n) {
    const Study& s = study(c.spec, c.width, c.height);
    const auto accel = build_accel(accel_name, s.scene);
    std::vector<float> out;
    for (auto _ : state) with_threads(1, [&] { out = shadow_rays(s, *accel, n, true); });
    set_common(state, s, shadow_rmse(out, s.visible), s.points.size());
}

bool has_accel(const std::string& name) {
    for (const AccelInfo& info : accel_registry())
        if (info.name == name) return true;
    return false;
}

const bool registered = [] {
    std::vector<std::string> accels{"bvh8"};
    if (has_accel("embree")) accels.push_back("embree");
    for (const Case& c : cases()) {
        for (const bundle::ConeTracer::Config config :
             {bundle::ConeTracer::Config{3, 0}, bundle::ConeTracer::Config{3, 1}, bundle::ConeTracer::Config{4, 2},
              bundle::ConeTracer::Config{5, 3}}) {
            const std::string depth =
                "/depth" + std::to_string(config.min_depth) + "-" + std::to_string(config.max_depth);
            benchmark::RegisterBenchmark(("BM_ConeCoverage/" + label(c) + depth).c_str(), cone_coverage, c, config)
                ->Unit(benchmark::kMillisecond)
                ->Iterations(1);
            benchmark::RegisterBenchmark(("BM_ConeShadow/" + label(c) + depth).c_str(), cone_shadow, c, config)
                ->Unit(benchmark::kMillisecond)
                ->Iterations(1);
        }
        for (const std::string& a : accels)
            for (int n : {2, 4, 8}) {
                const std::string rays = std::to_string(n * n);
                benchmark::RegisterBenchmark(("BM_RayCoverage/" + label(c) + "/" + a + "/N" + rays).c_str(),
                                             ray_coverage, c, a, n)
                    ->Unit(benchmark::kMillisecond)
                    ->Iterations(1);
                benchmark::RegisterBenchmark(("BM_ShadowRays/" + label(c) + "/" + a + "/N" + rays).c_str(), ray_shadow,
                                             c, a, n)
                    ->Unit(benchmark::kMillisecond)
                    ->Iterations(1);
            }
    }
    return true;
}();

}  // namespace
