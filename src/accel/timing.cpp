// The one timing protocol of tracing speed: warm-up, timed repeats, median.
#include "raysift/accel/timing.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>

namespace raysift {

double TraceTiming::mrays_per_s() const {
    return median_ms > 0 ? double(rays) / (median_ms * 1e3) : 0.0;
}

TraceTiming time_trace(const Accel& accel, Query query, std::span<const Ray> rays, std::span<Hit> hits, TraceMode mode,
                       int repeats, const TimingProgress& progress) {
    return time_trace(accel, query, rays, {}, hits, mode, repeats, progress);
}

TraceTiming time_trace(const Accel& accel, Query query, std::span<const Ray> rays, std::span<const float> times,
                       std::span<Hit> hits, TraceMode mode, int repeats, const TimingProgress& progress) {
    if (repeats < 1) throw std::invalid_argument("time_trace: repeats must be at least 1");
    TraceTiming timing;
    timing.rays = rays.size();
    for (int run = 0; run <= repeats; ++run) {
        if (progress) progress(run);
        const auto start = std::chrono::steady_clock::now();
        accel.trace(query, rays, times, hits, {}, mode);
        const auto end = std::chrono::steady_clock::now();
        if (run > 0) timing.run_ms.push_back(std::chrono::duration<double, std::milli>(end - start).count());
    }
    timing.median_ms = median(timing.run_ms);
    return timing;
}

double median(std::vector<double> values) {
    if (values.empty()) return 0;
    std::sort(values.begin(), values.end());
    const size_t n = values.size();
    return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

}  // namespace raysift
