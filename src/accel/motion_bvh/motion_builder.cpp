// The motion BVH's builder: a binary tree by a motion SAH over linear bounds
// with STBVH temporal splits (Woop, Áfra, Benthin, HPG 2017), collapsed into
// an N-wide tree as bvh/wide_bvh.cpp collapses a static one, and leaves
// filled with their triangles at each time step of their time range.
//
// Motion SAH: a node's cost weight is the area of its linear box averaged
// over its time range (the area of a linearly moving box is quadratic in
// time, so Simpson's rule is exact); a child of a temporal split is entered
// only by the rays of its half, so its weight is also scaled by the share
// of the parent's time range it covers. Object splits are binned on the
// centroids of the boxes at the middle of the time range. Temporal splits
// repeat references, so they are limited to time ranges of at least 1/64
// of the shutter and to one extra reference per scene triangle in all;
// beyond that, where the root splits time its halves split it again (four
// time segments, as Embree cuts the shutter at every step of a five-step
// scene).
//
// The build is sequential and decides only on its own input, so the tree is
// the same for any thread count (the leaves are filled in parallel, each
// into its own blocks).
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "accel/motion_bvh/motion_bvh.h"
#include "raysift/core/parallel.h"

namespace raysift::motion {
namespace {

/// A box moving linearly over a time range: b0 at its start, b1 at its end.
struct LinearBox {
    BBox b0, b1;

    LinearBox& extend(const LinearBox& o) {
        b0.extend(o.b0);
        b1.extend(o.b1);
        return *this;
    }
    BBox at_middle() const { return {(b0.lo + b1.lo) * 0.5f, (b0.hi + b1.hi) * 0.5f}; }
    /// Surface area averaged over the time range.
    double expected_area() const {
        return (double(b0.area()) + 4.0 * double(at_middle().area()) + double(b1.area())) / 6.0;
    }
};

/// The step k of Scene::position_at for `time`: the ray sees steps k and k + 1.
uint32_t step_index(float time, uint32_t steps) {
    const float f = std::clamp(time, 0.0f, 1.0f) * float(steps - 1);
    return std::min(uint32_t(f), steps - 2);
}

struct PrimRef {
    LinearBox box;
    uint32_t prim;
    Vec3 centroid() const { return box.at_middle().center(); }
};

struct BinaryNode {
    LinearBox box;
    float t0, t1;    ///< the node's time range
    uint32_t first;  ///< inner: left child (the right one follows); leaf: first of leaf_prims
    uint32_t count;  ///< triangles of a leaf; 0 for an inner node
    bool is_leaf() const { return count > 0; }
};

/// The leaf cost of n triangles: the lane kernel tests them a block of four at a time.
double blocks_cost(size_t n) {
    return double((n + TriangleBlock::kWidth - 1) / TriangleBlock::kWidth);
}

/// Beyond this depth the binary build splits at the median, which bounds the depth.
constexpr uint32_t kMaxSahDepth = 48;
/// No temporal split below this share of the shutter.
constexpr float kMinTimeSpan = 1.0f / 64.0f;

class BinaryBuilder {
public:
    BinaryBuilder(const Scene& scene, const MotionOptions& options)
        : scene_(scene),
          options_(options),
          steps_(uint32_t(scene.time_step_count())),
          linear_(scene.moving() && !options.shutter_boxes),
          budget_(scene.size()) {}

    void run() {
        std::vector<PrimRef> refs(scene_.size());
        parallel_for(refs.size(), 4096, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) refs[i] = {initial_box(uint32_t(i)), uint32_t(i)};
        });
        nodes.emplace_back();
        build(0, refs, 0.0f, 1.0f, 1, 1.0);
        const double root = nodes[0].box.expected_area();
        sah_cost = root > 0 ? sah_ / root : 0.0;
    }

    std::vector<BinaryNode> nodes;
    std::vector<uint32_t> leaf_prims;
    uint32_t depth = 0;
    uint64_t temporal_splits = 0;
    double sah_cost = 0;

private:
    LinearBox initial_box(uint32_t prim) const {
        if (linear_) return linear_bounds(prim, 0.0f, 1.0f);
        BBox b;  // static: the triangle; shutter boxes: the triangle at every step
        for (uint32_t v : scene_.indices[prim]) {
            b.extend(scene_.positions[v]);
            for (const auto& step : scene_.time_steps) b.extend(step[v]);
        }
        return {b, b};
    }

    /// Linear bounds of a triangle over [ta, tb]: its boxes at both ends,
    /// lowered (raised) where a time step inside the range sticks out, which
    /// bounds the piecewise linear motion between the steps.
    LinearBox linear_bounds(uint32_t prim, float ta, float tb) const {
        const auto& tri = scene_.indices[prim];
        LinearBox lb;
        for (uint32_t v : tri) {
            lb.b0.extend(scene_.position_at(v, ta));
            lb.b1.extend(scene_.position_at(v, tb));
        }
        for (uint32_t k = 1; k + 1 < steps_; ++k) {
            const float tk = float(k) / float(steps_ - 1);
            if (!(tk > ta && tk < tb)) continue;
            const float u = (tk - ta) / (tb - ta);
            BBox at;
            for (uint32_t v : tri) at.extend(scene_.time_steps[k][v]);
            for (int a = 0; a < 3; ++a) {
                const float lo = lb.b0.lo[a] + (lb.b1.lo[a] - lb.b0.lo[a]) * u;
                if (at.lo[a] < lo) lb.b0.lo[a] -= lo - at.lo[a], lb.b1.lo[a] -= lo - at.lo[a];
                const float hi = lb.b0.hi[a] + (lb.b1.hi[a] - lb.b0.hi[a]) * u;
                if (at.hi[a] > hi) lb.b0.hi[a] += at.hi[a] - hi, lb.b1.hi[a] += at.hi[a] - hi;
            }
        }
        return lb;
    }

    struct Split {
        double cost = std::numeric_limits<double>::infinity();
        int axis = -1;
        int bin = 0;  ///< left: bins [0, bin]
    };

    int bin_of(const Vec3& c, int axis, float lo, float scale) const {
        const float f = std::min((c[axis] - lo) * scale, float(options_.bins - 1));
        return f > 0 ? int(f) : 0;  // NaN and negatives to the first bin
    }

    /// The best binned object split, its cost in units of the node's area.
    Split object_split(const std::vector<PrimRef>& refs, const BBox& centroids, double area) const {
        Split best;
        const int bins = int(options_.bins);
        for (int axis = 0; axis < 3; ++axis) {
            const float extent = centroids.hi[axis] - centroids.lo[axis];
            if (!(extent > 0) || !std::isfinite(extent)) continue;
            const float scale = float(bins) / extent;
            std::vector<LinearBox> box(bins);
            std::vector<uint32_t> count(bins, 0);
            for (const PrimRef& r : refs) {
                const int b = bin_of(r.centroid(), axis, centroids.lo[axis], scale);
                box[b].extend(r.box);
                ++count[b];
            }
            std::vector<double> right_cost(bins, 0.0);
            LinearBox acc;
            uint32_t n = 0;
            for (int b = bins - 1; b > 0; --b) {
                acc.extend(box[b]);
                n += count[b];
                right_cost[b] = acc.expected_area() * blocks_cost(n);
            }
            acc = {};
            n = 0;
            for (int b = 0; b + 1 < bins; ++b) {
                acc.extend(box[b]);
                n += count[b];
                if (n == 0 || n == refs.size()) continue;
                const double cost = 1.0 + (acc.expected_area() * blocks_cost(n) + right_cost[b + 1]) / area;
                if (cost < best.cost) best = {cost, axis, b};
            }
        }
        return best;
    }

    /// Where a temporal split of [t0, t1] cuts: the time step inside it
    /// nearest the middle, or the middle.
    float split_time(float t0, float t1) const {
        const float mid = 0.5f * (t0 + t1);
        float best = mid;
        float best_gap = std::numeric_limits<float>::infinity();
        for (uint32_t k = 1; k + 1 < steps_; ++k) {
            const float tk = float(k) / float(steps_ - 1);
            if (tk > t0 && tk < t1 && std::fabs(tk - mid) < best_gap) best = tk, best_gap = std::fabs(tk - mid);
        }
        return best;
    }

    std::vector<PrimRef> rebound(const std::vector<PrimRef>& refs, float ta, float tb) const {
        std::vector<PrimRef> out(refs.size());
        for (size_t i = 0; i < refs.size(); ++i) out[i] = {linear_bounds(refs[i].prim, ta, tb), refs[i].prim};
        return out;
    }

    static LinearBox union_of(const std::vector<PrimRef>& refs) {
        LinearBox b;
        for (const PrimRef& r : refs) b.extend(r.box);
        return b;
    }

    void make_leaf(uint32_t node, const std::vector<PrimRef>& refs) {
        nodes[node].first = uint32_t(leaf_prims.size());
        nodes[node].count = uint32_t(refs.size());
        for (const PrimRef& r : refs) leaf_prims.push_back(r.prim);
    }

    /// Splits at the median centroid of the widest centroid axis (ties by id).
    static size_t median_split(std::vector<PrimRef>& refs, const BBox& centroids) {
        const Vec3 d = centroids.diagonal();
        const int axis = d.x >= d.y && d.x >= d.z ? 0 : d.y >= d.z ? 1 : 2;
        const size_t mid = refs.size() / 2;
        std::nth_element(refs.begin(), refs.begin() + mid, refs.end(), [axis](const PrimRef& a, const PrimRef& b) {
            const float ca = a.centroid()[axis], cb = b.centroid()[axis];
            return ca < cb || (!(cb < ca) && a.prim < b.prim);
        });
        return mid;
    }

    /// Builds binary node `node` over `refs` (consumed) in time range [t0, t1];
    /// `share` is the fraction of the shutter the range covers.
    void build(uint32_t node, std::vector<PrimRef>& refs, float t0, float t1, uint32_t level, double share) {
        depth = std::max(depth, level);
        const LinearBox box = union_of(refs);
        nodes[node].box = box;
        nodes[node].t0 = t0;
        nodes[node].t1 = t1;
        nodes[node].count = 0;
        const double area = box.expected_area();
        const size_t n = refs.size();
        if (n <= size_t(TriangleBlock::kWidth) && n <= options_.max_leaf) {  // no split beats one block test
            sah_ += area * share * blocks_cost(n);
            make_leaf(node, refs);
            return;
        }
        BBox centroids;
        for (const PrimRef& r : refs) centroids.extend(r.centroid());
        const bool sah = level <= kMaxSahDepth && area > 0 && std::isfinite(area);
        Split split = sah ? object_split(refs, centroids, area) : Split{};

        // A temporal split, where the motion SAH prefers it to the best object split.
        std::vector<PrimRef> early, late;
        float tm = 0;
        // Four segments: where the root split time, its halves split it again.
        const bool segment_split = !trial_ && level == 2 && root_split_ && options_.segments == 4;
        if (sah && !trial_ && linear_ && options_.temporal_splits && t1 - t0 >= 2 * kMinTimeSpan &&
            (budget_ >= n || segment_split)) {
            tm = split_time(t0, t1);
            early = rebound(refs, t0, tm);
            late = rebound(refs, tm, t1);
            const double f = double(tm - t0) / double(t1 - t0);
            const double cost = 1.0 + (f * union_of(early).expected_area() + (1 - f) * union_of(late).expected_area()) *
                                          blocks_cost(n) / area;
            bool take = cost < split.cost && cost < blocks_cost(n);
            if (!trial_ && level == 1) {
                // At the root the greedy costs misjudge (they price the
                // children as leaves, and the root's object split looks
                // good however loose its children are in time): compare
                // the motion SAH of the trees each choice builds, with
                // object splits only below.
                const double object = subtree_sah(refs, t0, t1, level, share);
                const double temporal = area * share + subtree_sah(early, t0, tm, level + 1, share * f) +
                                        subtree_sah(late, tm, t1, level + 1, share * (1 - f));
                take = temporal < object;
                root_split_ = take;
            }
            take = take || segment_split;
            if (take) {
                if (!segment_split) budget_ -= n;
                ++temporal_splits;
                sah_ += area * share;
                refs = {};
                const uint32_t left = uint32_t(nodes.size());
                nodes.emplace_back();
                nodes.emplace_back();
                nodes[node].first = left;
                build(left, early, t0, tm, level + 1, share * f);
                build(left + 1, late, tm, t1, level + 1, share * (1 - f));
                return;
            }
        }
        if (n <= options_.max_leaf && !(split.cost < blocks_cost(n))) {
            sah_ += area * share * blocks_cost(n);
            make_leaf(node, refs);
            return;
        }
        size_t mid;
        if (split.axis >= 0) {
            const float lo = centroids.lo[split.axis];
            const float scale = float(options_.bins) / (centroids.hi[split.axis] - lo);
            mid = size_t(std::partition(refs.begin(), refs.end(),
                                        [&](const PrimRef& r) {
                                            return bin_of(r.centroid(), split.axis, lo, scale) <= split.bin;
                                        }) -
                         refs.begin());
        } else {
            mid = median_split(refs, centroids);
        }
        sah_ += area * share;
        std::vector<PrimRef> right(refs.begin() + std::ptrdiff_t(mid), refs.end());
        refs.resize(mid);
        refs.shrink_to_fit();
        const uint32_t left = uint32_t(nodes.size());
        nodes.emplace_back();
        nodes.emplace_back();
        nodes[node].first = left;
        build(left, refs, t0, t1, level + 1, share);
        refs = {};
        build(left + 1, right, t0, t1, level + 1, share);
    }

    /// The motion SAH of the subtree that object splits alone build over
    /// `refs`; the builder's state is left as it was.
    double subtree_sah(const std::vector<PrimRef>& refs, float t0, float t1, uint32_t level, double share) {
        const size_t node_count = nodes.size(), prim_count = leaf_prims.size();
        const uint32_t saved_depth = depth;
        const double saved_sah = sah_;
        trial_ = true;
        std::vector<PrimRef> copy = refs;
        const uint32_t node = uint32_t(nodes.size());
        nodes.emplace_back();
        build(node, copy, t0, t1, level, share);
        const double cost = sah_ - saved_sah;
        trial_ = false;
        nodes.resize(node_count);
        leaf_prims.resize(prim_count);
        depth = saved_depth;
        sah_ = saved_sah;
        return cost;
    }

    bool root_split_ = false;  ///< the root took a temporal split
    bool trial_ = false;  ///< inside subtree_sah: object splits only
    const Scene& scene_;
    const MotionOptions& options_;
    uint32_t steps_;
    bool linear_;
    uint64_t budget_;  ///< references temporal splits may still add (the segments' own splits aside)
    double sah_ = 0;
};

/// How a binary tree becomes N-wide nodes. The greedy collapse opens the
/// child of largest weight until the node is full, as bvh/wide_bvh.cpp does.
/// The SAH collapse (Ylitie, Karras and Laine, "Efficient Incoherent Ray
/// Traversal on GPUs Through Compressed Wide BVHs", HPG 2017) chooses by
/// dynamic programming, for every binary node, how to spread its subtree
/// over the slots of the wide node above it, for the least motion SAH of
/// the wide tree: 1 per wide node, 1 per block of four triangles, each
/// weighted by its linear box's expected area times its share of the
/// shutter. The leaves are the binary tree's (merging a subtree into one
/// leaf, as Ylitie et al. do, never paid here: the binary build makes a
/// leaf of every node of at most four triangles, and a leaf of two blocks
/// costs more than two leaves of one).
template <int N>
class CollapsePlan {
public:
    explicit CollapsePlan(const BinaryBuilder& binary) : bin_(binary) {
        const size_t count = binary.nodes.size();
        cost_.assign(count * (N + 1), 0.0);
        split_.assign(count * (N + 1), 0);
        inner_split_.assign(count, 0);
        for (size_t i = count; i-- > 0;) {  // children follow their parents
            const BinaryNode& b = binary.nodes[i];
            const double w = weight(b);
            if (b.is_leaf()) {
                for (int k = 1; k <= N; ++k) cost(i, k) = w * blocks_cost(b.count);
                continue;
            }
            const uint32_t l = b.first, r = b.first + 1;
            double inner = std::numeric_limits<double>::infinity();
            inner_split_[i] = 1;
            for (int k = 1; k < N; ++k) {
                const double c = cost(l, k) + cost(r, N - k);
                if (c < inner) inner = c, inner_split_[i] = uint8_t(k);
            }
            const double one = inner + w;  // the subtree as one wide node
            cost(i, 1) = one;
            for (int k = 2; k <= N; ++k) {
                double best = one;
                uint8_t best_split = 0;
                for (int j = 1; j < k; ++j) {
                    const double c = cost(l, j) + cost(r, k - j);
                    if (c < best) best = c, best_split = uint8_t(j);
                }
                cost(i, k) = best;
                split_[i * (N + 1) + k] = best_split;
            }
        }
    }

    static double weight(const BinaryNode& b) { return b.box.expected_area() * double(b.t1 - b.t0); }

    /// The slots of the wide node over inner binary node `bin`: binary nodes,
    /// each a leaf or the root of a wide child node.
    int children(uint32_t bin, uint32_t* kids) const {
        const uint32_t l = bin_.nodes[bin].first;
        int count = 0;
        spread(l, inner_split_[bin], kids, count);
        spread(l + 1, N - inner_split_[bin], kids, count);
        return count;
    }

private:
    double& cost(size_t node, int slots) { return cost_[node * (N + 1) + size_t(slots)]; }

    void spread(uint32_t bin, int slots, uint32_t* kids, int& count) const {
        const uint8_t j = split_[bin * (N + 1) + size_t(slots)];
        if (slots == 1 || j == 0 || bin_.nodes[bin].is_leaf()) {
            kids[count++] = bin;
            return;
        }
        const uint32_t l = bin_.nodes[bin].first;
        spread(l, j, kids, count);
        spread(l + 1, slots - j, kids, count);
    }

    const BinaryBuilder& bin_;
    std::vector<double> cost_;
    std::vector<uint8_t> split_, inner_split_;
};

/// Collapses the binary tree into N-wide nodes (by the collapse plan, or
/// greedily) and fills the leaves' blocks.
template <int N>
class Collapser {
public:
    Collapser(const BinaryBuilder& binary, const Scene& scene, const MotionOptions& options, MotionBvh<N>& out)
        : bin_(binary), scene_(scene), linear_(out.linear), moving_(scene.moving()), out_(out) {
        if (options.sah_collapse) plan_.emplace(binary);
    }

    void run() {
        std::vector<uint32_t> tops;
        segment_roots(0, tops);
        for (uint32_t bin : tops) {
            const BinaryNode& b = bin_.nodes[bin];
            out_.segments.push_back({b.t1, root_of(bin)});
        }
        fill_blocks();
    }

private:
    /// The binary nodes below the temporal splits at the top of the tree, in
    /// time order: the roots of the time segments.
    void segment_roots(uint32_t bin, std::vector<uint32_t>& tops) const {
        const BinaryNode& b = bin_.nodes[bin];
        if (!b.is_leaf() && bin_.nodes[b.first].t1 < b.t1) {  // a temporal split: its halves end before it
            segment_roots(b.first, tops);
            segment_roots(b.first + 1, tops);
        } else {
            tops.push_back(bin);
        }
    }

    /// A segment's root: a node over binary node `bin`, or a node holding the one leaf.
    MotionRef root_of(uint32_t bin) {
        const uint32_t index = uint32_t(out_.nodes.size());
        out_.nodes.push_back(empty_node());
        const BinaryNode& b = bin_.nodes[bin];
        if (b.is_leaf()) {
            set_child(index, 0, b);
            out_.nodes[index].child[0] = emit_leaf(bin);
        } else {
            fill_node(index, bin);
        }
        return MotionRef::inner(index);
    }

    static MotionNode<N> empty_node() {
        MotionNode<N> n;
        const float inf = std::numeric_limits<float>::infinity();
        for (int j = 0; j < N; ++j) {
            for (int a = 0; a < 3; ++a) {
                n.rows[kLo0 + 2 * a][j] = inf;
                n.rows[kLo0 + 2 * a + 1][j] = -inf;
                n.rows[kDelta + 2 * a][j] = 0;
                n.rows[kDelta + 2 * a + 1][j] = 0;
            }
            n.child[j] = MotionRef{};
        }
        return n;
    }

    /// Child j of `node` from binary node b. Each plane moves linearly over
    /// b's time range [t0, t1]; it is stored as a line in the shutter time,
    /// `base + slope * t` (slope rounded to float first, base = value at t0
    /// minus slope * t0, in double), and widened by 64 ulps of the largest
    /// magnitude involved (coordinates, |base| + |slope|): far more than the
    /// few roundings by which a vertex interpolated in float
    /// (Scene::position_at) and a plane evaluated in float (the node test)
    /// can stray from the exact motion. A static box (static scene, shutter
    /// boxes) has slope 0.
    void set_child(uint32_t node, int j, const BinaryNode& b) {
        MotionNode<N>& n = out_.nodes[node];
        double base[6], slope[6], magnitude = 0;
        for (int a = 0; a < 3; ++a)
            for (int side = 0; side < 2; ++side) {
                const int p = 2 * a + side;
                const double v0 = side ? b.box.b0.hi[a] : b.box.b0.lo[a];
                const double v1 = side ? b.box.b1.hi[a] : b.box.b1.lo[a];
                double s = linear_ ? double(float((v1 - v0) / (double(b.t1) - double(b.t0)))) : 0.0;
                double c = v0 - s * double(b.t0);
                if (!std::isfinite(s) || !std::isfinite(c)) s = 0, c = side ? std::max(v0, v1) : std::min(v0, v1);
                base[p] = c;
                slope[p] = s;
                magnitude = std::max({magnitude, std::fabs(v0), std::fabs(v1), std::fabs(c) + std::fabs(s)});
            }
        const double pad =
            moving_ && std::isfinite(magnitude) ? magnitude * 64.0 * double(std::numeric_limits<float>::epsilon()) : 0.0;
        for (int p = 0; p < 6; ++p) {
            n.rows[kLo0 + p][j] = float(p % 2 ? base[p] + pad : base[p] - pad);
            n.rows[kDelta + p][j] = float(slope[p]);
        }
    }

    /// The node's time range: shared by its children, or theirs in node_times.
    void set_times(uint32_t node, const BinaryNode& parent, const uint32_t* kids, int count) {
        MotionNode<N>& n = out_.nodes[node];
        bool shared = true;
        for (int j = 0; j < count; ++j) {
            const BinaryNode& k = bin_.nodes[kids[j]];
            shared = shared && k.t0 == parent.t0 && k.t1 == parent.t1;
        }
        if (shared) return;
        const float inf = std::numeric_limits<float>::infinity();
        TimeRows<N> t;
        for (int j = 0; j < N; ++j) {
            const bool used = j < count;
            const BinaryNode& k = bin_.nodes[kids[used ? j : 0]];
            t.rows[kTime0][j] = used ? k.t0 : inf;  // no time is in an unused child's range
            t.rows[kTime1][j] = used ? k.t1 : -inf;
        }
        n.times = uint32_t(out_.node_times.size());
        out_.node_times.push_back(t);
    }

    static double weight(const BinaryNode& b) { return b.box.expected_area() * double(b.t1 - b.t0); }

    MotionRef emit_leaf(uint32_t bin) {
        const BinaryNode& b = bin_.nodes[bin];
        MotionLeaf leaf{block_count_, uint16_t(blocks_for(b.count)), 0, 1};
        if (moving_) {
            const uint32_t steps = out_.time_steps;
            const uint32_t first = step_index(b.t0, steps), last = step_index(b.t1, steps) + 1;
            leaf.first_step = uint16_t(first);
            leaf.steps = uint16_t(last - first + 1);
        }
        block_count_ += uint32_t(leaf.blocks) * (out_.indexed ? 1 : leaf.steps);
        out_.references += b.count;
        leaf_bins_.push_back(bin);
        out_.leaves.push_back(leaf);
        if (out_.indexed) {
            if (leaf.first_block >= MotionRef::kTwoBlocks) throw std::length_error("motion-bvh: too many leaf blocks");
            return MotionRef::indexed_leaf(leaf.first_block, leaf.blocks);
        }
        return MotionRef::leaf(uint32_t(out_.leaves.size() - 1));
    }

    void fill_node(uint32_t index, uint32_t bin) {
        uint32_t kids[N];
        const int count = plan_ ? planned_children(bin, kids) : greedy_children(bin, kids);
        set_times(index, bin_.nodes[bin], kids, count);
        for (int j = 0; j < count; ++j) {
            set_child(index, j, bin_.nodes[kids[j]]);
            MotionRef ref;
            if (bin_.nodes[kids[j]].is_leaf()) {
                ref = emit_leaf(kids[j]);
            } else {
                ref = MotionRef::inner(uint32_t(out_.nodes.size()));
                out_.nodes.push_back(empty_node());
            }
            out_.nodes[index].child[j] = ref;
        }
        for (int j = 0; j < count; ++j)
            if (!bin_.nodes[kids[j]].is_leaf()) fill_node(out_.nodes[index].child[j].index(), kids[j]);
    }

    /// The plan's children, largest weight first (the order any-hit rays visit).
    int planned_children(uint32_t bin, uint32_t* kids) const {
        const int count = plan_->children(bin, kids);
        const auto key = [&](uint32_t k) {
            const double w = weight(bin_.nodes[k]);
            return w == w ? w : -1.0;  // NaN last
        };
        std::stable_sort(kids, kids + count, [&](uint32_t a, uint32_t b) { return key(a) > key(b); });
        return count;
    }

    /// Opens the inner child of largest weight until the node is full.
    int greedy_children(uint32_t bin, uint32_t* kids) const {
        int count = 2;
        kids[0] = bin_.nodes[bin].first;
        kids[1] = kids[0] + 1;
        while (count < N) {  // open the inner child of largest weight
            int best = -1;
            double best_weight = -1;
            for (int j = 0; j < count; ++j) {
                const BinaryNode& k = bin_.nodes[kids[j]];
                if (!k.is_leaf() && weight(k) > best_weight) best = j, best_weight = weight(k);
            }
            if (best < 0) break;
            const uint32_t first = bin_.nodes[kids[best]].first;
            kids[best] = first;
            kids[count++] = first + 1;
        }
        return count;
    }

    /// Each leaf's blocks: its own, so the parallel fill is deterministic.
    void fill_blocks() {
        if (out_.indexed) return fill_indexed();
        out_.blocks.resize(block_count_);
        parallel_for(out_.leaves.size(), 1024, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) fill_leaf(out_.leaves[i], bin_.nodes[leaf_bins_[i]]);
        });
    }

    void fill_leaf(const MotionLeaf& leaf, const BinaryNode& b) {
        constexpr uint32_t w = TriangleBlock::kWidth;
        for (uint32_t s = 0; s < leaf.steps; ++s) {
            TriangleBlock* blk = &out_.blocks[leaf.first_block + s * leaf.blocks];
            for (uint32_t k = 0; k < leaf.blocks; ++k) blk[k] = TriangleBlock::empty();
            for (uint32_t i = 0; i < b.count; ++i) {
                const uint32_t prim = bin_.leaf_prims[b.first + i];
                if (!moving_) {
                    blk[i / w].set(int(i % w), scene_.triangle(prim), prim);
                    continue;
                }
                // Moving: the raw vertices; a triangle of zero area at a time
                // is rejected where a ray meets it (traversal).
                const auto& step = scene_.time_steps[leaf.first_step + s];
                TriangleBlock& dst = blk[i / w];
                dst.prim[i % w] = prim;
                for (int v = 0; v < 3; ++v)
                    for (int a = 0; a < 3; ++a) dst.v[v][a][i % w] = step[scene_.indices[prim][v]][a];
            }
        }
    }

    /// Indexed leaves: every vertex at every step, then a NaN vertex for
    /// empty lanes; each leaf's IndexBlocks name its triangles' vertices.
    void fill_indexed() {
        const size_t verts = scene_.positions.size(), steps = out_.time_steps;
        out_.vertices.assign((verts + 1) * steps * 3, std::numeric_limits<float>::quiet_NaN());
        parallel_for(verts, 4096, [&](size_t lo, size_t hi) {
            for (size_t v = lo; v < hi; ++v)
                for (size_t k = 0; k < steps; ++k)
                    for (int a = 0; a < 3; ++a) out_.vertices[(v * steps + k) * 3 + a] = scene_.time_steps[k][v][a];
        });
        out_.index_blocks.resize(block_count_);
        parallel_for(out_.leaves.size(), 1024, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) {
                const MotionLeaf& leaf = out_.leaves[i];
                const BinaryNode& b = bin_.nodes[leaf_bins_[i]];
                IndexBlock* blk = &out_.index_blocks[leaf.first_block];
                for (uint32_t k = 0; k < leaf.blocks; ++k)
                    for (int l = 0; l < 4; ++l) {
                        blk[k].prim[l] = kInvalidPrim;
                        for (auto& vertex : blk[k].v) vertex[l] = uint32_t(verts);
                    }
                for (uint32_t t = 0; t < b.count; ++t) {
                    const uint32_t prim = bin_.leaf_prims[b.first + t];
                    blk[t / 4].prim[t % 4] = prim;
                    for (int v = 0; v < 3; ++v) blk[t / 4].v[v][t % 4] = scene_.indices[prim][v];
                }
            }
        });
    }

    const BinaryBuilder& bin_;
    const Scene& scene_;
    bool linear_, moving_;
    MotionBvh<N>& out_;
    std::optional<CollapsePlan<N>> plan_;
    std::vector<uint32_t> leaf_bins_;
    uint32_t block_count_ = 0;
};

}  // namespace

template <int N>
MotionBvh<N> MotionBvh<N>::build(const Scene& scene, const MotionOptions& options) {
    MotionBvh<N> out;
    out.time_steps = uint32_t(scene.time_step_count());
    out.linear = scene.moving() && !options.shutter_boxes;
    out.indexed = scene.moving() && options.indexed_leaves;
    if (scene.time_step_count() > 65535)
        throw std::invalid_argument("at most 65535 time steps (the scene has " +
                                    std::to_string(scene.time_step_count()) + ")");
    if (scene.empty()) return out;
    BinaryBuilder binary(scene, options);
    binary.run();
    out.sah_cost = binary.sah_cost;
    out.temporal_splits = binary.temporal_splits;
    Collapser<N>(binary, scene, options, out).run();
    out.leaf_count = out.leaves.size();
    if (out.indexed) out.leaves = {};  // the references name the blocks
    out.depth = binary.depth;
    return out;
}

template struct MotionBvh<4>;
template struct MotionBvh<8>;

}  // namespace raysift::motion
