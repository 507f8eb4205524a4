// The timing protocol of every raysift measurement of tracing speed (the
// bench and trace commands): one untimed warm-up trace (caches, page faults,
// lazily built kernels), then `repeats` timed traces of the same batch; the
// median counts, and Mrays/s is the batch's rays over the median time.
#pragma once

#include <functional>
#include <span>
#include <vector>

#include "raysift/accel/accel.h"

namespace raysift {

struct TraceTiming {
    size_t rays = 0;
    std::vector<double> run_ms;  ///< wall time of each timed trace, in order
    double median_ms = 0;

    /// Millions of rays per second at the median time (0 for an empty batch).
    double mrays_per_s() const;
};

/// Called before each trace: 0 for the warm-up, then 1 to `repeats`.
using TimingProgress = std::function<void(int run)>;

/// Traces `rays` once to warm up and `repeats` (at least 1) more times, timed;
/// `hits` (one per ray) holds the answers afterwards.
TraceTiming time_trace(const Accel& accel, Query query, std::span<const Ray> rays, std::span<Hit> hits, TraceMode mode,
                       int repeats, const TimingProgress& progress = {});
/// The same at ray times (one per ray, or empty for time 0; Accel::trace).
TraceTiming time_trace(const Accel& accel, Query query, std::span<const Ray> rays, std::span<const float> times,
                       std::span<Hit> hits, TraceMode mode, int repeats, const TimingProgress& progress = {});

/// The median of the values (the mean of the middle two for an even count; 0 when empty).
double median(std::vector<double> values);

}  // namespace raysift
