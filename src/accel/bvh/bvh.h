// The BVH family in the registry: bvh2 (binary, 32-byte nodes), bvh4 and
// bvh8 (collapsed from it, SIMD node and triangle tests). Each takes
// --quality (low: Morton / LBVH, medium: binned SAH, high: spatial splits
// and reinsertion) and these --param keys:
//   builder=morton|binned|sweep|sbvh  overrides the preset's builder
//   reinsert=on|off              the reinsertion optimiser after the build (on at high)
//   split_budget=F               sbvh: at most F extra references per triangle (0..4)
//   split_alpha=F                sbvh: overlap (share of the root's area) above which spatial splits are tried
//   max_leaf=N                   largest leaf (1..32)
//   bins=N                       bins of the binned and sbvh builders (2..256)
//   kernel=simd|scalar           the SIMD kernels or the plain scalar path (bvh4/bvh8)
#pragma once

#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/bvh/binary_bvh.h"

namespace raysift::bvh {

enum class BuilderKind { morton, binned, sweep, sbvh };
const char* to_string(BuilderKind b);

struct BvhOptions {
    BuilderKind builder = BuilderKind::binned;
    uint32_t max_leaf = 8;
    uint32_t bins = 32;
    uint32_t leaf_block = 1;    ///< primitives a leaf tests at once (SIMD width of the leaf test)
    float split_budget = 0.3f;  ///< sbvh: extra references per triangle at most
    /// sbvh: overlap (share of the root's area) that triggers spatial splits; 1e-4 measured the
    /// SAH of the paper's 1e-5 on the Sponzas and the Bunny at about half the build time.
    float split_alpha = 1e-4f;
    /// binned: extra references cut from large triangles before the build (presplit.h), a share of the
    /// triangle count; 0 is off.
    float presplit = 0.0f;
    bool reinsert = false;  ///< run the reinsertion optimiser on the binary tree
    bool simd = true;
};

/// The options from a config; throws std::invalid_argument on an unknown key or bad value.
BvhOptions parse_options(const AccelConfig& config, const BvhOptions& defaults);

/// The registry variants every BVH has: the low and high quality presets (their builders).
void add_builder_variants(AccelInfo& info);

/// Builds the binary tree over the scene's triangles with the chosen builder.
BinaryBvh build_binary(const Scene& scene, const BvhOptions& options);

}  // namespace raysift::bvh

namespace raysift {

/// Adds bvh2, bvh4 and bvh8 to the registry.
void register_bvh(std::vector<AccelInfo>& registry);

}  // namespace raysift
