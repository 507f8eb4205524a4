// .rays and .hits files, exactly as shared/spec/ray-files.md: little-endian,
// a 16-byte header (magic, version, count) then packed records, copied bit
// for bit: version 1 32-byte Ray and 16-byte Hit records, version 2 40-byte
// rays with a time and 24-byte hits with instance and geometry ids. Readers
// take both versions; writers write version 1 unless a ray has a time (a
// hit an instance). Bad files (wrong
// magic or version, a count that does not match the size) throw InputError;
// rays with NaN components load, and are traced as misses (docs/formats.md).
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "raysift/core/ray.h"

namespace raysift {

/// A hit's instance and geometry ids (version-2 .hits records).
struct HitIds {
    uint32_t inst = kInvalidPrim;
    uint32_t geom = kInvalidPrim;
};

/// Rays and their times; times is empty for a version-1 file (time 0).
struct TimedRays {
    std::vector<Ray> rays;
    std::vector<float> times;
};
/// Hits and their ids; ids is empty for a version-1 file.
struct IdentifiedHits {
    std::vector<Hit> hits;
    std::vector<HitIds> ids;
};

TimedRays read_timed_rays(const std::string& path);
/// Writes version 2 when a time is non-zero, else version 1 (times may be empty).
void write_rays(const std::string& path, std::span<const Ray> rays, std::span<const float> times);
IdentifiedHits read_identified_hits(const std::string& path);
/// Writes version 2 when a hit has an instance, else version 1 (ids may be empty).
void write_hits(const std::string& path, std::span<const Hit> hits, std::span<const HitIds> ids);

/// The rays (hits) of a file of either version, without times (ids).
std::vector<Ray> read_rays(const std::string& path);
void write_rays(const std::string& path, std::span<const Ray> rays);
std::vector<Hit> read_hits(const std::string& path);
void write_hits(const std::string& path, std::span<const Hit> hits);

/// The records of a whole .rays (.hits) file held in memory, checked as
/// read_rays (read_hits) checks a file; `name` names it in error messages.
/// read_rays and read_hits read the file and call these.
std::vector<Ray> parse_rays(std::string_view bytes, const std::string& name);
std::vector<Hit> parse_hits(std::string_view bytes, const std::string& name);
TimedRays parse_timed_rays(std::string_view bytes, const std::string& name);
IdentifiedHits parse_identified_hits(std::string_view bytes, const std::string& name);

}  // namespace raysift
