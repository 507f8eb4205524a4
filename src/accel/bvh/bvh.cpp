// The BVH family's options, builder dispatch and registry entries.
#include "raysift/accel/bvh/bvh.h"

#include <memory>
#include <stdexcept>

#include "raysift/accel/bvh/binned_sah_builder.h"
#include "raysift/accel/bvh/bvh2.h"
#include "raysift/accel/bvh/morton_builder.h"
#include "raysift/accel/bvh/sweep_sah_builder.h"
#include "raysift/accel/bvh/wide_bvh.h"

namespace raysift::bvh {

const char* to_string(BuilderKind b) {
    switch (b) {
        case BuilderKind::morton:
            return "morton";
        case BuilderKind::binned:
            return "binned";
        case BuilderKind::sweep:
            return "sweep";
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

std::string text_param(const AccelConfig& config, const char* key, const std::string& fallback) {
    auto it = config.params.find(key);
    return it == config.params.end() ? fallback : it->second;
}

}  // namespace

BvhOptions parse_options(const AccelConfig& config, const std::string& accel, const BvhOptions& defaults) {
    config.require_known({"builder", "max_leaf", "bins", "kernel"}, accel);
    BvhOptions o = defaults;
    switch (config.quality) {
        case Quality::low:
            o.builder = BuilderKind::morton;
            break;
        case Quality::medium:
            o.builder = BuilderKind::binned;
            break;
        case Quality::high:
            o.builder = BuilderKind::sweep;
            break;
    }
    const std::string builder = text_param(config, "builder", to_string(o.builder));
    if (builder == "morton") {
        o.builder = BuilderKind::morton;
    } else if (builder == "binned") {
        o.builder = BuilderKind::binned;
    } else if (builder == "sweep") {
        o.builder = BuilderKind::sweep;
    } else {
        throw std::invalid_argument(accel + ": unknown builder '" + builder + "' (expected morton, binned or sweep)");
    }
    o.max_leaf = integer_param(config, accel, "max_leaf", o.max_leaf, 1, 32);
    o.bins = integer_param(config, accel, "bins", o.bins, 2, 256);
    const std::string kernel = text_param(config, "kernel", "simd");
    if (kernel != "simd" && kernel != "scalar")
        throw std::invalid_argument(accel + ": unknown kernel '" + kernel + "' (expected simd or scalar)");
    o.simd = kernel == "simd";
    return o;
}

BinaryBvh build_binary(const Scene& scene, const BvhOptions& options) {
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
    }
    throw std::logic_error("unknown builder");
}

}  // namespace raysift::bvh

namespace raysift {

void register_bvh(std::vector<AccelInfo>& registry) {
    using namespace bvh;
    registry.push_back({"bvh2",
                        "binary BVH, 32-byte nodes, ordered robust single-ray traversal (quality: low Morton, "
                        "medium binned SAH, high sweep SAH)",
                        [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                            BvhOptions defaults;
                            defaults.max_leaf = 4;
                            return std::make_unique<Bvh2>(scene, parse_options(config, "bvh2", defaults));
                        },
                        /*reference=*/false, /*watertight=*/true});
    register_wide_bvh(registry);
}

}  // namespace raysift
