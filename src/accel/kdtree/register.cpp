// The kd-tree entries of the registry and their parameters.
#include <cmath>
#include <memory>
#include <stdexcept>

#include "raysift/accel/kdtree/kdtree.h"
#include "raysift/accel/kdtree/sah_builder.h"
#include "raysift/accel/kdtree/simple_builder.h"
#include "raysift/accel/kdtree/traversal.h"

namespace raysift {
namespace {

using kdtree::KdTree;

/// A parameter that must be a whole number in [lo, hi].
int integer_param(const AccelConfig& config, const char* key, int fallback, int lo, int hi, const std::string& accel) {
    const double v = config.number(key, fallback);
    if (v != std::floor(v) || v < lo || v > hi)
        throw std::invalid_argument(accel + ": " + key + " must be a whole number in [" + std::to_string(lo) + ", " +
                                    std::to_string(hi) + "]");
    return int(v);
}

/// A parameter that must be a number in [lo, hi) (or [lo, hi] when closed).
float real_param(const AccelConfig& config, const char* key, float fallback, double lo, double hi,
                 const std::string& accel) {
    const double v = config.number(key, fallback);
    if (!(v >= lo && v < hi))
        throw std::invalid_argument(accel + ": " + key + " must be in [" + std::to_string(lo) + ", " +
                                    std::to_string(hi) + ")");
    return float(v);
}

/// The leaf test of single rays: kernel=simd (default) or kernel=scalar.
bool simd_leaves(const AccelConfig& config, const std::string& accel) {
    const auto it = config.params.find("kernel");
    if (it == config.params.end() || it->second == "simd") return true;
    if (it->second == "scalar") return false;
    throw std::invalid_argument(accel + ": kernel must be simd or scalar, not '" + it->second + "'");
}

std::unique_ptr<Accel> make_sah(const Scene& scene, const AccelConfig& config) {
    const std::string name = "kdtree-sah";
    config.require_known({"traversal_cost", "intersection_cost", "empty_bonus", "bad_refines", "max_depth", "kernel"},
                         name);
    kdtree::SahBuildConfig c;
    c.k_traversal = real_param(config, "traversal_cost", c.k_traversal, 1e-3, 1e6, name);
    c.k_intersect = real_param(config, "intersection_cost", c.k_intersect, 1e-3, 1e6, name);
    c.empty_bonus = real_param(config, "empty_bonus", c.empty_bonus, 0.0, 1.0, name);
    c.max_bad_refines = integer_param(config, "bad_refines", c.max_bad_refines, 0, 16, name);
    c.max_depth = integer_param(config, "max_depth", c.max_depth, 0, kdtree::kMaxDepth, name);
    return std::make_unique<KdTree>(scene, kdtree::build_sah(scene, c), name, c.k_traversal, c.k_intersect,
                                    simd_leaves(config, name));
}

std::unique_ptr<Accel> make_simple(const Scene& scene, const AccelConfig& config,
                                   kdtree::SimpleBuildConfig::Split split, const std::string& name) {
    config.require_known({"leaf_size", "max_depth", "axis"}, name);
    kdtree::SimpleBuildConfig c;
    c.split = split;
    c.leaf_size = uint32_t(integer_param(config, "leaf_size", int(c.leaf_size), 1, 1 << 20, name));
    c.max_depth = integer_param(config, "max_depth", c.max_depth, 0, kdtree::kMaxDepth, name);
    if (auto it = config.params.find("axis"); it != config.params.end()) {
        if (it->second == "largest") {
            c.axis = kdtree::SimpleBuildConfig::Axis::largest;
        } else if (it->second == "round-robin") {
            c.axis = kdtree::SimpleBuildConfig::Axis::round_robin;
        } else {
            throw std::invalid_argument(name + ": axis must be largest or round-robin, not '" + it->second + "'");
        }
    }
    // The SAH cost figure of the simple trees uses the SAH builder's constants, so the two compare.
    const kdtree::SahBuildConfig sah;
    return std::make_unique<KdTree>(scene, kdtree::build_simple(scene, c), name, sah.k_traversal, sah.k_intersect);
}

}  // namespace

void register_kdtree(std::vector<AccelInfo>& registry) {
    registry.push_back({"kdtree-sah", "kd-tree, Wald & Havran O(N log N) SAH build with perfect splits, 8-byte nodes",
                        make_sah, false, true});
    registry.push_back({"kdtree-median", "kd-tree split at the median of the triangle centres (largest axis)",
                        [](const Scene& s, const AccelConfig& c) {
                            return make_simple(s, c, kdtree::SimpleBuildConfig::Split::median, "kdtree-median");
                        },
                        false, true});
    registry.push_back({"kdtree-middle", "kd-tree split at the middle of the cell (largest axis)",
                        [](const Scene& s, const AccelConfig& c) {
                            return make_simple(s, c, kdtree::SimpleBuildConfig::Split::middle, "kdtree-middle");
                        },
                        false, true});
}

}  // namespace raysift
