// The C API's cost over the C++ API: the same rays traced in batches of
// 1 to 2^20 through raysiftIntersect and through Accel::intersect, for each
// structure named, medians of 5 runs. Built against an installed raysift
// by scripts/capi-bench; prints a Markdown table (docs/c-api.md).
//   capi_bench SCENE THREADS ACCEL[,ACCEL...]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/raysift.h"

namespace {

constexpr size_t kRays = size_t(1) << 20;
constexpr int kRepeats = 5;

/// Rays from around the scene's bounds to random points inside them.
std::vector<RaysiftRay> rays_through(const raysift::BBox& box) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> unit(0, 1);
    const raysift::Vec3 lo = box.lo, extent = box.hi - box.lo;
    std::vector<RaysiftRay> rays(kRays);
    for (auto& r : rays) {
        const raysift::Vec3 from = lo + extent * raysift::Vec3(3 * unit(rng) - 1, 3 * unit(rng) - 1, 3 * unit(rng) - 1);
        const raysift::Vec3 to = lo + extent * raysift::Vec3(unit(rng), unit(rng), unit(rng));
        r = {from.x, from.y, from.z, 0, to.x - from.x, to.y - from.y, to.z - from.z, INFINITY};
    }
    return rays;
}

/// Median Mrays/s of trace(begin, count) over the rays in batches of `batch`.
template <class Trace>
double median_rate(size_t batch, Trace&& trace) {
    std::vector<double> rates;
    for (int rep = 0; rep < kRepeats; ++rep) {
        const auto start = std::chrono::steady_clock::now();
        for (size_t i = 0; i < kRays; i += batch) trace(i, std::min(batch, kRays - i));
        const std::chrono::duration<double> seconds = std::chrono::steady_clock::now() - start;
        rates.push_back(double(kRays) / seconds.count() / 1e6);
    }
    std::sort(rates.begin(), rates.end());
    return rates[kRepeats / 2];
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 4) {
        std::fprintf(stderr, "usage: capi_bench SCENE THREADS ACCEL[,ACCEL...]\n");
        return 2;
    }
    const raysift::Scene scene = raysift::load_scene(argv[1]);
    const unsigned threads = unsigned(std::stoul(argv[2]));
    const std::vector<RaysiftRay> rays = rays_through(scene.bounds());
    std::vector<RaysiftHit> hits(kRays);
    const auto* cpp_rays = reinterpret_cast<const raysift::Ray*>(rays.data());
    auto* cpp_hits = reinterpret_cast<raysift::Hit*>(hits.data());

    RaysiftDevice device = raysiftNewDevice(("threads=" + std::to_string(threads)).c_str());
    std::printf("%s, %zu triangles, %zu rays, %u threads, medians of %d runs (Mrays/s)\n\n", scene.name.c_str(),
                scene.size(), kRays, threads, kRepeats);
    std::printf("| accel | batch | C API | C++ API | C / C++ |\n|---|---|---|---|---|\n");
    std::stringstream names(argv[3]);
    for (std::string name; std::getline(names, name, ',');) {
        RaysiftScene handle = raysiftNewScene(device);
        raysiftSetSharedSceneBuffer(handle, RAYSIFT_BUFFER_VERTEX, scene.positions.data(), 0, scene.positions.size());
        raysiftSetSharedSceneBuffer(handle, RAYSIFT_BUFFER_INDEX, scene.indices.data(), 0, scene.indices.size());
        raysiftCommitScene(handle, name.c_str(), nullptr);
        const auto accel = raysift::build_accel(name, scene);
        if (raysiftGetDeviceError(device) != RAYSIFT_ERROR_NONE) return 1;
        for (size_t batch : {size_t(1), size_t(16), size_t(256), size_t(4096), kRays}) {
            const double c = median_rate(batch, [&](size_t i, size_t n) {
                raysiftIntersect(handle, rays.data() + i, hits.data() + i, n);
            });
            double cpp = 0;
            raysift::with_threads(threads, [&] {
                cpp = median_rate(batch, [&](size_t i, size_t n) {
                    accel->intersect({cpp_rays + i, n}, {cpp_hits + i, n});
                });
            });
            std::printf("| %s | %zu | %.2f | %.2f | %.2fx |\n", name.c_str(), batch, c, cpp, c / cpp);
        }
        raysiftReleaseScene(handle);
    }
    raysiftReleaseDevice(device);
    return 0;
}
