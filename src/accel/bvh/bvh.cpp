// The BVH family's options, builder dispatch and registry entries.
#include "accel/bvh/bvh.h"

#include <algorithm>
#include <memory>
#include <stdexcept>

#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/bvh2.h"
#include "accel/bvh/morton_builder.h"
#include "accel/bvh/presplit.h"
#include "accel/bvh/reinsertion.h"
#include "accel/bvh/spatial_split_builder.h"
#include "accel/bvh/sweep_sah_builder.h"
#include "accel/bvh/wide_bvh.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh {

const char* to_string(BuilderKind b) {
    switch (b) {
        case BuilderKind::morton:
            return "morton";
        case BuilderKind::binned:
            return "binned";
        case BuilderKind::sweep:
            return "sweep";
        case BuilderKind::sbvh:
            return "sbvh";
    }
    return "?";
}

namespace {

BuilderKind parse_builder(const AccelConfig& config, BuilderKind fallback) {
    const std::string b = config.choice("builder", to_string(fallback), {"morton", "binned", "sweep", "sbvh"});
    if (b == "morton") return BuilderKind::morton;
    if (b == "binned") return BuilderKind::binned;
    if (b == "sweep") return BuilderKind::sweep;
    return BuilderKind::sbvh;
}

}  // namespace

/// Pre-split references at `medium`: 5 % more than triangles. Dabrovic Sponza's primary rays took
/// 41 ms against 53 unsplit (10 %: 40, 20 %: 39), for about 4 % more memory (docs/bvh.md).
constexpr float kMediumPresplit = 0.05f;

BvhOptions parse_options(const AccelConfig& config, const BvhOptions& defaults) {
    config.require_known(
        {"builder", "max_leaf", "bins", "kernel", "reinsert", "split_budget", "split_alpha", "presplit"});
    BvhOptions o = defaults;
    switch (config.quality) {
        case Quality::low:
            o.builder = BuilderKind::morton;
            break;
        case Quality::medium:  // binned SAH over references with the largest triangles cut up first
            o.builder = BuilderKind::binned;
            o.presplit = kMediumPresplit;
            break;
        case Quality::high:  // the best trees: spatial splits, then reinsertion
            o.builder = BuilderKind::sbvh;
            o.reinsert = true;
            break;
    }
    o.builder = parse_builder(config, o.builder);
    o.reinsert = config.flag("reinsert", o.reinsert);
    o.split_budget = float(config.number("split_budget", o.split_budget, {0, 4}));
    o.split_alpha = float(config.number("split_alpha", o.split_alpha, {0, 1}));
    o.presplit = float(config.number("presplit", o.presplit, {0, 4}));
    o.max_leaf = uint32_t(config.whole_number("max_leaf", o.max_leaf, {1, 32}));
    o.bins = uint32_t(config.whole_number("bins", o.bins, {2, 256}));
    o.simd = config.simd_kernel();
    return o;
}

namespace {

BinaryBvh build_spatial_splits(const Scene& scene, const BvhOptions& options) {
    std::vector<Triangle> triangles(scene.size());
    parallel_for(scene.size(), 16384, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) triangles[i] = scene.triangle(i);
    });
    SpatialSplitBuilder::Config c;
    c.object_bins = c.spatial_bins = options.bins;
    c.max_leaf = options.max_leaf;
    c.leaf_block = options.leaf_block;
    c.alpha = options.split_alpha;
    c.split_budget = options.split_budget;
    return SpatialSplitBuilder::build(triangles, c);
}

/// The binned build over the references of presplit_triangles; leaves name scene triangles, each once.
BinaryBvh build_presplit(const Scene& scene, const BvhOptions& options) {
    BinaryBvh bvh = BinnedSahBuilder::build(presplit_triangles(scene, options.presplit),
                                            {options.bins, options.max_leaf, options.leaf_block, {}});
    parallel_for(bvh.nodes.size(), 4096, [&](size_t lo, size_t hi) {  // each leaf its own: any order
        for (size_t i = lo; i < hi; ++i) {
            Bvh2Node& node = bvh.nodes[i];
            if (!node.is_leaf()) continue;
            uint32_t* first = bvh.prims.data() + node.index;
            std::sort(first, first + node.count);  // two pieces of one triangle in a leaf: test it once
            node.count = uint32_t(std::unique(first, first + node.count) - first);
        }
    });
    return bvh;
}

BinaryBvh build_with_builder(const Scene& scene, const BvhOptions& options) {
    if (options.builder == BuilderKind::sbvh) return build_spatial_splits(scene, options);
    if (options.builder == BuilderKind::binned && options.presplit > 0) return build_presplit(scene, options);
    const std::vector<BBox> boxes = scene.triangle_bounds();
    const std::vector<Vec3> centers = scene.triangle_centroids();
    const BuildInput input{boxes, centers};
    switch (options.builder) {
        case BuilderKind::morton:
            return MortonBuilder::build(input, {options.max_leaf, options.leaf_block, {}});
        case BuilderKind::binned:
            return BinnedSahBuilder::build(input, {options.bins, options.max_leaf, options.leaf_block, {}});
        case BuilderKind::sweep:
            return SweepSahBuilder::build(input, {options.max_leaf, options.leaf_block, {}});
        case BuilderKind::sbvh:
            break;
    }
    throw std::logic_error("unknown builder");
}

}  // namespace

void add_builder_variants(AccelInfo& info) {
    info.add_variant("low", {.quality = Quality::low});    // Morton codes (LBVH)
    info.add_variant("high", {.quality = Quality::high});  // spatial splits, then reinsertion
}

BinaryBvh build_binary(const Scene& scene, const BvhOptions& options) {
    BinaryBvh bvh = build_with_builder(scene, options);
    if (options.reinsert) ReinsertionOptimizer::optimize(bvh);
    return bvh;
}

}  // namespace raysift::bvh

namespace raysift {

void register_bvh(std::vector<AccelInfo>& registry) {
    using namespace bvh;
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "bvh2",
                  .description = "binary BVH, 32-byte nodes, ordered robust single-ray traversal (quality: low Morton, "
                                 "medium binned SAH, high spatial splits and reinsertion)",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      BvhOptions defaults;
                      defaults.max_leaf = 4;
                      return std::make_unique<Bvh2>(scene, parse_options(config, defaults));
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_builder_variants(info);
    // The sweep builder is selected by name only; the binary tree shows it best (bvh4 and bvh8 collapse the same tree).
    info.add_variant("sweep", {.params = {{"builder", "sweep"}}});
    register_wide_bvh(registry);
}

}  // namespace raysift
