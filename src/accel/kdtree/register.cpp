// The kd-tree entries of the registry and their parameters.
#include <memory>
#include <stdexcept>

#include "accel/kdtree/kdtree.h"
#include "accel/kdtree/packet.h"
#include "accel/kdtree/sah_builder.h"
#include "accel/kdtree/simple_builder.h"
#include "accel/kdtree/traversal.h"

namespace raysift {
namespace {

using kdtree::KdTree;

int max_depth(const AccelConfig& config, int fallback) {
    return int(config.whole_number("max_depth", fallback, {0, kdtree::kMaxDepth}));
}

kdtree::NodeOrder node_order(const AccelConfig& config) {
    return config.choice("layout", "depth-first", {"depth-first", "treelets"}) == "treelets"
               ? kdtree::NodeOrder::treelets
               : kdtree::NodeOrder::depth_first;
}

std::unique_ptr<Accel> make_sah(const Scene& scene, const AccelConfig& config) {
    config.require_known({"traversal_cost", "intersection_cost", "empty_bonus", "bad_refines", "max_depth", "kernel", "layout",
                          "deep_traversal_cost", "deep_depth"});
    kdtree::SahBuildConfig c;
    c.k_traversal = float(config.number("traversal_cost", c.k_traversal, {1e-3, 1e6}));
    c.k_traversal_deep = float(config.number("deep_traversal_cost", c.k_traversal_deep, {1e-3, 1e6}));
    c.deep_depth = int(config.whole_number("deep_depth", c.deep_depth, {0, kdtree::kMaxDepth + 1}));
    c.k_intersect = float(config.number("intersection_cost", c.k_intersect, {1e-3, 1e6}));
    // 1 would make a split with an empty side free, and splitting would never stop.
    c.empty_bonus = float(config.number("empty_bonus", c.empty_bonus, {0, 0.99}));
    c.max_bad_refines = int(config.whole_number("bad_refines", c.max_bad_refines, {0, 16}));
    c.max_depth = max_depth(config, c.max_depth);
    return std::make_unique<KdTree>(scene, kdtree::build_sah(scene, c), "kdtree-sah", c.k_traversal, c.k_intersect,
                                    config.simd_kernel(), node_order(config));
}

kdtree::SimpleBuildConfig::Axis split_axis(const AccelConfig& config) {
    return config.choice("axis", "largest", {"largest", "round-robin"}) == "largest"
               ? kdtree::SimpleBuildConfig::Axis::largest
               : kdtree::SimpleBuildConfig::Axis::round_robin;
}

std::unique_ptr<Accel> make_simple(const Scene& scene, const AccelConfig& config,
                                   kdtree::SimpleBuildConfig::Split split, const std::string& name) {
    config.require_known({"leaf_size", "max_depth", "axis", "kernel", "layout"});
    kdtree::SimpleBuildConfig c;
    c.split = split;
    c.leaf_size = uint32_t(config.whole_number("leaf_size", c.leaf_size, {1, 1 << 20}));
    c.max_depth = max_depth(config, c.max_depth);
    c.axis = split_axis(config);
    // The SAH cost figure of the simple trees uses the SAH builder's constants, so the two compare.
    const kdtree::SahBuildConfig sah;
    return std::make_unique<KdTree>(scene, kdtree::build_simple(scene, c), name, sah.k_traversal, sah.k_intersect,
                                    config.simd_kernel(), node_order(config));
}

/// One kd-tree entry: its packets exist where the packet kernel is compiled (AVX2), for either leaf kernel
/// (packets always test leaves in SIMD).
AccelInfo& add_kdtree(std::vector<AccelInfo>& registry, std::string name, std::string description,
                      AccelFactory factory) {
    AccelInfo& info = registry.emplace_back(AccelInfo{
        .name = std::move(name),
        .description = std::move(description),
        .factory = std::move(factory),
        .capabilities = {.counts_traversal = true, .has_packets = kdtree::kHavePackets, .has_frustum = true}});
    // The lane kernel has a 4-lane SSE form in every build, so the scalar test is always a distinct variant.
    info.add_variant("scalar", {.params = {{"kernel", "scalar"}}});
    return info;
}

/// A median or middle split tree: its split axis is a second variant.
void add_simple_kdtree(std::vector<AccelInfo>& registry, const std::string& name,
                       kdtree::SimpleBuildConfig::Split split, std::string description) {
    AccelInfo& info =
        add_kdtree(registry, name, std::move(description),
                   [name, split](const Scene& s, const AccelConfig& c) { return make_simple(s, c, split, name); });
    info.add_variant("round-robin", {.params = {{"axis", "round-robin"}}});
}

}  // namespace

void register_kdtree(std::vector<AccelInfo>& registry) {
    AccelInfo& sah = add_kdtree(registry, "kdtree-sah",
                                "kd-tree, Wald & Havran O(N log N) SAH build with perfect splits, 8-byte nodes", make_sah);
    // The same tree with its nodes in cache-line treelets: the suites check that it finds the same hits.
    sah.add_variant("treelets", {.params = {{"layout", "treelets"}}});
    add_simple_kdtree(registry, "kdtree-median", kdtree::SimpleBuildConfig::Split::median,
                      "kd-tree split at the median of the triangle centres (largest axis)");
    add_simple_kdtree(registry, "kdtree-middle", kdtree::SimpleBuildConfig::Split::middle,
                      "kd-tree split at the middle of the cell (largest axis)");
}

}  // namespace raysift
