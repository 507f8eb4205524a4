// IrregularGrid: base cells from a two-level grid, merged in parallel rounds
// by cost, expanded over subset neighbours; traversal by voxel lookup and
// exit-point stepping.
#include "geometry/triangle_lanes.h"
#include "accel/grid/irregular_grid.h"

#include <algorithm>
#if defined(__AVX2__) && defined(__FMA__)
#define RAYSIFT_GRID_EXIT_LANES 1
#include <immintrin.h>
#endif
#include <cmath>
#include <limits>
#include <optional>

#include "accel/grid/cell_lists.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/dda.h"
#include "accel/grid/interleaved_walks.h"
#include "accel/grid/mailbox.h"
#include "raysift/core/parallel.h"

namespace raysift::grid {

using Voxel = std::array<int32_t, 3>;

namespace {

constexpr uint32_t kNone = ~0u;
constexpr uint32_t kEdge = ~0u - 1;  ///< a failed merge: the cell lies on the grid's upper face

/// A cell during the build: its box in voxels and its sorted triangle ids
/// (a run of the base references, or its own list once it has merged).
struct MergeCell {
    Voxel lo, hi;
    const uint32_t* tris;
    uint32_t count;
    std::vector<uint32_t> own;

    std::span<const uint32_t> triangles() const { return {tris, count}; }
};

double merge_cost(const Voxel& lo, const Voxel& hi, size_t triangles) {
    const double dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
    return (dx * dy + dy * dz + dz * dx) * (1.0 + double(triangles));
}

/// |a ∪ b| of two sorted lists.
size_t union_size(std::span<const uint32_t> a, std::span<const uint32_t> b) {
    size_t i = 0, j = 0, shared = 0;
    while (i < a.size() && j < b.size()) {
        if (a[i] < b[j])
            ++i;
        else if (b[j] < a[i])
            ++j;
        else
            ++shared, ++i, ++j;
    }
    return a.size() + b.size() - shared;
}

}  // namespace

/// The base cells before merging: their triangles, and their boxes (a corner and a size in voxels).
struct IrregularGrid::BaseCells {
    CellLists lists;
    std::vector<Voxel> lo;
    std::vector<int32_t> size;
};

struct IrregularGrid::Build {
    Build(const IrregularGrid& grid, BaseCells base_cells) : g(grid), base(std::move(base_cells)) {}

    const IrregularGrid& g;
    BaseCells base;                // base cells' triangles and boxes
    std::vector<MergeCell> cells;  // one per base cell; merged ones die
    std::vector<uint32_t> owner;   // per base cell: the cell holding it (or one that merged on, see into)
    std::vector<uint32_t> into;    // per cell: the cell that absorbed it, kNone while it lives
    std::vector<uint32_t> live;    // the live cells, ascending

    /// A merge test that failed, remembered per axis: it fails again until c or n changes.
    struct FailedMerge {
        uint32_t neighbour = kNone, own_version = 0, neighbour_version = 0;
    };
    std::vector<uint32_t> version;                   // per cell: how many cells it has absorbed
    std::array<std::vector<FailedMerge>, 3> failed;  // per axis, per cell

    uint32_t live_cell(uint32_t c) const {
        while (into[c] != kNone) c = into[c];
        return c;
    }
    /// The live cell holding voxel v.
    uint32_t cell_at(const Voxel& v) const { return live_cell(owner[g.slot_at(v)]); }

    /// The neighbour c may absorb across its upper face on `axis`, or kNone.
    uint32_t wanted_neighbour(uint32_t c, int axis) {
        // Neither c nor the neighbour it could not absorb has changed: the neighbour is the same and still
        // fails. Checked first, from small arrays: most cells of a late round end here.
        FailedMerge& last = failed[axis][c];
        if (last.own_version == version[c] &&
            (last.neighbour == kEdge || (last.neighbour != kNone && into[last.neighbour] == kNone &&
                                         last.neighbour_version == version[last.neighbour])))
            return kNone;
        const MergeCell& a = cells[c];
        if (a.hi[axis] >= g.vres_[axis]) {
            last = {kEdge, version[c], 0};
            return kNone;
        }
        Voxel v = a.lo;
        v[axis] = a.hi[axis];
        const uint32_t n = cell_at(v);
        if (!can_absorb(a, cells[n], axis)) {
            last = {n, version[c], version[n]};
            return kNone;
        }
        return n;
    }

    /// Whether the union of a and its upper neighbour b on `axis` is a box that costs no more than the two.
    static bool can_absorb(const MergeCell& a, const MergeCell& b, int axis) {
        for (int k = 0; k < 3; ++k)
            if (k != axis && (b.lo[k] != a.lo[k] || b.hi[k] != a.hi[k])) return false;
        if (b.lo[axis] != a.hi[axis]) return false;
        Voxel hi = a.hi;
        hi[axis] = b.hi[axis];
        const size_t both = union_size(a.triangles(), b.triangles());
        return merge_cost(a.lo, hi, both) <= merge_cost(a.lo, a.hi, a.count) + merge_cost(b.lo, b.hi, b.count);
    }

    /// One parallel merge pass along `axis`. Returns whether any cell merged.
    bool merge_pass(int axis, std::vector<uint32_t>& want, std::vector<uint32_t>& asked_by) {
        parallel_for(live.size(), 1024, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i) {
                asked_by[live[i]] = kNone;
                want[live[i]] = wanted_neighbour(live[i], axis);
            }
        });
        // Only c can ask for n: n's lower face is c's upper face.
        bool any = false;
        for (uint32_t c : live)
            if (want[c] != kNone) asked_by[want[c]] = c, any = true;
        if (!any) return false;
        decide_absorbers(want, asked_by);
        parallel_for(live.size(), 256, [&](size_t lo, size_t hi) {
            for (size_t i = lo; i < hi; ++i)
                if (acts[live[i]] == kActs) absorb(live[i], want[live[i]], axis);
        });
        live.erase(std::remove_if(live.begin(), live.end(), [&](uint32_t c) { return into[c] != kNone; }), live.end());
        return true;
    }

    enum : uint8_t { kUndecided, kActs, kWaits };
    std::vector<uint8_t> acts;  // per cell, this pass
    std::vector<uint32_t> chain;

    /// The asks form chains along the axis (c asks for n, n for the next...).
    /// A cell absorbs when it asks and the cell asking for it does not absorb:
    /// every other link of a chain, from its head, so no cell is in two
    /// merges. Depends only on the asks, not on the order of evaluation.
    void decide_absorbers(const std::vector<uint32_t>& want, const std::vector<uint32_t>& asked_by) {
        for (uint32_t c : live) acts[c] = kUndecided;
        for (uint32_t start : live) {
            chain.clear();
            uint32_t c = start;
            bool asker_acts = false;
            while (acts[c] == kUndecided) {
                chain.push_back(c);
                if (asked_by[c] == kNone) break;
                c = asked_by[c];
            }
            if (acts[c] != kUndecided) asker_acts = acts[c] == kActs;
            for (size_t i = chain.size(); i-- > 0;) {
                const bool absorbs = want[chain[i]] != kNone && !asker_acts;
                acts[chain[i]] = absorbs ? kActs : kWaits;
                asker_acts = absorbs;
            }
        }
    }

    void absorb(uint32_t c, uint32_t n, int axis) {
        MergeCell& a = cells[c];
        MergeCell& b = cells[n];
        std::vector<uint32_t> both;
        both.reserve(a.count + b.count);
        std::set_union(a.tris, a.tris + a.count, b.tris, b.tris + b.count, std::back_inserter(both));
        a.own = std::move(both);
        a.tris = a.own.data();
        a.count = uint32_t(a.own.size());
        a.hi[axis] = b.hi[axis];
        ++version[c];
        into[n] = c;
        b.own = {};
        b.count = 0;
    }

    /// Rounds of merging along x, y, z; each round can double a run of cells.
    static constexpr int kMergeRounds = 16;

    void merge() {
        into.assign(cells.size(), kNone);
        version.assign(cells.size(), 0);
        for (auto& f : failed) f.assign(cells.size(), {});
        acts.assign(cells.size(), kUndecided);
        std::vector<uint32_t> want(cells.size(), kNone), asked_by(cells.size(), kNone);
        for (int round = 0; round < kMergeRounds; ++round) {
            bool changed = false;
            for (int axis = 0; axis < 3; ++axis) changed |= merge_pass(axis, want, asked_by);
            if (!changed) break;
            // Shorten the chains of absorbed cells: every base cell names its live cell again.
            parallel_for(owner.size(), 4096, [&](size_t lo, size_t hi) {
                for (size_t b = lo; b < hi; ++b) owner[b] = live_cell(owner[b]);
            });
        }
        parallel_for(owner.size(), 4096, [&](size_t lo, size_t hi) {
            for (size_t b = lo; b < hi; ++b) owner[b] = live_cell(owner[b]);
        });
    }

    /// One cell per base cell, in the order of the voxel map, each its own owner.
    void lay_out_base_cells() {
        const size_t n = base.size.size();
        cells.resize(n);
        owner.resize(n);
        live.resize(n);
        parallel_for(n, 4096, [&](size_t lo, size_t hi) {
            for (size_t id = lo; id < hi; ++id) {
                MergeCell& m = cells[id];
                const int32_t size = base.size[id];
                m.lo = base.lo[id];
                m.hi = {m.lo[0] + size, m.lo[1] + size, m.lo[2] + size};
                m.tris = base.lists.refs.data() + base.lists.offsets[id];
                m.count = base.lists.offsets[id + 1] - base.lists.offsets[id];
                owner[id] = live[id] = uint32_t(id);
            }
        });
    }

    /// Grows cell c's box face by face over neighbours whose triangles it holds
    /// (at most kGrowSteps times per face: the first steps give most of the gain).
    std::pair<Voxel, Voxel> expand(uint32_t c) const {
        constexpr int kGrowSteps = 8;
        const MergeCell& cell = cells[c];
        Voxel lo = cell.lo, hi = cell.hi;
        for (int axis = 0; axis < 3; ++axis)
            for (int side = 0; side < 2; ++side)
                for (int step = 0; step < kGrowSteps; ++step) {
                    const int32_t layer = side ? hi[axis] : lo[axis] - 1;
                    if (layer < 0 || layer >= g.vres_[axis]) break;
                    int32_t reach = 0;
                    if (!face_is_subset(cell, axis, side, layer, lo, hi, reach)) break;
                    (side ? hi[axis] : lo[axis]) = reach;
                }
        return {lo, hi};
    }

    /// Whether every cell across the face [lo, hi] at `layer` holds only
    /// triangles of `cell`; `reach` gets how far the nearest of them extends.
    /// The face is swept cell by cell: along d by each cell's extent, along b
    /// by the shortest extent in the row (the rows up to it meet the same cells).
    bool face_is_subset(const MergeCell& cell, int axis, int side, int32_t layer, const Voxel& lo, const Voxel& hi,
                        int32_t& reach) const {
        const int b = (axis + 1) % 3, d = (axis + 2) % 3;
        reach = side ? std::numeric_limits<int32_t>::max() : std::numeric_limits<int32_t>::min();
        const auto own = cell.triangles();
        for (int32_t vb = lo[b]; vb < hi[b];) {
            int32_t row_end = std::numeric_limits<int32_t>::max();
            for (int32_t vd = lo[d]; vd < hi[d];) {
                Voxel v;
                v[axis] = layer;
                v[b] = vb;
                v[d] = vd;
                const MergeCell& n = cells[cell_at(v)];
                const auto theirs = n.triangles();
                if (!std::includes(own.begin(), own.end(), theirs.begin(), theirs.end())) return false;
                reach = side ? std::min(reach, n.hi[axis]) : std::max(reach, n.lo[axis]);
                row_end = std::min(row_end, n.hi[b]);
                vd = n.hi[d];
            }
            vb = row_end;
        }
        return true;
    }
};

namespace {

/// The voxel lattice's levels below a top cell: max_depth + refine_depth, as
/// far as voxel coordinates stay well inside int32 (2^30 per axis).
int lattice_depth(const IrregularGrid::Config& config, const std::array<int, 3>& top_res) {
    constexpr int64_t kMaxVoxelsPerAxis = int64_t(1) << 30;
    const int64_t res = std::max({top_res[0], top_res[1], top_res[2]});
    int depth = config.max_depth + config.refine_depth;
    while (depth > config.max_depth && (res << depth) > kMaxVoxelsPerAxis) --depth;
    return depth;
}

}  // namespace

IrregularGrid::IrregularGrid(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    parallel_for(scene.size(), 1 << 14, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) triangles_[i] = scene.triangle(i);
    });
    scene_box_ = grid_bounds(scene.bounds());
    std::vector<uint32_t> large, small;
    if (config.large_apart) split_large(scene.bounds(), large, small);
    BBox box = scene_box_;
    if (!small.empty()) {
        box = BBox{};
        for (uint32_t id : small) box.extend(triangles_[id].bbox());
        box = grid_bounds(box);
    }
    const size_t n = small.empty() ? scene.size() : small.size();
    const double budget = config.reference_budget * double(std::max<size_t>(1, n));
    const auto res = grid_resolution(box, double(n), config.top_lambda, 256, 1 << 20);
    top_ = GridFrame::over(box, small.empty() ? fit_resolution_to_budget(box, res, budget, triangles_)
                                              : fit_resolution_to_budget(box, res, budget, triangles_, small));
    depth_ = lattice_depth(config, top_.res);
    for (int a = 0; a < 3; ++a) {
        vres_[a] = top_.res[a] << depth_;
        voxel_[a] = top_.cell[a] / float(1 << depth_);  // a power of two: voxel planes fall on the top cells' planes
    }
    Build b(*this, refine(base_cells(small.empty() ? insert_triangles(top_, triangles_)
                                                   : insert_triangles(top_, triangles_, small),
                                     budget)));
    base_cells_ = b.base.size.size();
    b.lay_out_base_cells();
    b.merge();
    build_cells(b);
    make_degenerate_unhittable(triangles_);
    // The blocks copy the triangles: made after the degenerate ones were made unhittable.
    large_.resize(blocks_for(uint32_t(large.size())));
    fill_blocks(large, triangles_, large_.data());
    large_count_ = uint32_t(large.size());
    if (config_.blocks) build_blocks();
    renumber_triangles();
}

void IrregularGrid::renumber_triangles() {
    // Each triangle takes the next number where a cell first names it, cells
    // in their order, so the triangles a ray gathers from neighbouring cells
    // lie near each other in memory (the scene's order may be any: the
    // Bunny's faces are shuffled). Triangles no cell names keep their order, last.
    const uint32_t n = uint32_t(triangles_.size());
    std::vector<uint32_t> new_id(n, kNone);
    scene_ids_.clear();
    scene_ids_.reserve(n);
    const auto number = [&](uint32_t id) {
        if (new_id[id] != kNone) return;
        new_id[id] = uint32_t(scene_ids_.size());
        scene_ids_.push_back(id);
    };
    for (uint32_t id : refs_) number(id);
    for (uint32_t id = 0; id < n; ++id) number(id);
    std::vector<Triangle> renumbered(n);
    parallel_for(n, 1 << 14, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) renumbered[i] = triangles_[scene_ids_[i]];
    });
    triangles_ = std::move(renumbered);
    parallel_for(cells_.size(), 1024, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const auto first = refs_.begin() + cells_[i].begin, last = refs_.begin() + cells_[i].end;
            for (auto r = first; r != last; ++r) *r = new_id[*r];
            std::sort(first, last);
        }
    });
}

// The triangles large in the scene's bounds (spanning them on two axes: a
// room's floor and walls), set apart as blocks of their own that every ray
// tests first, and the others, over which the grid is built; both empty
// where there is no large one or nothing else (no triangle set apart).
void IrregularGrid::split_large(const BBox& scene, std::vector<uint32_t>& large, std::vector<uint32_t>& small) const {
    for (uint32_t id = 0; id < triangles_.size(); ++id) (large_in(triangles_[id], scene) ? large : small).push_back(id);
    if (large.empty() || small.empty()) large.clear(), small.clear();
}

// How much finer than the density rule a top cell's base cells must be so
// that the part its small triangles occupy (their bounds clipped to the
// cell; triangles spanning half the cell or more, such as a floor, left out)
// gets the rule's resolution: the ratio of the cell's largest extent to that
// part's, at most kMaxOccupancyZoom (one level more). A small dense object
// inside a big top cell (the teapot in the stadium) would otherwise get only
// a few base cells across. On builtin:teapot-stadium this takes the mean
// heatmap cost from 38 to 16 per ray; up to 4 would reach 11 but cost 25 %
// more build time and 12 % more memory on Crytek Sponza, where 2 costs nothing.
constexpr double kMaxOccupancyZoom = 2.0;

double IrregularGrid::occupancy_zoom(const CellLists& top, size_t t, int x, int y, int z) const {
    const BBox cell = top_.cell_box(x, y, z);
    const Vec3 c = cell.diagonal();
    const float cell_extent = std::max({c.x, c.y, c.z});
    BBox occupied;
    for (uint32_t k = top.offsets[t]; k < top.offsets[t + 1]; ++k) {
        const BBox b = intersection(triangles_[top.refs[k]].bbox(), cell);
        const Vec3 d = b.diagonal();
        if (std::max({d.x, d.y, d.z}) < 0.5f * cell_extent) occupied.extend(b);
    }
    const Vec3 o = occupied.diagonal();
    const float occupied_extent = std::max({o.x, o.y, o.z});
    return occupied_extent > 0 ? std::clamp(double(cell_extent) / double(occupied_extent), 1.0, kMaxOccupancyZoom) : 1.0;
}

// Step 1: each top cell split into 2^level cells per axis, level from its
// triangle count by the density rule (cbrt(leaf_lambda x n) cells per axis
// over the part of the cell its triangles occupy, rounded to a power of
// two) and lowered until the cell's triangles fit its share of the
// reference budget (in proportion to its references, counted by bounding
// boxes), and the triangles inserted into them.
CellLists IrregularGrid::base_cells(const CellLists& top, double budget) {
    const size_t tops = top_.cells();
    top_map_.resize(tops);
    std::vector<GridFrame> frames(tops);
    parallel_for(tops, 256, [&](size_t lo, size_t hi) {
        for (size_t t = lo; t < hi; ++t) {
            const uint32_t n = top.offsets[t + 1] - top.offsets[t];
            const int x = int(t % size_t(top_.res[0])), y = int(t / size_t(top_.res[0]) % size_t(top_.res[1])),
                      z = int(t / (size_t(top_.res[0]) * size_t(top_.res[1])));
            const double per_axis = std::cbrt(config_.leaf_lambda * double(n)) * occupancy_zoom(top, t, x, y, z);
            int level = n == 0 ? 0 : std::clamp(int(std::lround(std::log2(std::max(1.0, per_axis)))), 0, config_.max_depth);
            const auto ids = std::span(top.refs).subspan(top.offsets[t], n);
            const double share = budget * double(n) / double(std::max<size_t>(1, top.refs.size()));
            while (level > 0 && double(bounding_box_references(base_frame(x, y, z, level), triangles_, ids)) > share)
                --level;
            top_map_[t].level = uint32_t(level);
            frames[t] = base_frame(x, y, z, level);
        }
    });
    std::vector<uint32_t> first(tops);
    uint32_t count = 0;
    for (size_t t = 0; t < tops; ++t) {
        first[t] = top_map_[t].first = count;
        count += uint32_t(frames[t].cells());
    }
    return insert_into_sub_grids(top, frames, first, count, triangles_);
}

GridFrame IrregularGrid::base_frame(int x, int y, int z, int level) const {
    GridFrame f = GridFrame::over(top_.cell_box(x, y, z), {1 << level, 1 << level, 1 << level});
    // Exactly the voxel planes the traversal steps on.
    const int32_t size = 1 << (depth_ - level);
    for (int a = 0; a < 3; ++a) {
        f.lo[a] = voxel_plane(a, (a == 0 ? x : a == 1 ? y : z) << depth_);
        f.cell[a] = voxel_[a] * float(size);
        f.inv_cell[a] = 1.0f / f.cell[a];
    }
    return f;
}

/// The base cells of one chunk of uniform base cells after refinement, numbered within the chunk.
struct IrregularGrid::Refinement {
    std::vector<uint32_t> refs, counts;  ///< per base cell its triangles
    std::vector<Voxel> lo;
    std::vector<int32_t> size;
    std::vector<uint32_t> octants;  ///< 8 slots per split cell: a base cell, or kOctants | a split cell
    std::vector<uint32_t> roots;    ///< per uniform base cell its slot
};

namespace {

/// A base cell is split in octants only while an octant is at least this
/// many of its overlap margins wide: below that the float precision of its
/// coordinates, not the triangles, would decide what a cell holds.
constexpr float kMarginsPerOctant = 8;
/// A split is kept only where the octants hold at most twice the cell's
/// references: where triangles are as large as the octants, splitting no
/// longer separates them (copies of one triangle, coplanar overlaps).
constexpr double kMaxOctantGrowth = 2;
/// The references a uniform base cell's octant tree may hold in all, per triangle of the cell.
constexpr double kRefineBudget = 4;

}  // namespace

// Step 1, continued: every uniform base cell with more than refine_leaf
// triangles split in octants, recursively (refine_cell), in parallel over
// fixed chunks of uniform cells; the chunks' base cells and octants are then
// numbered in order, so the result is the same for any thread count.
IrregularGrid::BaseCells IrregularGrid::refine(const CellLists& uniform) {
    const size_t n = uniform.offsets.size() - 1;
    std::vector<Voxel> lo(n);
    std::vector<int32_t> size(n);
    parallel_for(top_map_.size(), 64, [&](size_t first, size_t last) {
        for (size_t t = first; t < last; ++t) {
            const TopEntry e = top_map_[t];
            const int32_t side = 1 << e.level, cell = 1 << (depth_ - int32_t(e.level));
            const Voxel corner{int32_t(t % size_t(top_.res[0])) << depth_,
                               int32_t(t / size_t(top_.res[0]) % size_t(top_.res[1])) << depth_,
                               int32_t(t / (size_t(top_.res[0]) * size_t(top_.res[1]))) << depth_};
            for (int32_t z = 0, id = int32_t(e.first); z < side; ++z)
                for (int32_t y = 0; y < side; ++y)
                    for (int32_t x = 0; x < side; ++x, ++id) {
                        lo[size_t(id)] = {corner[0] + x * cell, corner[1] + y * cell, corner[2] + z * cell};
                        size[size_t(id)] = cell;
                    }
        }
    });
    constexpr size_t kChunk = 256;
    std::vector<Refinement> parts((n + kChunk - 1) / kChunk);
    const int levels = depth_ - config_.max_depth;
    parallel_for(n, kChunk, [&](size_t first, size_t last) {
        Refinement& out = parts[first / kChunk];
        out.roots.resize(last - first);
        for (size_t c = first; c < last; ++c) {
            const auto ids = std::span(uniform.refs).subspan(uniform.offsets[c], uniform.offsets[c + 1] - uniform.offsets[c]);
            refine_cell(out, lo[c], size[c], ids, levels, kRefineBudget * double(ids.size()), out.roots[c - first]);
        }
    });
    // Number every chunk's base cells and octants after those of the chunks before it.
    std::vector<size_t> cell_base(parts.size() + 1, 0), ref_base(parts.size() + 1, 0), slot_base(parts.size() + 1, n);
    for (size_t k = 0; k < parts.size(); ++k) {
        cell_base[k + 1] = cell_base[k] + parts[k].counts.size();
        ref_base[k + 1] = ref_base[k] + parts[k].refs.size();
        slot_base[k + 1] = slot_base[k] + parts[k].octants.size();
    }
    BaseCells base;
    base.lists.offsets.resize(cell_base.back() + 1);
    base.lists.refs.resize(ref_base.back());
    base.lo.resize(cell_base.back());
    base.size.resize(cell_base.back());
    slots_.resize(slot_base.back());
    octant_nodes_ = (slot_base.back() - n) / 8;
    parallel_for(parts.size(), 1, [&](size_t first, size_t last) {
        for (size_t k = first; k < last; ++k) {
            const Refinement& part = parts[k];
            const auto global = [&](uint32_t s) {
                return s & kOctants ? kOctants | uint32_t(slot_base[k] + size_t(s & ~kOctants) * 8)
                                    : uint32_t(cell_base[k] + s);
            };
            for (size_t i = 0; i < part.roots.size(); ++i) slots_[k * kChunk + i] = global(part.roots[i]);
            for (size_t i = 0; i < part.octants.size(); ++i) slots_[slot_base[k] + i] = global(part.octants[i]);
            uint32_t offset = uint32_t(ref_base[k]);
            for (size_t i = 0; i < part.counts.size(); ++i) {
                base.lists.offsets[cell_base[k] + i] = offset;
                offset += part.counts[i];
            }
            std::copy(part.refs.begin(), part.refs.end(), base.lists.refs.begin() + ptrdiff_t(ref_base[k]));
            std::copy(part.lo.begin(), part.lo.end(), base.lo.begin() + ptrdiff_t(cell_base[k]));
            std::copy(part.size.begin(), part.size.end(), base.size.begin() + ptrdiff_t(cell_base[k]));
        }
    });
    base.lists.offsets.back() = uint32_t(ref_base.back());
    return base;
}

// A base cell of `size` voxels at lo, with triangles ids: a base cell of its
// own, or split in octants (each refined in turn, with its share of the
// budget) where that separates the triangles within the budget.
void IrregularGrid::refine_cell(Refinement& out, const Voxel& lo, int32_t size, std::span<const uint32_t> ids,
                                int levels, double budget, uint32_t& slot) const {
    if (ids.size() > config_.refine_leaf && levels > 0 && size > 1) {
        const GridFrame f = octant_frame(lo, size);
        if (std::min({f.cell.x, f.cell.y, f.cell.z}) >= kMarginsPerOctant * f.margin) {
            const CellLists octants = insert_triangles(f, triangles_, ids);
            const double total = double(octants.refs.size());
            if (total <= kMaxOctantGrowth * double(ids.size()) && total <= budget) {
                const size_t node = out.octants.size() / 8;
                out.octants.resize(out.octants.size() + 8);
                const int32_t half = size / 2;
                for (uint32_t k = 0; k < 8; ++k) {
                    const Voxel corner{lo[0] + int32_t(k & 1) * half, lo[1] + int32_t((k >> 1) & 1) * half,
                                       lo[2] + int32_t(k >> 2) * half};
                    const auto part = std::span(octants.refs).subspan(octants.offsets[k], octants.offsets[k + 1] - octants.offsets[k]);
                    uint32_t s = 0;
                    refine_cell(out, corner, half, part, levels - 1, budget * double(part.size()) / total, s);
                    out.octants[node * 8 + k] = s;
                }
                slot = kOctants | uint32_t(node);
                return;
            }
        }
    }
    slot = uint32_t(out.counts.size());
    out.counts.push_back(uint32_t(ids.size()));
    out.refs.insert(out.refs.end(), ids.begin(), ids.end());
    out.lo.push_back(lo);
    out.size.push_back(size);
}

GridFrame IrregularGrid::octant_frame(const Voxel& lo, int32_t size) const {
    GridFrame f;
    f.res = {2, 2, 2};
    for (int a = 0; a < 3; ++a) {
        f.lo[a] = voxel_plane(a, lo[a]);
        f.cell[a] = voxel_[a] * float(size / 2);
        f.inv_cell[a] = 1.0f / f.cell[a];
    }
    f.margin = GridFrame::over({f.lo, f.hi()}, f.res).margin;
    return f;
}

float IrregularGrid::voxel_plane(int axis, int32_t k) const {
    return float(double(top_.lo[axis]) + double(k) * double(voxel_[axis]));
}

// Steps 3 and 4: every live cell expanded and numbered in order, its
// references copied into place, and the voxel map pointed at the merged cells.
void IrregularGrid::build_cells(Build& b) {
    std::vector<uint32_t> final_id(b.cells.size(), 0);
    for (size_t i = 0; i < b.live.size(); ++i) final_id[b.live[i]] = uint32_t(i);
    cells_.resize(b.live.size());
    parallel_for(b.live.size(), 256, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            auto [elo, ehi] = b.expand(b.live[i]);
            cells_[i] = {elo, ehi, 0, b.cells[b.live[i]].count};
        }
    });
    uint32_t offset = 0;
    for (Cell& c : cells_) {
        c.begin = offset;
        offset += c.end;
        c.end = offset;
    }
    refs_.resize(offset);
    parallel_for(b.live.size(), 1024, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const auto tris = b.cells[b.live[i]].triangles();
            std::copy(tris.begin(), tris.end(), refs_.begin() + cells_[i].begin);
        }
    });
    parallel_for(slots_.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i)
            if (!(slots_[i] & kOctants)) slots_[i] = final_id[b.owner[slots_[i]]];
    });
}

void IrregularGrid::build_blocks() {
    block_first_.resize(cells_.size() + 1);
    uint32_t offset = 0;
    for (size_t i = 0; i < cells_.size(); ++i) {
        block_first_[i] = offset;
        offset += blocks_for(cells_[i].end - cells_[i].begin);
    }
    block_first_[cells_.size()] = offset;
    blocks_.resize(offset);
    parallel_for(cells_.size(), 1024, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i)
            fill_blocks({refs_.data() + cells_[i].begin, cells_[i].end - cells_[i].begin}, triangles_,
                        blocks_.data() + block_first_[i]);
    });
}

uint64_t IrregularGrid::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + top_map_.size() * sizeof(TopEntry) +
           slots_.size() * sizeof(uint32_t) + cells_.size() * sizeof(Cell) + refs_.size() * sizeof(uint32_t) +
           block_first_.size() * sizeof(uint32_t) + blocks_.size() * sizeof(TriangleBlock) +
           large_.size() * sizeof(TriangleBlock) + scene_ids_.size() * sizeof(uint32_t);
}

AccelStats IrregularGrid::stats() const {
    size_t empty = 0;
    for (const Cell& c : cells_) empty += c.begin == c.end;
    const double n = std::max<double>(1, double(triangles_.size()));
    return {build_ms(),
            memory_bytes(),
            {{"top_resolution_x", top_.res[0]},
             {"top_resolution_y", top_.res[1]},
             {"top_resolution_z", top_.res[2]},
             {"virtual_resolution_x", vres_[0]},
             {"virtual_resolution_y", vres_[1]},
             {"virtual_resolution_z", vres_[2]},
             {"lattice_depth", double(depth_)},
             {"base_cells", double(base_cells_)},
             {"octant_splits", double(octant_nodes_)},
             {"cells", double(cells_.size())},
             {"empty_cells", double(empty)},
             {"refs_per_triangle", double(refs_.size()) / n},
             {"bytes_per_triangle", double(memory_bytes()) / n},
             {"build_mtris_per_s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

namespace {

/// Where a ray leaves a cell's grown box, and the voxel it enters there, in
/// double: the lattice's planes (the grid's corner + k voxels, k < 2^30) are
/// exact in double, so plane crossings and exit points are off by a rounding
/// of their own size, not of the distance from the grid's corner. In float a
/// ray 50,000 from the corner was off by 0.004, the width of the cells a
/// small object there needs.
/// a * b + c, fused where the ISA has it (a library fma without it is far slower).
inline double mul_add(double a, double b, double c) {
#ifdef __FMA__
    return std::fma(a, b, c);
#else
    return a * b + c;
#endif
}

class CellExit {
public:
    CellExit(const DdaRay& r, const Vec3& grid_lo, const Vec3& voxel) {
        for (int a = 0; a < 3; ++a) {
            const double lo = double(grid_lo[a]), org = double(r.org[a]), size = double(voxel[a]), dir = double(r.dir[a]);
            // In voxel units: the ray's origin and direction; and its t per voxel and at plane 0.
            // Products of reciprocals (two divisions an axis, not four): each value is off by
            // an ulp or two of double, far below the float geometry the cells bound.
            const double per_size = 1.0 / size, per_dir = r.dir[a] != 0.0f ? 1.0 / dir : 0.0;
            org_voxels_[a] = (org - lo) * per_size;
            dir_voxels_[a] = dir * per_size;
            t_per_voxel_[a] = size * per_dir;
            t_at_zero_[a] = (lo - org) * per_dir;
            positive_[a] = r.dir[a] > 0.0f ? -1 : 0;
            moving_[a] = r.dir[a] != 0.0f ? -1 : 0;
            moving_wide_[a] = moving_[a];
        }
        org_voxels_[3] = dir_voxels_[3] = t_per_voxel_[3] = t_at_zero_[3] = 0.0;
        positive_[3] = moving_[3] = 0;
        moving_wide_[3] = 0;
    }

    /// The voxel of the ray's point at t, clamped to the lattice.
    Voxel voxel_at(double t, const std::array<int32_t, 3>& vres) const {
        Voxel v;
        for (int a = 0; a < 3; ++a) {
            const double f = std::floor(mul_add(dir_voxels_[a], t, org_voxels_[a]));
            v[a] = int32_t(std::min(std::max(f, 0.0), double(vres[a] - 1)));
        }
        return v;
    }

    /// The t at which the ray leaves the box, and the axis of the face it leaves by (the first of equal ones).
    double leave(const IrregularGrid::Cell& cell, int& axis) const {
        double t[3];
#ifdef RAYSIFT_GRID_EXIT_LANES
        const __m128i lo = _mm_loadu_si128(reinterpret_cast<const __m128i*>(cell.lo.data()));
        const __m128i hi = _mm_loadu_si128(reinterpret_cast<const __m128i*>(cell.hi.data()));
        const __m256d plane = _mm256_cvtepi32_pd(_mm_blendv_epi8(lo, hi, load_mask(positive_)));
        const __m256d tp = _mm256_fmadd_pd(plane, _mm256_load_pd(t_per_voxel_), _mm256_load_pd(t_at_zero_));
        const __m256d ts = _mm256_blendv_pd(_mm256_set1_pd(kInf), tp, load_wide_mask(moving_wide_));
        const __m128d xy = _mm256_castpd256_pd128(ts);
        t[0] = _mm_cvtsd_f64(xy);
        t[1] = _mm_cvtsd_f64(_mm_unpackhi_pd(xy, xy));
        t[2] = _mm_cvtsd_f64(_mm256_extractf128_pd(ts, 1));
#else
        for (int a = 0; a < 3; ++a) {
            const int32_t plane = positive_[a] ? cell.hi[a] : cell.lo[a];
            t[a] = moving_[a] ? mul_add(double(plane), t_per_voxel_[a], t_at_zero_[a]) : kInf;
        }
#endif
        // Selects, not an indexed load: the smallest in registers.
        axis = t[1] < t[0] ? 1 : 0;
        double t_exit = t[1] < t[0] ? t[1] : t[0];
        if (t[2] < t_exit) {
            axis = 2;
            t_exit = t[2];
        }
        return t_exit;
    }

    /// Whether the ray runs towards the upper planes on `axis`.
    bool positive(int axis) const {
        return positive_[axis] != 0;
    }

    /// The voxel beyond the exit face: across it on the exit axis (next), and
    /// on the others where the exit point lies, kept on the face and never
    /// behind the current voxel (rounding may not move the ray backwards, so
    /// every voxel coordinate only advances and the walk ends). The clamps
    /// run on the integer voxel (a truncation out of int32's range gives
    /// INT32_MIN, which the clamps bring back to the face).
    void step(const IrregularGrid::Cell& cell, double t_exit, int axis, int32_t next, Voxel& v) const {
#ifdef RAYSIFT_GRID_EXIT_LANES
        const __m256d f = _mm256_floor_pd(
            _mm256_fmadd_pd(_mm256_load_pd(dir_voxels_), _mm256_set1_pd(t_exit), _mm256_load_pd(org_voxels_)));
        const __m128i fi = _mm256_cvttpd_epi32(f);
        const __m128i vi = _mm_setr_epi32(v[0], v[1], v[2], 0);
        __m128i w = _mm_blendv_epi8(_mm_min_epi32(fi, vi), _mm_max_epi32(fi, vi), load_mask(positive_));
        const __m128i lo = _mm_loadu_si128(reinterpret_cast<const __m128i*>(cell.lo.data()));
        const __m128i hi = _mm_loadu_si128(reinterpret_cast<const __m128i*>(cell.hi.data()));
        w = _mm_min_epi32(_mm_max_epi32(w, lo), _mm_sub_epi32(hi, _mm_set1_epi32(1)));
        const __m128i moved = _mm_blendv_epi8(vi, w, load_mask(moving_));
        alignas(16) int32_t out[4];
        _mm_store_si128(reinterpret_cast<__m128i*>(out), moved);
        v = {out[0], out[1], out[2]};
#else
        for (int a = 0; a < 3; ++a) {
            if (!moving_[a]) continue;
            double f = std::floor(mul_add(dir_voxels_[a], t_exit, org_voxels_[a]));
            f = positive_[a] ? std::max(f, double(v[a])) : std::min(f, double(v[a]));
            v[a] = int32_t(std::min(std::max(f, double(cell.lo[a])), double(cell.hi[a] - 1)));
        }
#endif
        v[axis] = next;
    }

private:
    static constexpr double kInf = std::numeric_limits<double>::infinity();
#ifdef RAYSIFT_GRID_EXIT_LANES
    static __m128i load_mask(const int32_t* m) { return _mm_load_si128(reinterpret_cast<const __m128i*>(m)); }
    static __m256d load_wide_mask(const int64_t* m) {
        return _mm256_castsi256_pd(_mm256_load_si256(reinterpret_cast<const __m256i*>(m)));
    }
#endif

    alignas(32) double org_voxels_[4], dir_voxels_[4], t_per_voxel_[4], t_at_zero_[4];
    alignas(32) int64_t moving_wide_[4];      ///< all ones where dir != 0
    alignas(16) int32_t positive_[4], moving_[4];  ///< all ones where dir > 0, where dir != 0
};

}  // namespace

// One ray's walk: start() looks up the voxel where it enters the grid,
// step() visits one cell (its triangles, then the voxel beyond its exit).
template <Query kQuery, bool kCount, class Box>
struct IrregularGrid::RayWalk {
    const IrregularGrid& g;
    DdaRay r;
    CellRayState<Box> s;
    CounterSink<kCount> sink;
    CellExit exit;
    Voxel v;
    LookupPath path;

    RayWalk(const IrregularGrid& grid, const Ray& ray, const DdaRay& dda, float t0, TraversalCounters* counters)
        : g(grid),
          r(dda),
          s(ray, grid.config_.simd),
          sink{counters},
          exit(r, grid.top_.lo, grid.voxel_),
          v(exit.voxel_at(double(t0), grid.vres_)) {}

    /// Visits the current cell and moves to the next. Returns true when the ray is done.
    /// Inlined into the walks' loop; a cell's triangles are tested out of line,
    /// so that an empty cell's step (most steps) stays in registers.
    [[gnu::always_inline]] bool step() {
        const uint32_t slot = g.slot_near(v, path);
        const Cell& cell = g.cells_[slot];
        sink.node();
        if (cell.begin != cell.end && test_triangles(cell, slot)) return true;
        int axis;
        const double t_exit = exit.leave(cell, axis);
        const int32_t next = exit.positive(axis) ? cell.hi[axis] : cell.lo[axis] - 1;
        const bool last = next < 0 || next >= g.vres_[axis] || t_exit >= double(r.tmax);
        if (last || (s.best.is_hit() && double(s.best.t) <= t_exit)) return true;
        exit.step(cell, t_exit, axis, next, v);
        return false;
    }

    Hit hit() const { return s.best.is_hit() ? s.best : Hit::miss(); }

    /// The triangles set apart (in no cell: no mailbox). True when an any query is done.
    bool test_large() {
        if (g.large_.empty()) return false;
        sink.triangle(g.large_count_);
        const uint32_t n = uint32_t(g.large_.size());
        const bool found = s.lanes ? intersect_block_run<true, kQuery>(g.large_.data(), n, s.ray, s.tmin, s.best)
                                   : intersect_block_run<false, kQuery>(g.large_.data(), n, s.ray, s.tmin, s.best);
        return kQuery == Query::any && found;
    }

    /// The cell's triangles: its blocks, or its references (with the mailbox). True when an any query is done.
    [[gnu::noinline]] bool test_triangles(const Cell& cell, uint32_t slot) {
        if (g.blocks_.empty())
            return test_cell_triangles<kQuery, kCount>(g.refs_.data() + cell.begin, cell.end - cell.begin,
                                                       g.triangles_.data(), s, sink, g.scene_ids_.data());
        sink.triangle(cell.end - cell.begin);
        const TriangleBlock* b = g.blocks_.data() + g.block_first_[slot];
        const uint32_t n = g.block_first_[slot + 1] - g.block_first_[slot];
        const bool found = s.lanes ? intersect_block_run<true, kQuery>(b, n, s.ray, s.tmin, s.best)
                                   : intersect_block_run<false, kQuery>(b, n, s.ray, s.tmin, s.best);
        return kQuery == Query::any && found;
    }
};

// The rays of a chunk, four at a time, one cell of each in turn
// (interleaved_walks.h): a walk's chain is the voxel map, the cell, the exit
// point and the next voxel.
template <Query kQuery, bool kCount, class Box>
void IrregularGrid::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    // A ray that meets a large triangle first, or passes the scene's box
    // outside the grid, is done on entry.
    walk_interleaved<4, RayWalk<kQuery, kCount, Box>>(rays, hits, [&](size_t i, auto& walk) {
        const Ray& ray = rays[i];
        if (!is_traceable(ray) || triangles_.empty()) return false;
        const DdaRay r(ray);
        float t0, t1, g0, g1;
        if (!clip_to_box(r, scene_box_.lo, scene_box_.hi, t0, t1)) return false;
        const bool in_grid = clip_to_box(r, top_.lo, top_.hi(), g0, g1);
        walk.emplace(*this, ray, r, in_grid ? g0 : t0, kCount ? counters + i : nullptr);
        return !walk->test_large() && in_grid;
    });
}

void IrregularGrid::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                                TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQuery, bool kCount>() {
        if (config_.mailbox)
            trace_rays<kQuery, kCount, Mailbox>(rays, hits, counters);
        else
            trace_rays<kQuery, kCount, NoMailbox>(rays, hits, counters);
    });
}

void register_irregular_grid(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "grid-irregular",
                  .description = "irregular grid (Pérard-Gayot et al. 2017): merged and expanded cells",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known(
                          {"top_lambda", "leaf_lambda", "max_depth", "refine_depth", "refine_leaf", "triangles", "large", "mailbox",
                           "kernel"});
                      IrregularGrid::Config c;
                      c.top_lambda = config.number("top_lambda", c.top_lambda, {1e-4, 1e2});
                      c.leaf_lambda = config.number("leaf_lambda", c.leaf_lambda, {1e-3, 1e3});
                      c.max_depth = int(config.whole_number("max_depth", c.max_depth, {0, 10}));
                      c.refine_depth = int(config.whole_number("refine_depth", c.refine_depth, {0, 20}));
                      c.refine_leaf = uint32_t(config.whole_number("refine_leaf", c.refine_leaf, {1, 1 << 20}));
                      c.blocks = config.choice("triangles", "refs", {"blocks", "refs"}) == "blocks";
                      c.large_apart = config.choice("large", "apart", {"apart", "cells"}) == "apart";
                      read_cell_options(config, c);
                      return std::make_unique<IrregularGrid>(scene, c);
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_cell_variants(info);
    info.add_variant("blocks", {.params = {{"triangles", "blocks"}}});
    info.add_variant("large-in-cells", {.params = {{"large", "cells"}}});
}

}  // namespace raysift::grid
