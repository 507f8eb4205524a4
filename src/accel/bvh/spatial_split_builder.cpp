// Spatial split BVH construction (Stich, Friedrich, Dietrich 2009).
//
// Storage is decided before any child is built, as in the other top-down
// builders, but sized for replication: a subtree over n references with a
// budget of b extra references owns 2(n + b) - 1 node slots and n + b
// reference slots. A split that creates d duplicates leaves b - d for the
// children, shared in proportion to their sizes; so parallel subtrees never
// share a write and the tree is the same for any thread count. Binning of
// large nodes runs over fixed chunks merged in chunk order (bounds are
// min/max, counts are integers: exact in any order).
//
// Clipping is conservative (split_reference.h): a reference's box always
// contains the true part of the triangle it stands for.
#include "accel/bvh/spatial_split_builder.h"
#include "accel/bvh/split_reference.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <limits>
#include <memory>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/parallel_invoke.h"
#include "raysift/core/parallel.h"

namespace raysift::bvh {
namespace {

/// A triangle id and the box of the part of the triangle this reference covers.
struct Reference {
    BBox box;
    uint32_t id;
};

constexpr uint32_t kMaxBins = 256;
/// Beyond this depth only median object splits (as every raysift builder), so depth stays bounded.
constexpr int kMedianDepth = 48;
constexpr size_t kParallelSubtree = 2048;
/// Nodes larger than this bin in parallel, in chunks of kBinChunk references.
constexpr size_t kParallelBinning = 1 << 16;
constexpr size_t kBinChunk = 1 << 14;
constexpr float kInf = std::numeric_limits<float>::infinity();

inline float leaf_blocks(size_t n, uint32_t block) {
    return float((n + block - 1) / block);
}

/// Fills bins over [0, n) with fill(begin, end, bins): sequentially for small
/// n, else over fixed chunks whose bins are merged in chunk order.
template <class Bins, class Make, class Fill>
Bins fill_bins(size_t n, const Make& make, const Fill& fill) {
    Bins total = make();
    if (n < kParallelBinning) {
        fill(0, n, total);
        return total;
    }
    const size_t chunks = (n + kBinChunk - 1) / kBinChunk;
    std::vector<std::unique_ptr<Bins>> partial(chunks);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            partial[c] = std::make_unique<Bins>(make());
            fill(c * kBinChunk, std::min(n, (c + 1) * kBinChunk), *partial[c]);
        }
    });
    for (const auto& p : partial) total.merge(*p);
    return total;
}

// ------------------------------------------------------- object splits --

/// Maps reference centres to `bins` equal intervals of the centre box per axis.
struct CentroidBinner {
    float lo[3], scale[3];
    uint32_t bins;
    CentroidBinner(const BBox& cbox, uint32_t n) : bins(n) {
        const Vec3 d = cbox.diagonal();
        for (int a = 0; a < 3; ++a) {
            lo[a] = cbox.lo[a];
            scale[a] = d[a] > 0 ? float(n) * 0.99999f / d[a] : 0.0f;
        }
    }
    uint32_t bin(const Vec3& c, int a) const {
        const float f = std::min(std::max((c[a] - lo[a]) * scale[a], 0.0f), float(bins - 1));
        return uint32_t(int(f));
    }
};

struct ObjectBins {
    uint32_t n;
    std::vector<BBox> box;  ///< [axis * n + bin]
    std::vector<uint32_t> count;
    explicit ObjectBins(uint32_t bins) : n(bins), box(3 * bins), count(3 * bins, 0) {}
    void merge(const ObjectBins& o) {
        for (size_t i = 0; i < box.size(); ++i) box[i].extend(o.box[i]), count[i] += o.count[i];
    }
};

struct ObjectSplit {
    int axis = -1;
    uint32_t border = 0;  ///< bins [0, border) go left
    float cost = kInf;    ///< area-weighted block count of both children
    BBox left, right;
};

// ------------------------------------------------------ spatial splits --

/// Bin planes along one axis of a node's box, and the bins a coordinate falls in.
struct SpatialAxis {
    float planes[kMaxBins + 1];
    uint32_t n;
    float lo, inv_step;
    SpatialAxis(float lo_, float hi_, uint32_t bins) : n(bins), lo(lo_) {
        const float step = (hi_ - lo_) / float(bins);
        inv_step = step > 0 ? 1.0f / step : 0.0f;
        for (uint32_t b = 0; b < bins; ++b) planes[b] = lo_ + step * float(b);
        planes[bins] = hi_;
    }
    uint32_t guess(float x) const { return uint32_t(int(std::min(std::max((x - lo) * inv_step, 0.0f), float(n - 1)))); }
    /// The bin b with planes[b] <= x < planes[b + 1] (clamped to the ends).
    uint32_t first_bin(float x) const {
        uint32_t b = guess(x);
        while (b > 0 && x < planes[b]) --b;
        while (b + 1 < n && x >= planes[b + 1]) ++b;
        return b;
    }
    /// The bin b with planes[b] < x <= planes[b + 1] (clamped to the ends).
    uint32_t last_bin(float x) const {
        uint32_t b = guess(x);
        while (b > 0 && x <= planes[b]) --b;
        while (b + 1 < n && x > planes[b + 1]) ++b;
        return b;
    }
};

struct SpatialBins {
    uint32_t n;
    std::vector<BBox> box;              ///< [axis * n + bin]: the clipped parts in the bin
    std::vector<uint32_t> entry, exit;  ///< references starting / ending in the bin
    explicit SpatialBins(uint32_t bins) : n(bins), box(3 * bins), entry(3 * bins, 0), exit(3 * bins, 0) {}
    void merge(const SpatialBins& o) {
        for (size_t i = 0; i < box.size(); ++i) box[i].extend(o.box[i]), entry[i] += o.entry[i], exit[i] += o.exit[i];
    }
};

struct SpatialSplit {
    int axis = -1;
    float plane = 0;
    float cost = kInf;
    BBox left, right;  ///< the children's boxes as binned (for unsplitting)
    uint32_t nl = 0, nr = 0;
};

// ------------------------------------------------------------- builder --

/// A node's bytes without default initialisers, so the slot array can stay untouched.
struct RawNode {
    alignas(Bvh2Node) unsigned char bytes[sizeof(Bvh2Node)];
    Bvh2Node& get() { return *std::launder(reinterpret_cast<Bvh2Node*>(bytes)); }
    const Bvh2Node& get() const { return *std::launder(reinterpret_cast<const Bvh2Node*>(bytes)); }
};

/// The children a split produced: counts, their budgets, and their boxes.
struct Children {
    size_t nl = 0, nr = 0, bl = 0, br = 0;
    BBox left, right, left_c, right_c;
};

class SpatialSplitBuild {
public:
    SpatialSplitBuild(std::span<const Triangle> tris, const SpatialSplitBuilder::Config& config)
        : tris_(tris), config_(config) {}

    BinaryBvh run() {
        BinaryBvh out;
        const size_t n = tris_.size();
        if (n == 0) return out;
        const size_t budget = size_t(std::floor(double(config_.split_budget) * double(n)));
        refs_.resize(n + budget);
        BBox box, cbox;
        for (size_t i = 0; i < n; ++i) {
            refs_[i] = {tris_[i].bbox(), uint32_t(i)};
            box.extend(refs_[i].box), cbox.extend(refs_[i].box.center());
        }
        root_area_ = box.area();
        slots_ = std::make_unique_for_overwrite<RawNode[]>(2 * (n + budget) - 1);
        build_node(0, 1, 0, n, budget, box, cbox, 0);
        pack(out);
        return out;
    }

private:
    void build_node(size_t slot, size_t children, size_t begin, size_t n, size_t budget, const BBox& box,
                    const BBox& cbox, int depth) {
        Bvh2Node& node = *new (slots_[slot].bytes) Bvh2Node;
        node.set_bbox(box);
        Children c;
        if (n <= 1 || !split(begin, n, budget, box, cbox, depth, c)) {
            node.index = uint32_t(begin);
            node.count = uint32_t(n);
            leaves_.fetch_add(1, std::memory_order_relaxed);
            return;
        }
        node.index = uint32_t(children);
        node.count = 0;
        const size_t right_begin = begin + c.nl + c.bl;
        auto left = [&] { build_node(children, children + 2, begin, c.nl, c.bl, c.left, c.left_c, depth + 1); };
        auto right = [&] {
            build_node(children + 1, children + 2 * (c.nl + c.bl), right_begin, c.nr, c.br, c.right, c.right_c,
                       depth + 1);
        };
        if (n > kParallelSubtree) {
            parallel_invoke(left, right);
        } else {
            left();
            right();
        }
    }

    /// Chooses and applies the node's split; false makes it a leaf.
    bool split(size_t begin, size_t n, size_t budget, const BBox& box, const BBox& cbox, int depth, Children& c) {
        std::span<Reference> refs(refs_.data() + begin, n);
        if (depth >= kMedianDepth) {
            median_split(refs, cbox, begin, budget, c);
            return true;
        }
        const ObjectSplit os = best_object_split(refs, cbox);
        // Children's overlap: infinite when no object split exists (every centre in one point).
        const float overlap = os.axis < 0 ? kInf : intersection(os.left, os.right).area();
        SpatialSplit ss;
        if (budget > 0 && overlap > config_.alpha * root_area_) ss = best_spatial_split(refs, box, budget);
        const float best = std::min(os.cost, ss.cost);
        if (best < kInf) {
            // Both costs in units of the node's area: split = traversal + children, leaf = its blocks.
            const float leaf_cost = config_.costs.intersection * leaf_blocks(n, config_.leaf_block);
            const float split_cost = config_.costs.traversal + config_.costs.intersection * best / box.area();
            if (n <= config_.max_leaf && !(split_cost < leaf_cost)) return false;
            if (ss.cost < os.cost && apply_spatial_split(begin, n, budget, ss, c)) return true;
        } else if (n <= config_.max_leaf) {
            return false;
        }
        if (os.axis < 0) {
            median_split(refs, cbox, begin, budget, c);
        } else {
            apply_object_split(refs, cbox, os, begin, budget, c);
        }
        return true;
    }

    // -------------------------------------------------- object splits --

    ObjectSplit best_object_split(std::span<const Reference> refs, const BBox& cbox) const {
        ObjectSplit best;
        if (cbox.diagonal() == Vec3(0.0f)) return best;
        const uint32_t nb = std::min<uint32_t>(config_.object_bins, std::max<uint32_t>(8, uint32_t(refs.size())));
        const CentroidBinner binner(cbox, nb);
        const ObjectBins bins = fill_bins<ObjectBins>(
            refs.size(), [&] { return ObjectBins(nb); },
            [&](size_t lo, size_t hi, ObjectBins& b) {
                for (size_t i = lo; i < hi; ++i) {
                    const Vec3 c = refs[i].box.center();
                    for (int a = 0; a < 3; ++a) {
                        const uint32_t k = uint32_t(a) * nb + binner.bin(c, a);
                        b.box[k].extend(refs[i].box);
                        ++b.count[k];
                    }
                }
            });
        std::vector<BBox> right_box(nb);
        std::vector<float> right_cost(nb);
        std::vector<uint32_t> right_count(nb);
        for (int a = 0; a < 3; ++a) {
            if (binner.scale[a] == 0.0f) continue;
            const BBox* bb = &bins.box[size_t(a) * nb];
            const uint32_t* bc = &bins.count[size_t(a) * nb];
            BBox acc;
            uint32_t count = 0;
            for (uint32_t i = nb - 1; i > 0; --i) {
                acc.extend(bb[i]), count += bc[i];
                right_box[i] = acc, right_count[i] = count;
                right_cost[i] = acc.area() * leaf_blocks(count, config_.leaf_block);
            }
            acc = BBox();
            count = 0;
            for (uint32_t i = 1; i < nb; ++i) {  // border i: bins [0, i) go left
                acc.extend(bb[i - 1]), count += bc[i - 1];
                if (count == 0 || right_count[i] == 0) continue;
                const float cost = acc.area() * leaf_blocks(count, config_.leaf_block) + right_cost[i];
                if (cost < best.cost) best = {a, i, cost, acc, right_box[i]};
            }
        }
        return best;
    }

    /// Partitions in place by centroid bin, then moves the right part to its range.
    void apply_object_split(std::span<Reference> refs, const BBox& cbox, const ObjectSplit& os, size_t begin,
                            size_t budget, Children& c) {
        const uint32_t nb = std::min<uint32_t>(config_.object_bins, std::max<uint32_t>(8, uint32_t(refs.size())));
        const CentroidBinner binner(cbox, nb);
        auto goes_left = [&](const Reference& r) { return binner.bin(r.box.center(), os.axis) < os.border; };
        const auto mid = std::partition(refs.begin(), refs.end(), goes_left);
        place(refs, size_t(mid - refs.begin()), refs.size(), begin, budget, c);
    }

    /// Splits at the median centre along the widest centre axis (ids break ties: a total order).
    void median_split(std::span<Reference> refs, const BBox& cbox, size_t begin, size_t budget, Children& c) {
        const int axis = cbox.largest_axis();
        const size_t mid = refs.size() / 2;
        std::nth_element(refs.begin(), refs.begin() + mid, refs.end(), [axis](const Reference& a, const Reference& b) {
            const float ca = a.box.center()[axis], cb = b.box.center()[axis];
            return ca < cb || (ca == cb && a.id < b.id);
        });
        place(refs, mid, refs.size(), begin, budget, c);
    }

    /// refs[0, nl) go left and refs[nl, total) right, with no new references:
    /// shares the budget, moves the right part behind the left's range, measures both.
    void place(std::span<Reference> refs, size_t nl, size_t total, size_t begin, size_t budget, Children& c) {
        c.nl = nl, c.nr = total - nl;
        share_budget(budget, c);
        for (size_t i = 0; i < nl; ++i) c.left.extend(refs[i].box), c.left_c.extend(refs[i].box.center());
        for (size_t i = nl; i < total; ++i) c.right.extend(refs[i].box), c.right_c.extend(refs[i].box.center());
        Reference* base = refs_.data() + begin;
        if (c.bl > 0) std::move_backward(base + nl, base + total, base + total + c.bl);
    }

    /// Gives the budget left to the children in proportion to their reference counts.
    static void share_budget(size_t left_over, Children& c) {
        c.bl = size_t((unsigned __int128)left_over * c.nl / (c.nl + c.nr));
        c.br = left_over - c.bl;
    }

    // ------------------------------------------------- spatial splits --

    SpatialSplit best_spatial_split(std::span<const Reference> refs, const BBox& box, size_t budget) const {
        SpatialSplit best;
        // Fewer bins for small nodes, as for object splits: a reference there spans a
        // large share of the node, so it is chopped into most of the bins.
        const uint32_t nb = std::min<uint32_t>(config_.spatial_bins, std::max<uint32_t>(8, uint32_t(refs.size())));
        std::vector<SpatialAxis> axes;
        axes.reserve(3);
        for (int a = 0; a < 3; ++a) axes.emplace_back(box.lo[a], box.hi[a], nb);
        const SpatialBins bins = fill_bins<SpatialBins>(
            refs.size(), [&] { return SpatialBins(nb); },
            [&](size_t lo, size_t hi, SpatialBins& b) {
                for (size_t i = lo; i < hi; ++i)
                    for (int a = 0; a < 3; ++a)
                        if (box.hi[a] > box.lo[a]) bin_reference(refs[i], a, axes[a], b);
            });
        std::vector<BBox> right_box(nb);
        std::vector<uint32_t> right_count(nb);
        for (int a = 0; a < 3; ++a) {
            if (!(box.hi[a] > box.lo[a])) continue;
            const size_t off = size_t(a) * nb;
            BBox acc;
            uint32_t count = 0;
            for (uint32_t i = nb - 1; i > 0; --i) {
                acc.extend(bins.box[off + i]), count += bins.exit[off + i];
                right_box[i] = acc, right_count[i] = count;
            }
            acc = BBox();
            count = 0;
            for (uint32_t i = 1; i < nb; ++i) {
                acc.extend(bins.box[off + i - 1]), count += bins.entry[off + i - 1];
                const uint32_t nr = right_count[i];
                if (count == 0 || nr == 0 || count + nr - refs.size() > budget) continue;
                if (!(axes[a].planes[i] > box.lo[a] && axes[a].planes[i] < box.hi[a])) continue;
                const float cost = acc.area() * leaf_blocks(count, config_.leaf_block) +
                                   right_box[i].area() * leaf_blocks(nr, config_.leaf_block);
                if (cost < best.cost) best = {a, axes[a].planes[i], cost, acc, right_box[i], count, nr};
            }
        }
        return best;
    }

    /// Chops the reference's triangle into the bins it straddles on axis a.
    void bin_reference(const Reference& r, int a, const SpatialAxis& axis, SpatialBins& bins) const {
        const uint32_t last = axis.last_bin(r.box.hi[a]);
        const uint32_t first = std::min(axis.first_bin(r.box.lo[a]), last);
        const size_t off = size_t(a) * axis.n;
        ++bins.entry[off + first], ++bins.exit[off + last];
        BBox rest = r.box;
        for (uint32_t b = first; b < last && !rest.is_empty(); ++b) {
            const auto [l, right] = split_reference(tris_[r.id], rest, a, axis.planes[b + 1]);
            if (!l.is_empty()) bins.box[off + b].extend(l);
            rest = right;
        }
        if (!rest.is_empty()) bins.box[off + last].extend(rest);
    }

    /// Partitions into a scratch list (left part, then right part), splitting
    /// straddling references or sending them whole to one side where that is
    /// cheaper (unsplitting). False, leaving the references as they were, if a
    /// side would come out empty.
    bool apply_spatial_split(size_t begin, size_t n, size_t budget, const SpatialSplit& ss, Children& c) {
        std::vector<Reference> left, right;
        left.reserve(ss.nl), right.reserve(ss.nr);
        BBox lbox = ss.left, rbox = ss.right;
        float nl = float(ss.nl), nr = float(ss.nr);
        const int a = ss.axis;
        for (size_t i = begin; i < begin + n; ++i) {
            const Reference& r = refs_[i];
            if (r.box.hi[a] <= ss.plane) {
                left.push_back(r);
                continue;
            }
            if (r.box.lo[a] >= ss.plane) {
                right.push_back(r);
                continue;
            }
            const auto [l, rr] = split_reference(tris_[r.id], r.box, a, ss.plane);
            if (l.is_empty() || rr.is_empty()) {
                (l.is_empty() ? right : left).push_back({l.is_empty() ? rr : l, r.id});
                continue;
            }
            if (config_.unsplit) {
                const float split_cost = lbox.area() * nl + rbox.area() * nr;
                const float all_left = merge(lbox, r.box).area() * nl + rbox.area() * (nr - 1);
                const float all_right = lbox.area() * (nl - 1) + merge(rbox, r.box).area() * nr;
                if (all_left < split_cost && all_left <= all_right) {
                    left.push_back(r), lbox.extend(r.box), nr -= 1;
                    continue;
                }
                if (all_right < split_cost) {
                    right.push_back(r), rbox.extend(r.box), nl -= 1;
                    continue;
                }
            }
            left.push_back({l, r.id});
            right.push_back({rr, r.id});
        }
        if (left.empty() || right.empty() || left.size() + right.size() > n + budget) return false;
        c.nl = left.size(), c.nr = right.size();
        share_budget(budget - (c.nl + c.nr - n), c);
        Reference* base = refs_.data() + begin;
        std::copy(left.begin(), left.end(), base);
        std::copy(right.begin(), right.end(), base + c.nl + c.bl);
        for (const Reference& r : left) c.left.extend(r.box), c.left_c.extend(r.box.center());
        for (const Reference& r : right) c.right.extend(r.box), c.right_c.extend(r.box.center());
        return true;
    }

    // ------------------------------------------------------- packing --

    /// Copies the reachable slots depth-first (each sibling pair adjacent) and
    /// gathers the leaves' triangle ids in the same order.
    void pack(BinaryBvh& out) const {
        const size_t leaves = leaves_.load();
        out.nodes.reserve(2 * leaves - 1);
        out.nodes.push_back(slots_[0].get());
        struct Item {
            uint32_t old_index, new_index;
        };
        std::vector<Item> stack{{0, 0}};
        while (!stack.empty()) {
            const Item it = stack.back();
            stack.pop_back();
            const Bvh2Node& old = slots_[it.old_index].get();
            if (old.is_leaf()) {
                out.nodes[it.new_index].index = uint32_t(out.prims.size());
                for (uint32_t i = 0; i < old.count; ++i) out.prims.push_back(refs_[old.index + i].id);
                continue;
            }
            const auto first = uint32_t(out.nodes.size());
            out.nodes.push_back(slots_[old.index].get());
            out.nodes.push_back(slots_[old.index + 1].get());
            out.nodes[it.new_index].index = first;
            stack.push_back({old.index + 1, first + 1});
            stack.push_back({old.index, first});
        }
    }

    std::span<const Triangle> tris_;
    SpatialSplitBuilder::Config config_;
    float root_area_ = 0;
    std::vector<Reference> refs_;
    std::unique_ptr<RawNode[]> slots_;
    std::atomic<size_t> leaves_{0};
};

}  // namespace

BinaryBvh SpatialSplitBuilder::build(std::span<const Triangle> triangles, const Config& config) {
    if (config.object_bins < 2 || config.object_bins > kMaxBins || config.spatial_bins < 2 ||
        config.spatial_bins > kMaxBins)
        throw std::invalid_argument("spatial splits: bins must be in [2, " + std::to_string(kMaxBins) + "]");
    if (config.max_leaf < 1 || config.leaf_block < 1)
        throw std::invalid_argument("spatial splits: max_leaf and leaf_block must be at least 1");
    if (!(config.split_budget >= 0) || !(config.alpha >= 0))
        throw std::invalid_argument("spatial splits: split_budget and alpha must be at least 0");
    return SpatialSplitBuild(triangles, config).run();
}

}  // namespace raysift::bvh
