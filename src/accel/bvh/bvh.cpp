// The BVH family's options, builder dispatch and registry entries.
#include "raysift/accel/bvh/bvh.h"

#include <memory>
#include <stdexcept>

#include "raysift/accel/bvh/binned_sah_builder.h"
#include "raysift/accel/bvh/bvh2.h"
#include "raysift/accel/bvh/morton_builder.h"
#include "raysift/accel/bvh/reinsertion.h"
#include "raysift/accel/bvh/spatial_split_builder.h"
#include "raysift/accel/bvh/sweep_sah_builder.h"
#include "raysift/accel/bvh/wide_bvh.h"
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

uint32_t integer_param(const AccelConfig& config, const std::string& accel, const char* key, uint32_t fallback,
                       uint32_t lo, uint32_t hi) {
    const double v = config.number(key, fallback);
    if (v != double(uint32_t(v)) || v < lo || v > hi)
        throw std::invalid_argument(accel + ": " + key + " must be an integer in [" + std::to_string(lo) + ", " +
                                    std::to_string(hi) + "]");
    return uint32_t(v);
}

float real_param(const AccelConfig& config, const std::string& accel, const char* key, float fallback, float lo,
                 float hi) {
    const double v = config.number(key, fallback);
    if (!(v >= lo && v <= hi))
        throw std::invalid_argument(accel + ": " + key + " must be a number in [" + std::to_string(lo) + ", " +
                                    std::to_string(hi) + "]");
    return float(v);
}

std::string text_param(const AccelConfig& config, const char* key, const std::string& fallback) {
    auto it = config.params.find(key);
    return it == config.params.end() ? fallback : it->second;
}

}  // namespace

BvhOptions parse_options(const AccelConfig& config, const std::string& accel, const BvhOptions& defaults) {
    config.require_known({"builder", "max_leaf", "bins", "kernel", "reinsert", "split_budget", "split_alpha"}, accel);
    BvhOptions o = defaults;
    switch (config.quality) {
        case Quality::low:
            o.builder = BuilderKind::morton;
            break;
        case Quality::medium:
            o.builder = BuilderKind::binned;
            break;
        case Quality::high:  // the best trees: spatial splits, then reinsertion
            o.builder = BuilderKind::sbvh;
            o.reinsert = true;
            break;
    }
    const std::string builder = text_param(config, "builder", to_string(o.builder));
    if (builder == "morton") {
        o.builder = BuilderKind::morton;
    } else if (builder == "binned") {
        o.builder = BuilderKind::binned;
    } else if (builder == "sweep") {
        o.builder = BuilderKind::sweep;
    } else if (builder == "sbvh") {
        o.builder = BuilderKind::sbvh;
    } else {
        throw std::invalid_argument(accel + ": unknown builder '" + builder +
                                    "' (expected morton, binned, sweep or sbvh)");
    }
    o.reinsert = integer_param(config, accel, "reinsert", o.reinsert ? 1 : 0, 0, 1) == 1;
    o.split_budget = real_param(config, accel, "split_budget", o.split_budget, 0.0f, 4.0f);
    o.split_alpha = real_param(config, accel, "split_alpha", o.split_alpha, 0.0f, 1.0f);
    o.max_leaf = integer_param(config, accel, "max_leaf", o.max_leaf, 1, 32);
    o.bins = integer_param(config, accel, "bins", o.bins, 2, 256);
    const std::string kernel = text_param(config, "kernel", "simd");
    if (kernel != "simd" && kernel != "scalar")
        throw std::invalid_argument(accel + ": unknown kernel '" + kernel + "' (expected simd or scalar)");
    o.simd = kernel == "simd";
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

BinaryBvh build_with_builder(const Scene& scene, const BvhOptions& options) {
    if (options.builder == BuilderKind::sbvh) return build_spatial_splits(scene, options);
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

BinaryBvh build_binary(const Scene& scene, const BvhOptions& options) {
    BinaryBvh bvh = build_with_builder(scene, options);
    if (options.reinsert) ReinsertionOptimizer::optimize(bvh);
    return bvh;
}

}  // namespace raysift::bvh

namespace raysift {

void register_bvh(std::vector<AccelInfo>& registry) {
    using namespace bvh;
    registry.push_back({"bvh2",
                        "binary BVH, 32-byte nodes, ordered robust single-ray traversal (quality: low Morton, "
                        "medium binned SAH, high spatial splits and reinsertion)",
                        [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                            BvhOptions defaults;
                            defaults.max_leaf = 4;
                            return std::make_unique<Bvh2>(scene, parse_options(config, "bvh2", defaults));
                        },
                        /*reference=*/false, /*watertight=*/true});
    register_wide_bvh(registry);
}

}  // namespace raysift
