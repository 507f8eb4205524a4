// Median and middle split kd-tree builders.
#include "accel/kdtree/simple_builder.h"

#include <algorithm>
#include <cmath>

#include "accel/kdtree/traversal.h"
#include "core/parallel_invoke.h"

namespace raysift::kdtree {

int default_max_depth(size_t n) {
    const int d = int(8 + 1.3 * std::log2(double(std::max<size_t>(n, 1))));
    return std::clamp(d, 1, kMaxDepth);
}

namespace {

/// Subtrees with more triangles than this are built as parallel tasks.
constexpr size_t kParallelTriangles = 8192;

class SimpleBuilder {
public:
    SimpleBuilder(const Scene& scene, const SimpleBuildConfig& config) : config_(config) {
        boxes_ = scene.triangle_bounds();
        max_depth_ = config.max_depth > 0 ? std::min(config.max_depth, kMaxDepth) : default_max_depth(scene.size());
    }

    KdLayout build() {
        std::vector<uint32_t> tris;
        BBox root;
        for (uint32_t i = 0; i < boxes_.size(); ++i) {
            if (!is_finite(boxes_[i].lo) || !is_finite(boxes_[i].hi)) continue;
            tris.push_back(i);
            root.extend(boxes_[i]);
        }
        KdLayout out;
        if (tris.empty()) return out;
        out.bounds = root;
        const double allowance = std::max(1.0, config_.reference_budget) * double(tris.size());
        build_node(std::move(tris), root, 0, allowance, out, 0);
        return out;
    }

private:
    /// The split position on `axis` for these triangles in `cell`.
    float split_position(const std::vector<uint32_t>& tris, const BBox& cell, int axis) const {
        const float middle = 0.5f * (cell.lo[axis] + cell.hi[axis]);
        if (config_.split == SimpleBuildConfig::Split::middle) return middle;
        std::vector<float> centres(tris.size());
        for (size_t i = 0; i < tris.size(); ++i) {
            const BBox b = intersection(boxes_[tris[i]], cell);
            centres[i] = 0.5f * (b.lo[axis] + b.hi[axis]);
        }
        auto mid = centres.begin() + centres.size() / 2;
        std::nth_element(centres.begin(), mid, centres.end());
        const float median = *mid;
        // A median on the cell's face would give an empty, flat child.
        return (median > cell.lo[axis] && median < cell.hi[axis]) ? median : middle;
    }

    int choose_axis(const BBox& cell, int depth) const {
        if (config_.axis == SimpleBuildConfig::Axis::round_robin) {
            for (int k = 0; k < 3; ++k) {
                int axis = (depth + k) % 3;
                if (cell.hi[axis] > cell.lo[axis]) return axis;
            }
            return depth % 3;
        }
        return cell.largest_axis();
    }

    /// `allowance`: the references this subtree may hold (the reference budget's share).
    void build_node(std::vector<uint32_t> tris, const BBox& cell, int depth, double allowance, KdLayout& out,
                    uint32_t slot) {
        const int axis = choose_axis(cell, depth);
        if (tris.size() <= config_.leaf_size || depth >= max_depth_ || !(cell.hi[axis] > cell.lo[axis])) {
            out.set_leaf(slot, tris.data(), tris.size());
            return;
        }
        const float split = split_position(tris, cell, axis);
        std::vector<uint32_t> left, right;
        for (uint32_t t : tris) {
            // Closed cells: a triangle touching the plane belongs to both sides.
            if (boxes_[t].lo[axis] <= split) left.push_back(t);
            if (boxes_[t].hi[axis] >= split) right.push_back(t);
        }
        // A split that leaves nine in ten triangles on both sides separates
        // almost nothing and only duplicates references: large triangles
        // spanning the cell would otherwise double the tree at every level.
        // The reference budget (SimpleBuildConfig::reference_budget) must hold the split too.
        const size_t total = left.size() + right.size();
        if (total > tris.size() + tris.size() * 9 / 10 || double(total) > allowance) {
            out.set_leaf(slot, tris.data(), tris.size());
            return;
        }
        const size_t n = tris.size();
        tris = {};
        BBox lcell = cell, rcell = cell;
        lcell.hi[axis] = split;
        rcell.lo[axis] = split;
        const double lshare = allowance * double(left.size()) / double(total), rshare = allowance - lshare;
        const uint32_t c = out.set_inner(slot, axis, split);
        if (n > kParallelTriangles) {
            KdLayout lsub, rsub;
            parallel_invoke([&] { build_node(std::move(left), lcell, depth + 1, lshare, lsub, 0); },
                            [&] { build_node(std::move(right), rcell, depth + 1, rshare, rsub, 0); });
            out.place(c, lsub);
            out.place(c + 1, rsub);
        } else {
            build_node(std::move(left), lcell, depth + 1, lshare, out, c);
            build_node(std::move(right), rcell, depth + 1, rshare, out, c + 1);
        }
    }

    SimpleBuildConfig config_;
    std::vector<BBox> boxes_;
    int max_depth_;
};

}  // namespace

KdLayout build_simple(const Scene& scene, const SimpleBuildConfig& config) {
    return SimpleBuilder(scene, config).build();
}

}  // namespace raysift::kdtree
