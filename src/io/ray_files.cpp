// .rays and .hits files, versions 1 and 2 of shared/spec/ray-files.md: a
// 16-byte header (magic, uint32 version, uint64 count), then packed
// little-endian records: version 1 the in-memory Ray and Hit layouts,
// version 2 those followed by a ray's time and flags or a hit's instance and
// geometry ids (byte-swapped on a big-endian host). Files are read whole and
// parsed in memory (parse_rays, parse_hits).
#include "raysift/io/ray_files.h"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <utility>

#include "formats.h"
#include "raysift/core/error.h"

namespace raysift {
namespace {

constexpr size_t kHeaderSize = 16;

/// The version-2 records: a version-1 record and two more 4-byte words.
struct TimedRayRecord {
    Ray ray;
    float time;
    uint32_t flags;
};
static_assert(sizeof(TimedRayRecord) == 40, "a version-2 ray record is 40 bytes");
struct IdentifiedHitRecord {
    Hit hit;
    HitIds ids;
};
static_assert(sizeof(IdentifiedHitRecord) == 24, "a version-2 hit record is 24 bytes");

using File = std::unique_ptr<FILE, int (*)(FILE*)>;

File open(const std::string& path, const char* mode) {
    File f(std::fopen(path.c_str(), mode), &std::fclose);
    if (!f) throw InputError::at(path, std::string("cannot open (") + std::strerror(errno) + ")");
    return f;
}

/// Swaps every 4-byte word of a record on a big-endian host: every field of
/// both formats is 4 bytes wide.
template <typename Record>
void to_little_endian(Record* records, size_t n) {
    if constexpr (std::endian::native == std::endian::big) {
        auto* words = reinterpret_cast<uint32_t*>(records);
        for (size_t i = 0; i < n * sizeof(Record) / 4; ++i) words[i] = __builtin_bswap32(words[i]);
    }
}
uint64_t little_endian(uint64_t v) {
    if constexpr (std::endian::native == std::endian::big) return __builtin_bswap64(v);
    return v;
}
uint32_t little_endian(uint32_t v) {
    if constexpr (std::endian::native == std::endian::big) return __builtin_bswap32(v);
    return v;
}

/// Checks the header and returns the file's version (1 or 2) and record count.
std::pair<uint32_t, uint64_t> parse_header(std::string_view bytes, const std::string& path, const char (&magic)[5],
                                           const char* what) {
    if (bytes.empty()) throw InputError::at(path, "empty file");
    if (bytes.size() < 4 || std::memcmp(bytes.data(), magic, 4) != 0)
        throw InputError::at(path, std::string("not a ") + what + " file (the magic is not " + magic + ")");
    if (bytes.size() < kHeaderSize)
        throw InputError::at(path, "truncated header (" + std::to_string(bytes.size()) + " of 16 bytes)");
    uint32_t version;
    uint64_t count;
    std::memcpy(&version, bytes.data() + 4, 4);
    std::memcpy(&count, bytes.data() + 8, 8);
    version = little_endian(version);
    count = little_endian(count);
    if (version != 1 && version != 2)
        throw InputError::at(path, "unsupported version " + std::to_string(version) + " (this reader knows 1 and 2)");
    return {version, count};
}

template <typename Record>
std::vector<Record> parse_records(std::string_view bytes, const std::string& path, uint64_t count) {
    uint64_t body = bytes.size() - kHeaderSize;
    bool truncated = count > body / sizeof(Record);  // division: no overflow for a huge count
    if (truncated || body != count * sizeof(Record))
        throw InputError::at(path, "the header announces " + std::to_string(count) + " records of " +
                                       std::to_string(sizeof(Record)) + " bytes but " + std::to_string(body) +
                                       " bytes follow (" + (truncated ? "truncated" : "trailing bytes") + ")");
    std::vector<Record> records(count);
    if (count) std::memcpy(records.data(), bytes.data() + kHeaderSize, count * sizeof(Record));
    to_little_endian(records.data(), records.size());
    return records;
}

template <typename Record>
void write_records(const std::string& path, const char (&magic)[5], uint32_t file_version,
                   std::span<const Record> records) {
    File f = open(path, "wb");
    char header[kHeaderSize];
    uint32_t version = little_endian(file_version);
    uint64_t count = little_endian(uint64_t(records.size()));
    std::memcpy(header, magic, 4);
    std::memcpy(header + 4, &version, 4);
    std::memcpy(header + 8, &count, 8);
    bool ok = std::fwrite(header, 1, kHeaderSize, f.get()) == kHeaderSize;
    // On a big-endian host the records are swapped in a copy; records.data()
    // may be null for an empty batch, which fwrite must not be given.
    std::vector<Record> swapped;
    const Record* data = records.data();
    if (std::endian::native == std::endian::big && !records.empty()) {
        swapped.assign(records.begin(), records.end());
        to_little_endian(swapped.data(), swapped.size());
        data = swapped.data();
    }
    if (!records.empty()) ok = ok && std::fwrite(data, sizeof(Record), records.size(), f.get()) == records.size();
    ok = (std::fclose(f.release()) == 0) && ok;
    if (!ok) throw InputError::at(path, std::string("write failed (") + std::strerror(errno) + ")");
}

}  // namespace

TimedRays parse_timed_rays(std::string_view bytes, const std::string& name) {
    const auto [version, count] = parse_header(bytes, name, "RAYS", ".rays");
    TimedRays out;
    if (version == 1) {
        out.rays = parse_records<Ray>(bytes, name, count);
        return out;
    }
    const auto records = parse_records<TimedRayRecord>(bytes, name, count);
    out.rays.resize(records.size());
    out.times.resize(records.size());
    for (size_t i = 0; i < records.size(); ++i) {
        out.rays[i] = records[i].ray;
        out.times[i] = records[i].time;
    }
    return out;
}
TimedRays read_timed_rays(const std::string& path) {
    return parse_timed_rays(io::read_raw_file(path), path);
}
std::vector<Ray> parse_rays(std::string_view bytes, const std::string& name) {
    return parse_timed_rays(bytes, name).rays;
}
std::vector<Ray> read_rays(const std::string& path) {
    return parse_rays(io::read_raw_file(path), path);
}
void write_rays(const std::string& path, std::span<const Ray> rays) {
    write_records(path, "RAYS", 1, rays);
}
void write_rays(const std::string& path, std::span<const Ray> rays, std::span<const float> times) {
    if (!times.empty() && times.size() != rays.size())
        throw std::invalid_argument("write_rays: times and rays differ in size");
    if (std::all_of(times.begin(), times.end(), [](float t) { return t == 0.0f; })) return write_rays(path, rays);
    std::vector<TimedRayRecord> records(rays.size());
    for (size_t i = 0; i < rays.size(); ++i) records[i] = {rays[i], times[i], 0};
    write_records<TimedRayRecord>(path, "RAYS", 2, records);
}

IdentifiedHits parse_identified_hits(std::string_view bytes, const std::string& name) {
    const auto [version, count] = parse_header(bytes, name, "HITS", ".hits");
    IdentifiedHits out;
    if (version == 1) {
        out.hits = parse_records<Hit>(bytes, name, count);
        return out;
    }
    const auto records = parse_records<IdentifiedHitRecord>(bytes, name, count);
    out.hits.resize(records.size());
    out.ids.resize(records.size());
    for (size_t i = 0; i < records.size(); ++i) {
        out.hits[i] = records[i].hit;
        out.ids[i] = records[i].ids;
    }
    return out;
}
IdentifiedHits read_identified_hits(const std::string& path) {
    return parse_identified_hits(io::read_raw_file(path), path);
}
std::vector<Hit> parse_hits(std::string_view bytes, const std::string& name) {
    return parse_identified_hits(bytes, name).hits;
}
std::vector<Hit> read_hits(const std::string& path) {
    return parse_hits(io::read_raw_file(path), path);
}
void write_hits(const std::string& path, std::span<const Hit> hits) {
    write_records(path, "HITS", 1, hits);
}
void write_hits(const std::string& path, std::span<const Hit> hits, std::span<const HitIds> ids) {
    if (!ids.empty() && ids.size() != hits.size()) throw std::invalid_argument("write_hits: ids and hits differ in size");
    if (std::all_of(ids.begin(), ids.end(), [](const HitIds& id) { return id.inst == kInvalidPrim; }))
        return write_hits(path, hits);
    std::vector<IdentifiedHitRecord> records(hits.size());
    for (size_t i = 0; i < hits.size(); ++i) records[i] = {hits[i], ids[i]};
    write_records<IdentifiedHitRecord>(path, "HITS", 2, records);
}

}  // namespace raysift
