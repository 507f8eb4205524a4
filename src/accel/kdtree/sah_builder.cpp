// Wald & Havran's O(N log N) SAH kd-tree builder with perfect splits.
#include "accel/kdtree/sah_builder.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "accel/kdtree/clip.h"
#include "accel/kdtree/simple_builder.h"
#include "accel/kdtree/traversal.h"
#include "core/parallel_invoke.h"

namespace raysift::kdtree {
namespace {

/// At one position ends sort before planar events before starts, so the sweep
/// sees a triangle leave the left side before others join it (Wald & Havran, 4.2).
enum EventType : uint32_t { kEnd = 0, kPlanar = 1, kStart = 2 };

struct Event {
    float pos;
    uint32_t key;  ///< triangle << 2 | type
    uint32_t tri() const { return key >> 2; }
    uint32_t type() const { return key & 3u; }
};

/// A total order (position, type, triangle), so every sort gives one result.
inline bool operator<(const Event& a, const Event& b) {
    if (a.pos != b.pos) return a.pos < b.pos;
    if (a.type() != b.type()) return a.type() < b.type();
    return a.key < b.key;
}

using EventLists = std::array<std::vector<Event>, 3>;

struct NodeInput {
    EventLists events;
    BBox cell;
    uint32_t count = 0;  ///< triangles in the cell
    int depth = 0;
    int bad_refines = 0;
    double allowance = 0;  ///< references the subtree may hold: its share of the reference budget
};

struct Split {
    int axis = -1;
    float pos = 0;
    bool planar_left = true;
    float cost = INFINITY;
    uint32_t references = 0;  ///< triangles on the left plus on the right, before clipping
};

enum Side : uint8_t { kBoth = 0, kLeft = 1, kRight = 2, kBothListed = 3 };

/// Subtrees with more triangles than this are built as parallel tasks.
constexpr uint32_t kParallelTriangles = 4096;

void add_events(EventLists& lists, uint32_t tri, const BBox& b) {
    for (int k = 0; k < 3; ++k) {
        if (b.lo[k] == b.hi[k]) {
            lists[k].push_back({b.lo[k], (tri << 2) | kPlanar});
        } else {
            lists[k].push_back({b.lo[k], (tri << 2) | kStart});
            lists[k].push_back({b.hi[k], (tri << 2) | kEnd});
        }
    }
}

class SahBuilder {
public:
    SahBuilder(const Scene& scene, const SahBuildConfig& config) : config_(config) {
        triangles_.resize(scene.size());
        for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
        max_depth_ = config.max_depth > 0 ? std::min(config.max_depth, kMaxDepth) : default_max_depth(scene.size());
    }

    KdLayout build() {
        NodeInput root;
        for (uint32_t i = 0; i < triangles_.size(); ++i) {
            const BBox b = triangles_[i].bbox();
            if (!is_finite(b.lo) || !is_finite(b.hi)) continue;
            add_events(root.events, i, b);
            root.cell.extend(b);
            ++root.count;
        }
        KdLayout out;
        if (root.count == 0) return out;
        for (auto& list : root.events) tbb::parallel_sort(list.begin(), list.end());
        const Vec3 d = root.cell.diagonal();
        min_cell_extent_ = config_.min_cell_fraction * std::max({d.x, d.y, d.z});
        out.bounds = root.cell;
        root.allowance = std::max(1.0, double(config_.reference_budget)) * double(root.count);
        build_node(std::move(root), out, 0);
        return out;
    }

private:
    float cost(float k_t, float p_left, float p_right, uint32_t n_left, uint32_t n_right) const {
        const float c = k_t + config_.k_intersect * (p_left * float(n_left) + p_right * float(n_right));
        return (n_left == 0 || n_right == 0) ? c * (1.0f - config_.empty_bonus) : c;
    }

    /// Sweeps one axis's sorted list (Wald & Havran, algorithm 4.2).
    Split find_split_on_axis(const NodeInput& node, int k, float inv_area) const {
        Split best;
        const Vec3 d = node.cell.diagonal();
        const float lo = node.cell.lo[k], hi = node.cell.hi[k];
        if (!(hi > lo)) return best;
        const int a1 = (k + 1) % 3, a2 = (k + 2) % 3;
        const float cross = d[a1] * d[a2], perimeter = d[a1] + d[a2];
        const auto& events = node.events[k];
        const float k_t = node.depth >= config_.deep_depth ? config_.k_traversal_deep : config_.k_traversal;
        uint32_t n_left = 0, n_right = node.count;
        for (size_t i = 0; i < events.size();) {
            const float p = events[i].pos;
            uint32_t ending = 0, planar = 0, starting = 0;
            for (; i < events.size() && events[i].pos == p && events[i].type() == kEnd; ++i) ++ending;
            for (; i < events.size() && events[i].pos == p && events[i].type() == kPlanar; ++i) ++planar;
            for (; i < events.size() && events[i].pos == p && events[i].type() == kStart; ++i) ++starting;
            n_right -= planar + ending;
            if (p > lo && p < hi) {
                const float p_left = 2.0f * (cross + (p - lo) * perimeter) * inv_area;
                const float p_right = 2.0f * (cross + (hi - p) * perimeter) * inv_area;
                const float c_left = cost(k_t, p_left, p_right, n_left + planar, n_right);
                const float c_right = cost(k_t, p_left, p_right, n_left, n_right + planar);
                const float c = std::min(c_left, c_right);
                if (c < best.cost) best = {k, p, c_left <= c_right, c, n_left + planar + n_right};
            }
            n_left += starting + planar;
        }
        return best;
    }

    /// The cheapest plane of the three axes; the axes of a large node are
    /// swept in parallel and compared in axis order, as a sequential sweep would.
    Split find_split(const NodeInput& node) const {
        const Vec3 d = node.cell.diagonal();
        const float area = 2.0f * (d.x * d.y + d.y * d.z + d.z * d.x);
        if (!(area > 0)) return {};
        const float inv_area = 1.0f / area;
        Split per_axis[3];
        auto sweep = [&](int k) { per_axis[k] = find_split_on_axis(node, k, inv_area); };
        if (node.count > kParallelTriangles) {
            tbb::this_task_arena::isolate(
                [&] { parallel_invoke([&] { sweep(0); }, [&] { sweep(1); }, [&] { sweep(2); }); });
        } else {
            for (int k = 0; k < 3; ++k) sweep(k);
        }
        Split best = per_axis[0];
        for (int k = 1; k < 3; ++k)
            if (per_axis[k].cost < best.cost) best = per_axis[k];
        return best;
    }

    void make_leaf(const NodeInput& node, KdLayout& out, uint32_t slot) const {
        std::vector<uint32_t> tris;
        tris.reserve(node.count);
        for (const Event& e : node.events[0])
            if (e.type() != kEnd) tris.push_back(e.tri());
        std::sort(tris.begin(), tris.end());
        out.set_leaf(slot, tris.data(), tris.size());
    }

    /// Marks each triangle left only, right only or both (Wald & Havran, 5.1).
    void classify(const NodeInput& node, const Split& split, std::vector<uint8_t>& side) const {
        const auto& events = node.events[split.axis];
        for (const Event& e : events) side[e.tri()] = kBoth;
        for (const Event& e : events) {
            if (e.type() == kEnd && e.pos <= split.pos) {
                side[e.tri()] = kLeft;
            } else if (e.type() == kStart && e.pos >= split.pos) {
                side[e.tri()] = kRight;
            } else if (e.type() == kPlanar) {
                const bool left = e.pos < split.pos || (e.pos == split.pos && split.planar_left);
                side[e.tri()] = left ? kLeft : kRight;
            }
        }
    }

    /// Splits the node's lists in order, clipping the straddling triangles
    /// to each child and merging their new (sorted) events in.
    void split_node(NodeInput& node, const Split& split, NodeInput& left, NodeInput& right) {
        std::vector<uint8_t>& side = side_.local();
        if (side.size() < triangles_.size()) side.resize(triangles_.size());
        classify(node, split, side);

        left.cell = right.cell = node.cell;
        left.cell.hi[split.axis] = split.pos;
        right.cell.lo[split.axis] = split.pos;
        EventLists new_left, new_right;
        for (const Event& e : node.events[split.axis]) {
            const uint32_t t = e.tri();
            if (side[t] != kBoth) continue;
            side[t] = kBothListed;
            if (auto b = clip_triangle_to_box(triangles_[t], left.cell)) add_events(new_left, t, *b), ++left.count;
            if (auto b = clip_triangle_to_box(triangles_[t], right.cell)) add_events(new_right, t, *b), ++right.count;
        }
        auto split_axis = [&](int k) {
            std::vector<Event> only_left, only_right;
            only_left.reserve(node.events[k].size());
            only_right.reserve(node.events[k].size());
            for (const Event& e : node.events[k]) {
                const uint8_t s = side[e.tri()];
                if (s == kLeft) only_left.push_back(e);
                if (s == kRight) only_right.push_back(e);
            }
            if (k == 0) {
                for (const Event& e : only_left) left.count += e.type() != kEnd;
                for (const Event& e : only_right) right.count += e.type() != kEnd;
            }
            node.events[k] = {};
            merge_into(left.events[k], only_left, new_left[k]);
            merge_into(right.events[k], only_right, new_right[k]);
        };
        if (node.count > kParallelTriangles) {
            // Isolated: while it waits, this thread must not pick up another
            // node's split, which would overwrite its `side` marks.
            tbb::this_task_arena::isolate(
                [&] { parallel_invoke([&] { split_axis(0); }, [&] { split_axis(1); }, [&] { split_axis(2); }); });
        } else {
            for (int k = 0; k < 3; ++k) split_axis(k);
        }
    }

    static void merge_into(std::vector<Event>& out, std::vector<Event>& spliced, std::vector<Event>& fresh) {
        if (fresh.empty()) {
            out = std::move(spliced);
            out.shrink_to_fit();
            return;
        }
        std::sort(fresh.begin(), fresh.end());
        out.resize(spliced.size() + fresh.size());
        std::merge(spliced.begin(), spliced.end(), fresh.begin(), fresh.end(), out.begin());
        spliced = {};
        fresh = {};
    }

    bool tiny(const BBox& cell) const {
        const Vec3 d = cell.diagonal();
        return std::max({d.x, d.y, d.z}) < min_cell_extent_;
    }

    void build_node(NodeInput node, KdLayout& out, uint32_t slot) {
        if (node.count == 0 || node.depth >= max_depth_ || tiny(node.cell)) return make_leaf(node, out, slot);
        const Split split = find_split(node);
        if (split.axis < 0) return make_leaf(node, out, slot);
        int bad_refines = node.bad_refines;
        if (split.cost > config_.k_intersect * float(node.count) && ++bad_refines > config_.max_bad_refines)
            return make_leaf(node, out, slot);
        // The reference budget must hold the split (clipping can only take triangles away).
        if (double(split.references) > node.allowance) return make_leaf(node, out, slot);
        const uint32_t count = node.count;
        const double allowance = node.allowance;
        NodeInput left, right;
        left.depth = right.depth = node.depth + 1;
        left.bad_refines = right.bad_refines = bad_refines;
        split_node(node, split, left, right);
        const double total = std::max(1.0, double(left.count) + double(right.count));
        left.allowance = allowance * double(left.count) / total;
        right.allowance = allowance - left.allowance;
        const uint32_t c = out.set_inner(slot, split.axis, split.pos);
        if (count > kParallelTriangles) {
            KdLayout left_tree, right_tree;
            parallel_invoke([&] { build_node(std::move(left), left_tree, 0); },
                            [&] { build_node(std::move(right), right_tree, 0); });
            out.place(c, left_tree);
            out.place(c + 1, right_tree);
        } else {
            build_node(std::move(left), out, c);
            build_node(std::move(right), out, c + 1);
        }
    }

    SahBuildConfig config_;
    std::vector<Triangle> triangles_;
    int max_depth_ = 1;
    float min_cell_extent_ = 0;
    tbb::enumerable_thread_specific<std::vector<uint8_t>> side_;
};

}  // namespace

KdLayout build_sah(const Scene& scene, const SahBuildConfig& config) {
    return SahBuilder(scene, config).build();
}

}  // namespace raysift::kdtree
