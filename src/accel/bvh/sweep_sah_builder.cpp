// Full sweep SAH: sort by centre per axis, cost every object partition.
#include "accel/bvh/sweep_sah_builder.h"

#include <tbb/parallel_sort.h>

#include <limits>
#include <stdexcept>

#include "top_down_builder.h"

namespace raysift::bvh {
namespace {

using detail::PrimRef;
using detail::Split;

/// Total order on centres along an axis (ids break ties), so any sort gives one order.
struct ByCenter {
    int axis;
    bool operator()(const PrimRef& a, const PrimRef& b) const {
        return a.center[axis] < b.center[axis] || (a.center[axis] == b.center[axis] && a.id < b.id);
    }
};

void sort_by(std::span<PrimRef> refs, int axis) {
    if (refs.size() > (1 << 15)) {
        tbb::parallel_sort(refs.begin(), refs.end(), ByCenter{axis});
    } else {
        std::sort(refs.begin(), refs.end(), ByCenter{axis});
    }
}

class SweepSplitRule {
public:
    explicit SweepSplitRule(const SweepSahBuilder::Config& c) : config_(c) {}

    Split split(std::span<PrimRef> refs, const BBox& box, const BBox& cbox) const {
        const size_t n = refs.size();
        std::vector<float> right_cost(n);
        int best_axis = -1;
        size_t best_mid = 0;
        float best_cost = std::numeric_limits<float>::infinity();
        int sorted_axis = -1;
        for (int a = 0; a < 3; ++a) {
            if (!(cbox.hi[a] > cbox.lo[a])) continue;
            sort_by(refs, a);
            sorted_axis = a;
            BBox acc;
            for (size_t i = n - 1; i > 0; --i) {
                acc.extend(refs[i].box);
                right_cost[i] = acc.area() * detail::leaf_blocks(n - i, config_.leaf_block);
            }
            acc = BBox();
            for (size_t i = 1; i < n; ++i) {  // refs[0, i) go left
                acc.extend(refs[i - 1].box);
                const float c = acc.area() * detail::leaf_blocks(i, config_.leaf_block) + right_cost[i];
                if (c < best_cost) best_cost = c, best_axis = a, best_mid = i;
            }
        }
        if (best_axis < 0) return n > config_.max_leaf ? detail::median_split(refs, cbox) : Split{};
        const float leaf_cost = config_.costs.intersection * detail::leaf_blocks(n, config_.leaf_block);
        const float split_cost = config_.costs.traversal + config_.costs.intersection * best_cost / box.area();
        if (n <= config_.max_leaf && !(split_cost < leaf_cost)) return {};
        if (best_axis != sorted_axis) sort_by(refs, best_axis);
        return detail::measure_split(refs, best_mid);
    }

private:
    SweepSahBuilder::Config config_;
};

}  // namespace

BinaryBvh SweepSahBuilder::build(const BuildInput& input, const Config& config) {
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("sweep SAH: max_leaf and leaf_block must be at least 1");
    SweepSplitRule rule(config);
    detail::TopDownBuilder builder(input, rule);
    return builder.build();
}

}  // namespace raysift::bvh
