// Whole-tree figures of a BinaryBvh: depth, leaves and SAH cost.
#include "accel/bvh/binary_bvh.h"

#include <algorithm>

namespace raysift::bvh {

uint32_t BinaryBvh::depth() const {
    if (nodes.empty()) return 0;
    uint32_t best = 0;
    std::vector<std::pair<uint32_t, uint32_t>> stack{{0, 1}};
    while (!stack.empty()) {
        auto [i, d] = stack.back();
        stack.pop_back();
        best = std::max(best, d);
        if (!nodes[i].is_leaf()) {
            stack.push_back({nodes[i].index, d + 1});
            stack.push_back({nodes[i].index + 1, d + 1});
        }
    }
    return best;
}

size_t BinaryBvh::leaf_count() const {
    return size_t(std::count_if(nodes.begin(), nodes.end(), [](const Bvh2Node& n) { return n.is_leaf(); }));
}

double BinaryBvh::sah_cost(const SahCosts& costs) const {
    if (nodes.empty()) return 0.0;
    double sum = 0;
    for (const Bvh2Node& n : nodes)
        sum += double(n.bbox().area()) * (n.is_leaf() ? costs.intersection * n.count : costs.traversal);
    const double root = nodes[0].bbox().area();
    return root > 0 ? sum / root : 0.0;
}

int BinaryBvh::open_largest_children(uint32_t bin, int width, uint32_t* kids) const {
    int count = 2;
    kids[0] = nodes[bin].index;
    kids[1] = kids[0] + 1;
    while (count < width) {
        int best = -1;
        float best_area = -1;
        for (int j = 0; j < count; ++j) {
            const Bvh2Node& k = nodes[kids[j]];
            if (!k.is_leaf() && k.bbox().area() > best_area) best = j, best_area = k.bbox().area();
        }
        if (best < 0) break;
        const uint32_t first = nodes[kids[best]].index;
        kids[best] = first;
        kids[count++] = first + 1;
    }
    return count;
}

}  // namespace raysift::bvh
