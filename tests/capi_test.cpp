// The C API (include/raysift/raysift.h): its hits are the C++ API's on the
// same rays, shared buffers are read at commit and not copied before, the
// handles are reference-counted, and every bad input reaches the error
// function with its code and a one-line message, never a crash.
#include "raysift/raysift.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "test_support.h"

namespace raysift {
namespace {

/// An error function that records every call.
struct ErrorLog {
    std::vector<std::pair<RaysiftError, std::string>> calls;
    static void record(void* user, RaysiftError code, const char* message) {
        static_cast<ErrorLog*>(user)->calls.emplace_back(code, message);
    }
};

/// A device with an ErrorLog attached, released at the end of the test.
class CApi : public ::testing::Test {
protected:
    void SetUp() override {
        device_ = raysiftNewDevice("threads=2");
        ASSERT_NE(device_, nullptr);
        raysiftSetDeviceErrorFunction(device_, &ErrorLog::record, &log_);
    }
    void TearDown() override {
        for (RaysiftScene s : scenes_) raysiftReleaseScene(s);
        raysiftReleaseDevice(device_);
    }
    RaysiftScene new_scene() { return scenes_.emplace_back(raysiftNewScene(device_)); }
    /// A scene with copies of `scene`'s buffers, committed as `structure`.
    RaysiftScene committed(const Scene& scene, const char* structure, const char* params = nullptr) {
        RaysiftScene s = new_scene();
        raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, scene.positions.data(), sizeof(Vec3), scene.positions.size());
        raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, scene.indices.data(), 0, scene.indices.size());
        raysiftCommitScene(s, structure, params);
        return s;
    }
    /// Expects exactly one error since the last call, with `code`, a message naming `function`, on one line.
    void expect_error(RaysiftError code, const std::string& function) {
        ASSERT_EQ(log_.calls.size(), 1u) << "expected one error from " << function;
        EXPECT_EQ(log_.calls[0].first, code) << log_.calls[0].second;
        EXPECT_EQ(log_.calls[0].second.rfind(function + ": ", 0), 0u) << log_.calls[0].second;
        EXPECT_EQ(log_.calls[0].second.find('\n'), std::string::npos);
        EXPECT_EQ(raysiftGetDeviceError(device_), code);
        EXPECT_EQ(raysiftGetDeviceError(device_), RAYSIFT_ERROR_NONE);  // cleared
        log_.calls.clear();
    }
    void expect_no_error() {
        EXPECT_TRUE(log_.calls.empty()) << log_.calls[0].second;
        EXPECT_EQ(raysiftGetDeviceError(device_), RAYSIFT_ERROR_NONE);
    }

    RaysiftDevice device_ = nullptr;
    ErrorLog log_;
    std::vector<RaysiftScene> scenes_;
};

std::vector<RaysiftRay> random_rays(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-1.5f, 1.5f);
    std::vector<RaysiftRay> rays(n);
    for (auto& r : rays) r = {pos(rng), pos(rng), pos(rng), 0.0f, pos(rng), pos(rng), pos(rng), INFINITY};
    return rays;
}

std::span<const Ray> as_rays(const std::vector<RaysiftRay>& rays) {
    return {reinterpret_cast<const Ray*>(rays.data()), rays.size()};
}

bool same_hits(const std::vector<RaysiftHit>& a, const std::vector<Hit>& b) {
    return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Hit)) == 0;
}

/// One triangle in the plane z = `z` over the unit square's lower-right half, as a vertex array.
std::vector<float> triangle_at(float z) { return {0, 0, z, 1, 0, z, 1, 1, z}; }
constexpr uint32_t kOneTriangle[3] = {0, 1, 2};
/// A ray down the z axis through (0.75, 0.25), starting at z = 5.
constexpr RaysiftRay kDown = {0.75f, 0.25f, 5.0f, 0.0f, 0.0f, 0.0f, -1.0f, INFINITY};

TEST(CApiVersion, IsTheHeadersAndTheProjects) {
    EXPECT_EQ(raysiftGetVersion(), RAYSIFT_VERSION);
    EXPECT_EQ(std::string(raysiftGetVersionString()), std::to_string(RAYSIFT_VERSION_MAJOR) + "." +
                                                          std::to_string(RAYSIFT_VERSION_MINOR) + "." +
                                                          std::to_string(RAYSIFT_VERSION_PATCH));
}

TEST_F(CApi, ListsTheRegistrysStructures) {
    const auto& registry = accel_registry();
    ASSERT_EQ(raysiftGetStructureCount(device_), registry.size());
    for (size_t i = 0; i < registry.size(); ++i) EXPECT_EQ(raysiftGetStructureName(device_, i), registry[i].name);
    expect_no_error();
    EXPECT_EQ(raysiftGetStructureName(device_, registry.size()), nullptr);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftGetStructureName");
}

TEST_F(CApi, HitsAreTheCppApisForEveryStructure) {
    const Scene scene = test::random_triangles(300, 7);
    const std::vector<RaysiftRay> rays = random_rays(test::scaled(2000), 11);
    for (const AccelInfo& info : accel_registry()) {
        SCOPED_TRACE(info.name);
        RaysiftScene s = committed(scene, info.name.c_str(), "quality=high");
        expect_no_error();
        const auto accel = build_accel(info.name, scene, {.quality = Quality::high});
        std::vector<RaysiftHit> c_hits(rays.size());
        std::vector<Hit> cpp_hits(rays.size());
        raysiftIntersect(s, rays.data(), c_hits.data(), rays.size());
        accel->intersect(as_rays(rays), cpp_hits);
        EXPECT_TRUE(same_hits(c_hits, cpp_hits));
        EXPECT_GT(std::count_if(c_hits.begin(), c_hits.end(), [](const RaysiftHit& h) { return h.prim != RAYSIFT_INVALID_PRIM; }),
                  std::ptrdiff_t(rays.size() / 10));
        raysiftOccluded(s, rays.data(), c_hits.data(), rays.size());
        accel->occluded(as_rays(rays), cpp_hits);
        EXPECT_TRUE(same_hits(c_hits, cpp_hits));
        expect_no_error();
    }
}

TEST_F(CApi, HitsDoNotDependOnTheDevicesThreads) {
    const Scene scene = test::random_triangles(2000, 3);
    const std::vector<RaysiftRay> rays = random_rays(test::scaled(20000), 5);
    std::vector<RaysiftHit> two(rays.size()), one(rays.size());
    raysiftIntersect(committed(scene, "kdtree-sah"), rays.data(), two.data(), rays.size());
    RaysiftDevice single = raysiftNewDevice("threads=1");
    ASSERT_NE(single, nullptr);
    RaysiftScene s = raysiftNewScene(single);
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, scene.positions.data(), 0, scene.positions.size());
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, scene.indices.data(), 0, scene.indices.size());
    raysiftCommitScene(s, "kdtree-sah", nullptr);
    raysiftIntersect(s, rays.data(), one.data(), rays.size());
    EXPECT_EQ(raysiftGetDeviceError(single), RAYSIFT_ERROR_NONE);
    EXPECT_EQ(std::memcmp(one.data(), two.data(), one.size() * sizeof(RaysiftHit)), 0);
    raysiftReleaseScene(s);
    raysiftReleaseDevice(single);
}

TEST_F(CApi, SharedBuffersAreReadAtCommitNotCopiedBefore) {
    std::vector<float> vertices = triangle_at(1.0f);
    RaysiftScene s = new_scene();
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 0, 3);
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    for (size_t i = 2; i < 9; i += 3) vertices[i] = 2.0f;  // the triangle moves to z = 2 before the commit
    raysiftCommitScene(s, "bvh4", nullptr);
    RaysiftHit hit;
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_EQ(hit.prim, 0u);
    EXPECT_FLOAT_EQ(hit.t, 3.0f);
    // After the commit the structure holds its own copy: changes wait for the next commit.
    for (size_t i = 2; i < 9; i += 3) vertices[i] = 4.0f;
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_FLOAT_EQ(hit.t, 3.0f);
    raysiftCommitScene(s, "bvh4", nullptr);
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_FLOAT_EQ(hit.t, 1.0f);
    expect_no_error();
}

TEST_F(CApi, CopiedBuffersAreCopiedAtOnce) {
    std::vector<float> vertices = triangle_at(1.0f);
    RaysiftScene s = new_scene();
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 0, 3);
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    vertices.assign(9, std::nanf(""));  // the caller's memory is its own again
    raysiftCommitScene(s, "grid", nullptr);
    RaysiftHit hit;
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_FLOAT_EQ(hit.t, 4.0f);
    expect_no_error();
}

TEST_F(CApi, StridesSkipWhatLiesBetweenItems) {
    // Vertices of 16 bytes with a NaN in the fourth float, indices of 16 bytes with junk in the fourth.
    const float vertices[3][4] = {{0, 0, 1, NAN}, {1, 0, 1, NAN}, {1, 1, 1, NAN}};
    const uint32_t indices[1][4] = {{0, 1, 2, 0xDEADBEEF}};
    RaysiftScene s = new_scene();
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices, 16, 3);
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, indices, 16, 1);
    raysiftCommitScene(s, "bvh8", "quality=low");
    RaysiftHit hit;
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_EQ(hit.prim, 0u);
    EXPECT_FLOAT_EQ(hit.t, 4.0f);
    EXPECT_FLOAT_EQ(hit.u, 0.5f);  // (0.75, 0.25) = 0.25 v0 + 0.5 v1 + 0.25 v2
    EXPECT_FLOAT_EQ(hit.v, 0.25f);
    expect_no_error();
}

TEST_F(CApi, AnEmptySceneMissesEveryRay) {
    RaysiftScene s = new_scene();
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, nullptr, 0, 0);
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, nullptr, 0, 0);
    raysiftCommitScene(s, nullptr, nullptr);
    RaysiftHit hit{1.0f, 7, 1.0f, 1.0f};
    raysiftOccluded(s, &kDown, &hit, 1);
    EXPECT_EQ(hit.prim, RAYSIFT_INVALID_PRIM);
    EXPECT_EQ(hit.t, INFINITY);
    raysiftIntersect(s, nullptr, nullptr, 0);
    expect_no_error();
}

TEST_F(CApi, ScenesKeepTheirDeviceAlive) {
    const std::vector<float> vertices = triangle_at(1.0f);
    RaysiftDevice device = raysiftNewDevice(nullptr);
    RaysiftScene s = raysiftNewScene(device);
    raysiftRetainScene(s);
    raysiftReleaseScene(s);  // one reference left
    raysiftReleaseDevice(device);  // the scene's reference keeps it
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 0, 3);
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    raysiftCommitScene(s, "octree", "");
    RaysiftHit hit;
    raysiftIntersect(s, &kDown, &hit, 1);
    EXPECT_FLOAT_EQ(hit.t, 4.0f);
    EXPECT_EQ(raysiftGetDeviceError(device), RAYSIFT_ERROR_NONE);
    raysiftRetainDevice(device);
    raysiftReleaseScene(s);  // frees the scene, not the device
    EXPECT_EQ(raysiftGetDeviceError(device), RAYSIFT_ERROR_NONE);
    raysiftReleaseDevice(device);  // the last reference (leaks show under the sanitizer build)
}

TEST_F(CApi, BadBuffersAreReported) {
    const std::vector<float> vertices = triangle_at(1.0f);
    RaysiftScene s = new_scene();
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 8, 3);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSceneBuffer");
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, nullptr, 0, 1);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSharedSceneBuffer");
    raysiftSetSceneBuffer(s, static_cast<RaysiftBufferType>(7), vertices.data(), 0, 3);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSceneBuffer");
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), SIZE_MAX / 2, 3);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSharedSceneBuffer");
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, size_t(RAYSIFT_INVALID_PRIM));
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSharedSceneBuffer");
}

TEST_F(CApi, BadCommitsAreReportedAndLeaveTheSceneUncommitted) {
    std::vector<float> vertices = triangle_at(1.0f);
    const uint32_t out_of_range[3] = {0, 1, 3};
    RaysiftScene s = new_scene();
    raysiftCommitScene(s, "bvh8", nullptr);
    expect_error(RAYSIFT_ERROR_INVALID_OPERATION, "raysiftCommitScene");  // no buffers
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 0, 3);
    raysiftCommitScene(s, "bvh8", nullptr);
    expect_error(RAYSIFT_ERROR_INVALID_OPERATION, "raysiftCommitScene");  // no index buffer
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    raysiftCommitScene(s, "bvh8", nullptr);
    expect_no_error();

    RaysiftHit hit;
    const auto expect_uncommitted = [&] {
        hit = {1.0f, 0, 0.5f, 0.5f};
        raysiftIntersect(s, &kDown, &hit, 1);
        expect_error(RAYSIFT_ERROR_INVALID_OPERATION, "raysiftIntersect");
        EXPECT_EQ(hit.prim, RAYSIFT_INVALID_PRIM);  // written as a miss
        EXPECT_EQ(hit.t, INFINITY);
    };
    const struct {
        const char* structure;
        const char* params;
    } bad_commits[] = {
        {"no-such-structure", nullptr}, {"bvh8", "quality=extreme"}, {"bvh8", "no-such-key=1"},
        {"bvh8", "high"},               {"grid", "kernel=fast"},    {"bvh8", "=1"},
    };
    for (const auto& bad : bad_commits) {
        SCOPED_TRACE(std::string(bad.structure) + " " + (bad.params ? bad.params : ""));
        raysiftCommitScene(s, bad.structure, bad.params);
        expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftCommitScene");
        expect_uncommitted();
    }
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, out_of_range, 0, 1);
    raysiftCommitScene(s, "bvh8", nullptr);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftCommitScene");
    expect_uncommitted();
    raysiftSetSharedSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    for (float bad : {std::nanf(""), INFINITY}) {
        vertices[4] = bad;
        raysiftCommitScene(s, "bvh8", nullptr);
        expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftCommitScene");
        expect_uncommitted();
    }
}

TEST_F(CApi, BadTraceArgumentsAreReported) {
    const std::vector<float> vertices = triangle_at(1.0f);
    RaysiftScene s = new_scene();
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_VERTEX, vertices.data(), 0, 3);
    raysiftSetSceneBuffer(s, RAYSIFT_BUFFER_INDEX, kOneTriangle, 0, 1);
    raysiftCommitScene(s, "bvh8", nullptr);
    RaysiftHit hit{1.0f, 0, 0.5f, 0.5f};
    raysiftOccluded(s, nullptr, &hit, 1);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftOccluded");
    EXPECT_EQ(hit.prim, RAYSIFT_INVALID_PRIM);
    raysiftIntersect(s, &kDown, nullptr, 1);
    expect_error(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftIntersect");
    // An untraceable ray is no error: it misses.
    const RaysiftRay nan_ray = {NAN, 0, 0, 0, 0, 0, -1, INFINITY};
    raysiftIntersect(s, &nan_ray, &hit, 1);
    EXPECT_EQ(hit.prim, RAYSIFT_INVALID_PRIM);
    expect_no_error();
}

TEST(CApiErrors, WithoutADeviceGoToTheDevicelessFunction) {
    ErrorLog log;
    raysiftSetDeviceErrorFunction(nullptr, &ErrorLog::record, &log);
    const auto expect = [&](RaysiftError code, const std::string& function) {
        ASSERT_EQ(log.calls.size(), 1u) << function;
        EXPECT_EQ(log.calls[0].first, code);
        EXPECT_EQ(log.calls[0].second.rfind(function + ": ", 0), 0u) << log.calls[0].second;
        EXPECT_EQ(raysiftGetDeviceError(nullptr), code);
        EXPECT_EQ(raysiftGetDeviceError(nullptr), RAYSIFT_ERROR_NONE);
        log.calls.clear();
    };
    for (const char* config : {"threads=two", "threads=-1", "threads=5000", "threads", "cores=2"}) {
        EXPECT_EQ(raysiftNewDevice(config), nullptr) << config;
        expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftNewDevice");
    }
    EXPECT_EQ(raysiftNewScene(nullptr), nullptr);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftNewScene");
    RaysiftHit hit;
    raysiftIntersect(nullptr, &kDown, &hit, 1);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftIntersect");
    EXPECT_EQ(hit.prim, RAYSIFT_INVALID_PRIM);
    raysiftCommitScene(nullptr, "bvh8", nullptr);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftCommitScene");
    raysiftSetSceneBuffer(nullptr, RAYSIFT_BUFFER_VERTEX, nullptr, 0, 0);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftSetSceneBuffer");
    raysiftReleaseScene(nullptr);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftReleaseScene");
    raysiftRetainDevice(nullptr);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftRetainDevice");
    raysiftReleaseDevice(nullptr);
    expect(RAYSIFT_ERROR_INVALID_ARGUMENT, "raysiftReleaseDevice");
    raysiftSetDeviceErrorFunction(nullptr, nullptr, nullptr);
    EXPECT_EQ(raysiftNewDevice("nope"), nullptr);  // no function: only recorded
    EXPECT_TRUE(log.calls.empty());
    EXPECT_EQ(raysiftGetDeviceError(nullptr), RAYSIFT_ERROR_INVALID_ARGUMENT);
}

}  // namespace
}  // namespace raysift
