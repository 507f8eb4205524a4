// Linear BVH: sort by Morton code, split at the highest differing bit.
#include "raysift/accel/bvh/morton_builder.h"

#include <tbb/parallel_sort.h>

#include <bit>
#include <stdexcept>

#include "raysift/core/parallel.h"
#include "top_down_builder.h"

namespace raysift::bvh {
namespace {

using detail::PrimRef;
using detail::Split;

/// Spreads the low 10 bits of x to every third bit.
uint32_t spread_bits(uint32_t x) {
    x &= 0x3FFu;
    x = (x | (x << 16)) & 0x030000FFu;
    x = (x | (x << 8)) & 0x0300F00Fu;
    x = (x | (x << 4)) & 0x030C30C3u;
    x = (x | (x << 2)) & 0x09249249u;
    return x;
}

class MortonSplitRule {
public:
    MortonSplitRule(const MortonBuilder::Config& c, const std::vector<uint32_t>& codes) : config_(c), codes_(codes) {}

    Split split(std::span<PrimRef> refs, const BBox& box, const BBox& cbox) const {
        const size_t n = refs.size();
        const uint32_t first = codes_[refs.front().id], last = codes_[refs.back().id];
        size_t mid;
        if (first == last) {
            if (n <= config_.max_leaf) return {};
            mid = n / 2;  // equal codes: any split is as good
        } else {
            // The first reference whose code has the highest differing bit set.
            const uint32_t bit = 1u << (31 - std::countl_zero(first ^ last));
            size_t lo = 0, hi = n - 1;
            while (lo + 1 < hi) {
                const size_t m = (lo + hi) / 2;
                ((codes_[refs[m].id] & bit) ? hi : lo) = m;
            }
            mid = hi;
        }
        Split s = detail::measure_split(refs, mid);
        if (n <= config_.max_leaf) {
            const float leaf_cost = config_.costs.intersection * detail::leaf_blocks(n, config_.leaf_block);
            const float children = s.left.area() * detail::leaf_blocks(mid, config_.leaf_block) +
                                   s.right.area() * detail::leaf_blocks(n - mid, config_.leaf_block);
            const float split_cost = config_.costs.traversal + config_.costs.intersection * children / box.area();
            if (!(split_cost < leaf_cost)) return {};
        }
        return s;
    }

private:
    MortonBuilder::Config config_;
    const std::vector<uint32_t>& codes_;
};

}  // namespace

uint32_t morton_code(const Vec3& unit) {
    auto q = [](float f) { return static_cast<uint32_t>(std::clamp(f * 1024.0f, 0.0f, 1023.0f)); };
    return (spread_bits(q(unit.x)) << 2) | (spread_bits(q(unit.y)) << 1) | spread_bits(q(unit.z));
}

BinaryBvh MortonBuilder::build(const BuildInput& input, const Config& config) {
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("Morton builder: max_leaf and leaf_block must be at least 1");
    const size_t n = input.size();
    BBox cbox;
    for (const Vec3& c : input.centers) cbox.extend(c);
    const Vec3 d = cbox.diagonal();
    const Vec3 scale{d.x > 0 ? 1 / d.x : 0, d.y > 0 ? 1 / d.y : 0, d.z > 0 ? 1 / d.z : 0};
    std::vector<uint32_t> codes(n);
    std::vector<uint64_t> keys(n);  // code, then id: a total order, so the sort is deterministic
    parallel_for(n, 16384, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            codes[i] = morton_code((input.centers[i] - cbox.lo) * scale);
            keys[i] = (uint64_t(codes[i]) << 32) | i;
        }
    });
    tbb::parallel_sort(keys.begin(), keys.end());
    MortonSplitRule rule(config, codes);
    detail::TopDownBuilder builder(input, rule);
    std::vector<PrimRef> sorted(n);
    parallel_for(n, 16384, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) sorted[i] = builder.refs()[uint32_t(keys[i])];
    });
    builder.refs() = std::move(sorted);
    return builder.build();
}

}  // namespace raysift::bvh
