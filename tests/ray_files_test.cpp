// The .rays and .hits files as a specification (shared/spec/ray-files.md):
// the exact byte layout, bit-exact round trips (NaN, infinities, signed
// zeros included), and messages for every kind of bad file; version 2 (ray
// times, hit ids) round trips, its layout, version 1 written when every
// time is 0, and truncated version-2 files.
#include "raysift/io/ray_files.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "raysift/core/error.h"
#include "test_support.h"

namespace raysift {
namespace {

namespace fs = std::filesystem;

using test::TempDir;

std::string slurp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), {}};
}

template <typename Fn>
std::string error_of(Fn&& fn) {
    try {
        fn();
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

/// A 16-byte header as the spec writes it, little-endian.
std::string header(const char* magic, uint32_t version, uint64_t count) {
    std::string h(magic, 4);
    for (int i = 0; i < 4; ++i) h += char((version >> (8 * i)) & 0xff);
    for (int i = 0; i < 8; ++i) h += char((count >> (8 * i)) & 0xff);
    return h;
}

std::vector<Ray> awkward_rays(size_t n) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> d(-10, 10);
    std::vector<Ray> rays(n);
    for (auto& r : rays) r = Ray{{d(rng), d(rng), d(rng)}, std::abs(d(rng)), {d(rng), d(rng), d(rng)}, 1e30f};
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    rays[0].tmax = inf;
    rays[1].org.x = nan;
    rays[2].dir = {-0.0f, 0.0f, std::numeric_limits<float>::denorm_min()};
    rays[3].tmin = -inf;
    std::memcpy(&rays[4].dir.y, "\x01\x00\xc0\x7f", 4);  // a NaN with a payload
    return rays;
}

TEST(RayFiles, RaysRoundTripBitExactly) {
    TempDir tmp;
    std::vector<Ray> rays = awkward_rays(1000);
    write_rays(tmp.path("a.rays"), rays);
    std::vector<Ray> back = read_rays(tmp.path("a.rays"));
    ASSERT_EQ(back.size(), rays.size());
    EXPECT_EQ(std::memcmp(back.data(), rays.data(), rays.size() * sizeof(Ray)), 0);
}

std::vector<float> awkward_times(size_t n) {
    std::vector<float> t(n);
    for (size_t i = 0; i < n; ++i) t[i] = float(i % 97) / 96.0f;
    t[0] = 0.0f;
    t[1] = 1.0f;
    t[2] = std::nextafter(1.0f, 0.0f);
    t[3] = std::numeric_limits<float>::denorm_min();
    return t;
}

TEST(RayFiles, Version1RoundTripsWithoutTimes) {
    TempDir tmp;
    const std::vector<Ray> rays = awkward_rays(300);
    write_rays(tmp.path("v1.rays"), rays, std::span<const float>());
    EXPECT_EQ(slurp(tmp.path("v1.rays")).substr(0, 16), header("RAYS", 1, rays.size()));
    const TimedRays back = read_timed_rays(tmp.path("v1.rays"));
    EXPECT_TRUE(back.times.empty()) << "a version-1 file has no times (time 0)";
    ASSERT_EQ(back.rays.size(), rays.size());
    EXPECT_EQ(std::memcmp(back.rays.data(), rays.data(), rays.size() * sizeof(Ray)), 0);
}

TEST(RayFiles, Version2RoundTripsTimesBitExactly) {
    TempDir tmp;
    const std::vector<Ray> rays = awkward_rays(300);
    const std::vector<float> times = awkward_times(rays.size());
    write_rays(tmp.path("v2.rays"), rays, times);
    const std::string bytes = slurp(tmp.path("v2.rays"));
    ASSERT_EQ(bytes.size(), 16u + 40u * rays.size());
    EXPECT_EQ(bytes.substr(0, 16), header("RAYS", 2, rays.size()));
    // Record 1: the 32 bytes of the ray, time 1.0f = 0x3f800000, flags 0.
    EXPECT_EQ(bytes.substr(16 + 40 + 32, 8), std::string("\x00\x00\x80\x3f\x00\x00\x00\x00", 8));
    const TimedRays back = read_timed_rays(tmp.path("v2.rays"));
    ASSERT_EQ(back.rays.size(), rays.size());
    ASSERT_EQ(back.times.size(), times.size());
    EXPECT_EQ(std::memcmp(back.rays.data(), rays.data(), rays.size() * sizeof(Ray)), 0);
    EXPECT_EQ(std::memcmp(back.times.data(), times.data(), times.size() * sizeof(float)), 0);
    const std::vector<Ray> plain = read_rays(tmp.path("v2.rays"));
    EXPECT_EQ(std::memcmp(plain.data(), rays.data(), rays.size() * sizeof(Ray)), 0) << "read_rays drops the times";
}

TEST(RayFiles, AllTimesZeroWritesVersion1) {
    TempDir tmp;
    const std::vector<Ray> rays = awkward_rays(50);
    std::vector<float> zeros(rays.size(), 0.0f);
    zeros[7] = -0.0f;
    write_rays(tmp.path("zero.rays"), rays, zeros);
    const std::string bytes = slurp(tmp.path("zero.rays"));
    EXPECT_EQ(bytes.size(), 16u + 32u * rays.size());
    EXPECT_EQ(bytes.substr(0, 16), header("RAYS", 1, rays.size()));
    std::vector<float> one_time = zeros;
    one_time[49] = 0.5f;
    write_rays(tmp.path("one.rays"), rays, one_time);
    EXPECT_EQ(slurp(tmp.path("one.rays")).substr(0, 16), header("RAYS", 2, rays.size())) << "one time is enough";
}

TEST(RayFiles, HitIdsRoundTripInVersion2) {
    TempDir tmp;
    std::vector<Hit> hits(40);
    std::vector<HitIds> ids(hits.size());
    for (size_t i = 0; i < hits.size(); i += 3) {
        hits[i] = Hit{float(i), uint32_t(i), 0.25f, 0.5f};
        ids[i] = {uint32_t(i % 4), uint32_t(i % 5)};
    }
    write_hits(tmp.path("v2.hits"), hits, ids);
    EXPECT_EQ(slurp(tmp.path("v2.hits")).size(), 16u + 24u * hits.size());
    const IdentifiedHits back = read_identified_hits(tmp.path("v2.hits"));
    ASSERT_EQ(back.ids.size(), ids.size());
    EXPECT_EQ(std::memcmp(back.hits.data(), hits.data(), hits.size() * sizeof(Hit)), 0);
    for (size_t i = 0; i < ids.size(); ++i) EXPECT_EQ(back.ids[i].inst, ids[i].inst) << i;
    write_hits(tmp.path("v1.hits"), hits, std::vector<HitIds>(hits.size()));
    EXPECT_EQ(slurp(tmp.path("v1.hits")).size(), 16u + 16u * hits.size()) << "no instance: version 1";
}

TEST(RayFiles, TruncatedVersion2FilesFailWithTheFile) {
    TempDir tmp;
    const std::vector<Ray> rays = awkward_rays(5);  // its fewest: it makes rays 0 to 4 awkward
    write_rays(tmp.path("full.rays"), rays, awkward_times(rays.size()));
    const std::string full = slurp(tmp.path("full.rays"));
    // A record cut short, a whole record missing, and version-1 sized records under a version-2 header.
    for (size_t keep : {full.size() - 1, full.size() - 40, size_t(16 + 32 * 5)}) {
        const std::string path = tmp.write("cut.rays", full.substr(0, keep));
        const std::string msg = error_of([&] { read_timed_rays(path); });
        EXPECT_NE(msg.find(path), std::string::npos) << keep << ": " << msg;
        EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
}

TEST(RayFiles, HitsRoundTripBitExactlyMissesIncluded) {
    TempDir tmp;
    std::vector<Hit> hits(500);
    for (size_t i = 0; i < hits.size(); i += 2) hits[i] = Hit{float(i) * 0.5f, uint32_t(i * 7), 0.25f, 0.5f};
    write_hits(tmp.path("a.hits"), hits);
    std::vector<Hit> back = read_hits(tmp.path("a.hits"));
    ASSERT_EQ(back.size(), hits.size());
    EXPECT_EQ(std::memcmp(back.data(), hits.data(), hits.size() * sizeof(Hit)), 0);
    EXPECT_FALSE(back[1].is_hit());
    EXPECT_TRUE(std::isinf(back[1].t));
}

TEST(RayFiles, LayoutIsTheSpecsHeaderThenLittleEndianRecords) {
    TempDir tmp;
    Ray r{{1, 2, 3}, 0.5f, {0, 0, -1}, 100};
    write_rays(tmp.path("one.rays"), std::span<const Ray>(&r, 1));
    std::string bytes = slurp(tmp.path("one.rays"));
    ASSERT_EQ(bytes.size(), 16u + 32u);
    EXPECT_EQ(bytes.substr(0, 16), header("RAYS", 1, 1));
    // org.x = 1.0f = 0x3f800000, little-endian; tmin (the fourth float) = 0.5f = 0x3f000000.
    EXPECT_EQ(bytes.substr(16, 4), std::string("\x00\x00\x80\x3f", 4));
    EXPECT_EQ(bytes.substr(28, 4), std::string("\x00\x00\x00\x3f", 4));

    Hit h{2.0f, 0x01020304u, 0, 0};
    write_hits(tmp.path("one.hits"), std::span<const Hit>(&h, 1));
    bytes = slurp(tmp.path("one.hits"));
    ASSERT_EQ(bytes.size(), 16u + 16u);
    EXPECT_EQ(bytes.substr(0, 16), header("HITS", 1, 1));
    EXPECT_EQ(bytes.substr(20, 4), std::string("\x04\x03\x02\x01", 4));
}

TEST(RayFiles, EmptyBatchesRoundTrip) {
    TempDir tmp;
    write_rays(tmp.path("none.rays"), {});
    EXPECT_TRUE(read_rays(tmp.path("none.rays")).empty());
    EXPECT_EQ(slurp(tmp.path("none.rays")).size(), 16u);
}

TEST(RayFiles, RaysWithNaNLoad) {
    TempDir tmp;
    std::vector<Ray> rays(3);
    rays[1].org = Vec3(std::numeric_limits<float>::quiet_NaN());
    write_rays(tmp.path("nan.rays"), rays);
    auto back = read_rays(tmp.path("nan.rays"));
    ASSERT_EQ(back.size(), 3u);
    EXPECT_TRUE(std::isnan(back[1].org.y));
    EXPECT_FALSE(is_traceable(back[1]));  // traced as a miss
}

TEST(RayFiles, BadFilesFailWithTheFileAndTheReason) {
    TempDir tmp;
    const std::string record(32, '\0');
    struct Case {
        std::string bytes, fragment;
    };
    const Case cases[] = {
        {"", "empty file"},
        {"RAY", "not a .rays file"},
        {header("HITS", 1, 0), "not a .rays file"},
        {"RAYS\x01", "truncated header"},
        {header("RAYS", 3, 1) + record, "unsupported version 3"},
        {header("RAYS", 2, 1) + record, "announces 1 records of 40 bytes but 32 bytes follow (truncated)"},
        {header("RAYS", 1, 2) + record, "announces 2 records of 32 bytes but 32 bytes follow (truncated)"},
        {header("RAYS", 1, 1) + record + "x", "announces 1 records of 32 bytes but 33 bytes follow (trailing bytes)"},
        {header("RAYS", 1, 1) + record.substr(1), "(truncated)"},
        {header("RAYS", 1, ~uint64_t(0)) + record, "(truncated)"},
    };
    for (const auto& c : cases) {
        std::string path = tmp.write("bad.rays", c.bytes);
        std::string msg = error_of([&] { read_rays(path); });
        EXPECT_EQ(msg.rfind(path + ": ", 0), 0u) << msg;
        EXPECT_NE(msg.find(c.fragment), std::string::npos) << msg;
    }
    std::string path = tmp.write("bad.hits", header("RAYS", 1, 0));
    EXPECT_NE(error_of([&] { read_hits(path); }).find("not a .hits file"), std::string::npos);
    path = tmp.write("short.hits", header("HITS", 1, 1) + std::string(17, '\0'));
    EXPECT_NE(error_of([&] { read_hits(path); }).find("(trailing bytes)"), std::string::npos);
}

TEST(RayFiles, ParsingBytesInMemoryGivesWhatReadingTheFileGives) {
    TempDir tmp;
    std::vector<Ray> rays = awkward_rays(20);
    write_rays(tmp.path("a.rays"), rays);
    std::vector<Ray> parsed = parse_rays(slurp(tmp.path("a.rays")), "memory.rays");
    ASSERT_EQ(parsed.size(), rays.size());
    EXPECT_EQ(std::memcmp(parsed.data(), rays.data(), rays.size() * sizeof(Ray)), 0);

    std::vector<Hit> hits(3, Hit{1.5f, 9, 0.25f, 0.5f});
    write_hits(tmp.path("a.hits"), hits);
    std::vector<Hit> parsed_hits = parse_hits(slurp(tmp.path("a.hits")), "memory.hits");
    ASSERT_EQ(parsed_hits.size(), 3u);
    EXPECT_EQ(std::memcmp(parsed_hits.data(), hits.data(), hits.size() * sizeof(Hit)), 0);

    // The name given is the one in messages; a huge announced count is refused, not allocated.
    EXPECT_EQ(error_of([] { parse_rays(header("RAYS", 1, 1'000'000'000'000) + std::string(32, '\0'), "big.rays"); }),
              "big.rays: the header announces 1000000000000 records of 32 bytes but 32 bytes follow (truncated)");
    EXPECT_EQ(error_of([] { parse_hits(header("RAYS", 1, 0), "memory.hits"); }),
              "memory.hits: not a .hits file (the magic is not HITS)");
}

TEST(RayFiles, MissingAndUnwritableFilesAreInputErrors) {
    std::string msg = error_of([] { read_rays("/nonexistent/raysift/x.rays"); });
    EXPECT_NE(msg.find("/nonexistent/raysift/x.rays: cannot open"), std::string::npos) << msg;
    msg = error_of([] { write_hits("/nonexistent/raysift/x.hits", {}); });
    EXPECT_NE(msg.find("/nonexistent/raysift/x.hits: cannot open"), std::string::npos) << msg;
}

// is_traceable reads the record as two vectors; it must say what its
// definition says for every kind of float in every field.
TEST(RayRecord, IsTraceableFollowsItsDefinitionOnEveryKindOfFloat) {
    const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
    const float values[] = {0.0f, -0.0f, 1.0f, -2.5f, 1e-40f, -1e-40f, std::numeric_limits<float>::max(),
                            -std::numeric_limits<float>::max(), inf, -inf, nan};
    const auto definition = [](const Ray& r) {
        const auto finite = [](float x) { return std::isfinite(x); };
        return finite(r.org.x) && finite(r.org.y) && finite(r.org.z) && finite(r.dir.x) && finite(r.dir.y) &&
               finite(r.dir.z) && (r.dir.x != 0.0f || r.dir.y != 0.0f || r.dir.z != 0.0f) && finite(r.tmin) &&
               !std::isnan(r.tmax) && r.tmin <= r.tmax;
    };
    std::mt19937 rng(31);
    std::uniform_int_distribution<int> pick(0, int(std::size(values)) - 1);
    int traceable = 0;
    for (int i = 0; i < 50000; ++i) {
        Ray r;
        float* f[8] = {&r.org.x, &r.org.y, &r.org.z, &r.tmin, &r.dir.x, &r.dir.y, &r.dir.z, &r.tmax};
        for (float* x : f) *x = values[pick(rng)];
        if (i % 2) r.org = {1, 2, 3}, r.tmin = 0;  // half of them with a plain origin and window start
        ASSERT_EQ(is_traceable(r), definition(r)) << i;
        traceable += definition(r);
    }
    EXPECT_GT(traceable, 1000);  // both answers were exercised
}

}  // namespace
}  // namespace raysift
