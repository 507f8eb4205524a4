// Helpers shared by the test files: where the shared scenes are, how much
// to sample (RAYSIFT_TEST_SCALE shrinks ray counts for the sanitizer build),
// and random scenes and rays with a fixed seed.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <ostream>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/accel/agreement.h"
#include "raysift/accel/brute_force.h"
#include "raysift/geometry/scene.h"

namespace raysift::test {

/// One configuration the registry offers: a structure and one of its
/// variants. The suites that cover every configuration are parameterised
/// over these (registry_variants()).
struct RegistryVariant {
    const AccelInfo* info;
    const AccelVariant* variant;

    bool is_default() const { return variant == &info->variants.front(); }
    std::unique_ptr<Accel> build(const Scene& scene) const { return build_accel(info->name, scene, variant->config); }
    /// "bvh8" for a default configuration, "bvh8/scalar" for another.
    std::string label() const { return is_default() ? info->name : info->name + "/" + variant->name; }
};

/// Every (structure, variant) pair of the registry, in display order.
inline std::vector<RegistryVariant> registry_variants() {
    std::vector<RegistryVariant> all;
    for (const auto& info : accel_registry())
        for (const auto& variant : info.variants) all.push_back({&info, &variant});
    return all;
}

/// How GoogleTest prints the parameter.
inline void PrintTo(const RegistryVariant& v, std::ostream* os) {
    *os << v.label();
}

/// The pair as a GoogleTest parameter name: the label with non-alphanumerics
/// turned into '_' ("grid-irregular" -> "grid_irregular", "bvh8/scalar" -> "bvh8_scalar").
inline std::string variant_param_name(const ::testing::TestParamInfo<RegistryVariant>& info) {
    std::string s = info.param.label();
    for (char& ch : s)
        if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
    return s;
}

/// Multiplier for ray and triangle counts: 1 normally, less under sanitizers.
inline double test_scale() {
    const char* s = std::getenv("RAYSIFT_TEST_SCALE");
    double v = s ? std::atof(s) : 1.0;
    return v > 0 ? v : 1.0;
}
inline size_t scaled(size_t n) { return std::max<size_t>(1, size_t(double(n) * test_scale())); }

/// The path of a file under the shared scenes folder (RAYSIFT_SCENES overrides
/// the configured one), or "" when it is absent: callers GTEST_SKIP then.
inline std::string shared_scene_path(const std::string& relative) {
    const char* env = std::getenv("RAYSIFT_SCENES");
    std::filesystem::path dir = env ? env : RAYSIFT_SCENES_DIR;
    auto p = dir / relative;
    return std::filesystem::exists(p) ? p.string() : std::string();
}

#define RAYSIFT_REQUIRE_SHARED_SCENE(var, relative)                                      \
    const std::string var = ::raysift::test::shared_scene_path(relative);                \
    if (var.empty()) GTEST_SKIP() << "shared scene " << (relative) << " is not present"

/// A fresh folder per test under the system's temporary folder, removed afterwards.
class TempDir {
public:
    TempDir() {
        static std::atomic<int> counter{0};
        dir_ = std::filesystem::temp_directory_path() /
               ("raysift-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
        std::filesystem::create_directories(dir_);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(dir_, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;

    std::string path(const std::string& name) const { return (dir_ / name).string(); }
    /// Writes `bytes` to the file `name` in the folder; returns its path.
    std::string write(const std::string& name, const std::string& bytes) const {
        std::ofstream(path(name), std::ios::binary) << bytes;
        return path(name);
    }

private:
    std::filesystem::path dir_;
};

/// n random triangles in [lo, hi]^3, each with edges up to `size`.
inline Scene random_triangles(size_t n, uint32_t seed, float lo = -1, float hi = 1, float size = 0.3f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(lo, hi), off(-size, size);
    Scene s;
    s.name = "random";
    for (size_t i = 0; i < n; ++i) {
        Vec3 c{pos(rng), pos(rng), pos(rng)};
        s.add_triangle(c + Vec3{off(rng), off(rng), off(rng)}, c + Vec3{off(rng), off(rng), off(rng)},
                       c + Vec3{off(rng), off(rng), off(rng)});
    }
    return s;
}

/// Shadow rays from the closest hits (just before them) towards one point
/// above the scene; a ray that missed keeps its origin (and hits nothing).
inline std::vector<Ray> shadow_rays_to_point_light(const Scene& s, std::span<const Ray> primary,
                                                    std::span<const Hit> hits) {
    const BBox b = s.bounds();
    const Vec3 light = b.center() + Vec3{0.1f, 0.45f, 0.2f} * length(b.diagonal());
    std::vector<Ray> rays;
    for (size_t i = 0; i < primary.size(); ++i) {
        const Vec3 p = hits[i].is_hit() ? primary[i].at(hits[i].t * 0.9999f) : primary[i].org;
        rays.push_back({p, 1e-4f, light - p, 1.0f});
    }
    return rays;
}

/// A ray and a hit in full precision, for failure messages.
inline std::string describe(const Ray& r) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "org (%.9g, %.9g, %.9g) dir (%.9g, %.9g, %.9g) window [%.9g, %.9g]", r.org.x,
                  r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z, r.tmin, r.tmax);
    return buf;
}

inline std::string describe(const Hit& h) {
    if (!h.is_hit()) return "miss";
    char buf[128];
    std::snprintf(buf, sizeof buf, "prim %u at t = %.9g (u %.6g, v %.6g)", h.prim, h.t, h.u, h.v);
    return buf;
}

/// Expects `accel` to give brute force's answers on every ray, closest and any hit.
inline void expect_agrees_with_brute_force(const Accel& accel, const Scene& scene, std::span<const Ray> rays,
                                    const std::string& what) {
    BruteForce reference(scene);
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> want(rays.size()), got(rays.size());
        reference.trace(q, rays, want);
        accel.trace(q, rays, got);
        const Agreement a = compare_hits(got, want, q);
        EXPECT_EQ(a.agree, a.rays) << what << (q == Query::closest ? " closest" : " any") << ": only ours "
                                   << a.only_a_hits << ", only brute force " << a.only_b_hits << ", t differs "
                                   << a.t_differs;
    }
}

}  // namespace raysift::test
