// The batch driver of Accel, the parameter helpers of AccelConfig and the
// lookup of the registry.
#include "raysift/accel/accel.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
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

namespace {

/// "0.001", "32", "1e+06": an interval bound as a user would type it.
std::string format_number(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}

std::string format_range(ParamRange range) {
    return "[" + format_number(range.lo) + ", " + format_number(range.hi) + "]";
}

std::string join(std::initializer_list<const char*> names, const char* separator) {
    std::string list;
    for (const char* n : names) list += (list.empty() ? "" : separator) + std::string(n);
    return list;
}

std::invalid_argument bad_value(const std::string& key, const std::string& value, const std::string& expected) {
    return std::invalid_argument("parameter " + key + "=" + value + " " + expected);
}

}  // namespace

double AccelConfig::number(const std::string& key, double fallback, ParamRange range) const {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    const char* s = it->second.c_str();
    char* end = nullptr;
    const double v = std::strtod(s, &end);
    if (end == s || *end != '\0' || !std::isfinite(v)) throw bad_value(key, it->second, "is not a number");
    if (!(v >= range.lo && v <= range.hi)) throw bad_value(key, it->second, "is outside " + format_range(range));
    return v;
}

int64_t AccelConfig::whole_number(const std::string& key, int64_t fallback, ParamRange range) const {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    const double v = number(key, double(fallback), {-INFINITY, INFINITY});
    if (v != std::floor(v) || !(v >= range.lo && v <= range.hi))
        throw bad_value(key, it->second, "is not a whole number in " + format_range(range));
    return int64_t(v);
}

bool AccelConfig::flag(const std::string& key, bool fallback) const {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    const std::string& v = it->second;
    if (v == "on" || v == "true" || v == "1") return true;
    if (v == "off" || v == "false" || v == "0") return false;
    throw bad_value(key, v, "is not a switch (on or off; true, false, 1 and 0 also work)");
}

std::string AccelConfig::choice(const std::string& key, const std::string& fallback,
                                std::initializer_list<const char*> choices) const {
    auto it = params.find(key);
    if (it == params.end()) return fallback;
    for (const char* c : choices)
        if (it->second == c) return it->second;
    throw bad_value(key, it->second, "is not one of " + join(choices, ", "));
}

void AccelConfig::require_known(std::initializer_list<const char*> known) const {
    for (const auto& param : params) {
        const std::string& key = param.first;  // named: the lambda below captures it
        if (std::none_of(known.begin(), known.end(), [&](const char* k) { return key == k; }))
            throw std::invalid_argument(
                "unknown parameter '" + key + "'" +
                (known.size() == 0 ? " (it takes none)" : " (known: " + join(known, ", ") + ")"));
    }
}

AccelVariant& AccelInfo::add_variant(std::string variant_name, AccelConfig config) {
    return variants.emplace_back(AccelVariant{std::move(variant_name), std::move(config), capabilities});
}

void Accel::trace(Query query, std::span<const Ray> rays, std::span<Hit> hits, std::span<TraversalCounters> counters,
                  TraceMode mode) const {
    trace(query, rays, {}, hits, counters, mode);
}

void Accel::trace(Query query, std::span<const Ray> rays, std::span<const float> times, std::span<Hit> hits,
                  std::span<TraversalCounters> counters, TraceMode mode) const {
    if (hits.size() != rays.size()) throw std::invalid_argument("trace: hits and rays differ in size");
    if (!counters.empty() && counters.size() != rays.size())
        throw std::invalid_argument("trace: counters and rays differ in size");
    if (!times.empty() && times.size() != rays.size())
        throw std::invalid_argument("trace: times and rays differ in size");
    std::fill(counters.begin(), counters.end(), TraversalCounters{});
    mode = chunk_mode(mode);
    parallel_for(rays.size(), kChunk, [&](size_t lo, size_t hi) {
        TraversalCounters* chunk_counters = counters.empty() ? nullptr : counters.data() + lo;
        if (moving_)
            trace_chunk_at(query, mode, rays.subspan(lo, hi - lo), times.empty() ? times : times.subspan(lo, hi - lo),
                           hits.subspan(lo, hi - lo), chunk_counters);
        else
            trace_chunk(query, mode, rays.subspan(lo, hi - lo), hits.subspan(lo, hi - lo), chunk_counters);
    });
}

void Accel::trace_chunk_at(Query, TraceMode, std::span<const Ray>, std::span<const float>, std::span<Hit>,
                           TraversalCounters*) const {
    throw std::logic_error("trace_chunk_at: this structure does not trace moving geometry");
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
    if (scene.moving() && !info.capabilities.motion) {
        std::string movers;
        for (const auto& other : accel_registry())
            if (other.capabilities.motion) movers += (movers.empty() ? "" : ", ") + other.name;
        throw std::invalid_argument(name + ": does not trace moving geometry (" + scene.name + " has " +
                                    std::to_string(scene.time_step_count()) +
                                    " time steps); structures with motion blur: " + (movers.empty() ? "none" : movers));
    }
    auto start = std::chrono::steady_clock::now();
    std::unique_ptr<Accel> accel;
    try {
        accel = info.factory(scene, config);
    } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(name + ": " + e.what());
    }
    auto end = std::chrono::steady_clock::now();
    accel->set_moving(scene.moving());
    accel->set_build_ms(std::chrono::duration<double, std::milli>(end - start).count());
    return accel;
}

}  // namespace raysift
