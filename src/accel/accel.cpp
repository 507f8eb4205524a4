// The batch driver of Accel and the config helpers.
#include "raysift/accel/accel.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>

#include "raysift/core/parallel.h"

namespace raysift {

Quality parse_quality(const std::string& s) {
    if (s == "low") return Quality::low;
    if (s == "medium") return Quality::medium;
    if (s == "high") return Quality::high;
    throw std::invalid_argument("unknown quality '" + s + "' (expected low, medium or high)");
}

const char* to_string(Quality q) {
    switch (q) {
        case Quality::low: return "low";
        case Quality::medium: return "medium";
        case Quality::high: return "high";
    }
    return "?";
}

double AccelConfig::number(const std::string& key, double fallback) const {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    const char* s = it->second.c_str();
    char* end = nullptr;
    double v = std::strtod(s, &end);
    if (end == s || *end != '\0' || !std::isfinite(v))
        throw std::invalid_argument("parameter " + key + "=" + it->second + " is not a number");
    return v;
}

void AccelConfig::require_known(std::initializer_list<const char*> known, const std::string& accel) const {
    for (const auto& [key, value] : params) {
        if (std::none_of(known.begin(), known.end(), [&](const char* k) { return key == k; })) {
            std::string list;
            for (const char* k : known) list += (list.empty() ? "" : ", ") + std::string(k);
            throw std::invalid_argument("unknown parameter '" + key + "' for " + accel +
                                        (list.empty() ? " (it takes none)" : " (known: " + list + ")"));
        }
    }
}

void Accel::trace(Query query, std::span<const Ray> rays, std::span<Hit> hits, std::span<TraversalCounters> counters,
                  TraceMode mode) const {
    if (hits.size() != rays.size()) throw std::invalid_argument("trace: hits and rays differ in size");
    if (!counters.empty() && counters.size() != rays.size())
        throw std::invalid_argument("trace: counters and rays differ in size");
    std::fill(counters.begin(), counters.end(), TraversalCounters{});
    parallel_for(rays.size(), kChunk, [&](size_t lo, size_t hi) {
        trace_chunk(query, mode, rays.subspan(lo, hi - lo), hits.subspan(lo, hi - lo),
                    counters.empty() ? nullptr : counters.data() + lo);
    });
}

const AccelInfo& find_accel(const std::string& name) {
    for (const auto& info : accel_registry())
        if (info.name == name) return info;
    std::string names;
    for (const auto& info : accel_registry()) names += (names.empty() ? "" : ", ") + info.name;
    throw std::invalid_argument("unknown accelerator '" + name + "' (known: " + names + ")");
}

std::unique_ptr<Accel> build_accel(const std::string& name, const Scene& scene, const AccelConfig& config) {
    const AccelInfo& info = find_accel(name);
    auto start = std::chrono::steady_clock::now();
    auto accel = info.factory(scene, config);
    auto end = std::chrono::steady_clock::now();
    accel->set_build_ms(std::chrono::duration<double, std::milli>(end - start).count());
    return accel;
}

}  // namespace raysift
