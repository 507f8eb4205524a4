// IrregularGrid: base cells by octree-like subdivision of top cells, merged
// by cost, expanded over subset neighbours; traversal by voxel lookup and
// exit-point stepping.
#include "raysift/accel/grid/irregular_grid.h"

#include <algorithm>
#include <limits>
#include <numeric>

#include "raysift/accel/grid/cell_lists.h"
#include "raysift/accel/grid/cell_triangles.h"
#include "raysift/accel/grid/dda.h"
#include "raysift/accel/grid/grid_params.h"
#include "raysift/accel/grid/mailbox.h"
#include "raysift/core/parallel.h"

namespace raysift {

using Voxel = std::array<int32_t, 3>;

/// A cell during the build: its box in voxels and its sorted triangle ids.
struct BaseCell {
    Voxel lo, hi;
    std::vector<uint32_t> tris;
};

/// The octree-like subdivision of one top cell: map entries (index 0 is the
/// root) and leaves, numbered locally.
struct LocalTree {
    std::vector<uint32_t> entries;
    std::vector<BaseCell> leaves;
};

struct IrregularGrid::Build {
    const IrregularGrid& g;
    std::vector<BaseCell> cells;
    std::vector<uint32_t> parent;  // union-find over cells: merged cells point to the one that absorbed them

    BBox voxel_box(const Voxel& lo, const Voxel& hi) const {
        BBox b;
        for (int a = 0; a < 3; ++a) {
            b.lo[a] = g.top_.lo[a] + float(lo[a]) * g.voxel_[a];
            b.hi[a] = g.top_.lo[a] + float(hi[a]) * g.voxel_[a];
        }
        return b;
    }

    void subdivide(LocalTree& t, uint32_t entry, const Voxel& lo, int32_t size, std::vector<uint32_t> ids,
                   int level) const {
        if (ids.size() <= size_t(g.config_.split) || level == g.depth_) {
            t.entries[entry] = kLeafBit | uint32_t(t.leaves.size());
            t.leaves.push_back({lo, {lo[0] + size, lo[1] + size, lo[2] + size}, std::move(ids)});
            return;
        }
        const int32_t half = size / 2;
        const uint32_t first = uint32_t(t.entries.size());
        t.entries.resize(first + 8);
        t.entries[entry] = first;
        for (unsigned s = 0; s < 8; ++s) {
            const Voxel clo{lo[0] + (s & 4 ? half : 0), lo[1] + (s & 2 ? half : 0), lo[2] + (s & 1 ? half : 0)};
            const BBox b = voxel_box(clo, {clo[0] + half, clo[1] + half, clo[2] + half});
            // The relative part of the margin shrinks with the cell, the part for
            // float rounding at the scene's coordinates does not.
            const Vec3 m = max(abs(b.lo), abs(b.hi));
            const double margin = 1e-5 * double(std::max({b.hi.x - b.lo.x, b.hi.y - b.lo.y, b.hi.z - b.lo.z})) +
                                  4e-7 * double(std::max({m.x, m.y, m.z}));
            const DVec3 centre{0.5 * (double(b.lo.x) + b.hi.x), 0.5 * (double(b.lo.y) + b.hi.y),
                               0.5 * (double(b.lo.z) + b.hi.z)};
            const DVec3 half_size{0.5 * (double(b.hi.x) - b.lo.x) + margin, 0.5 * (double(b.hi.y) - b.lo.y) + margin,
                                  0.5 * (double(b.hi.z) - b.lo.z) + margin};
            std::vector<uint32_t> child;
            for (uint32_t id : ids) {
                const Triangle& tri = g.triangles_[id];
                if (triangle_overlaps_box(tri.v0, tri.v1, tri.v2, centre, half_size)) child.push_back(id);
            }
            subdivide(t, first + s, clo, half, std::move(child), level + 1);
        }
    }

    uint32_t find(uint32_t c) {
        while (parent[c] != c) c = parent[c] = parent[parent[c]];
        return c;
    }

    static double cost(const Voxel& lo, const Voxel& hi, size_t triangles) {
        const double dx = hi[0] - lo[0], dy = hi[1] - lo[1], dz = hi[2] - lo[2];
        return (dx * dy + dy * dz + dz * dx) * (1.0 + double(triangles));
    }

    /// Merges c with its neighbour across its upper face on `axis` when their
    /// union is a box and it costs less. Returns whether it merged.
    bool try_merge(uint32_t c, int axis) {
        BaseCell& a = cells[c];
        if (a.hi[axis] >= g.vres_[axis]) return false;
        Voxel v = a.lo;
        v[axis] = a.hi[axis];
        const uint32_t n = find(g.lookup(v));
        BaseCell& b = cells[n];
        for (int k = 0; k < 3; ++k)
            if (k != axis && (b.lo[k] != a.lo[k] || b.hi[k] != a.hi[k])) return false;
        if (b.lo[axis] != a.hi[axis]) return false;
        std::vector<uint32_t> both;
        both.reserve(a.tris.size() + b.tris.size());
        std::set_union(a.tris.begin(), a.tris.end(), b.tris.begin(), b.tris.end(), std::back_inserter(both));
        Voxel hi = a.hi;
        hi[axis] = b.hi[axis];
        if (cost(a.lo, hi, both.size()) > cost(a.lo, a.hi, a.tris.size()) + cost(b.lo, b.hi, b.tris.size()))
            return false;
        a.hi = hi;
        a.tris = std::move(both);
        b.tris = {};
        parent[n] = c;
        return true;
    }

    /// Rounds of merging along x, y, z; each round can double a run of empty cells.
    static constexpr int kMergeRounds = 16;

    void merge() {
        for (int round = 0; round < kMergeRounds; ++round) {
            bool changed = false;
            for (int axis = 0; axis < 3; ++axis)
                for (uint32_t c = 0; c < cells.size(); ++c)
                    if (parent[c] == c) changed |= try_merge(c, axis);
            if (!changed) break;
        }
    }

    /// Grows cell c's box face by face over neighbours whose triangles it holds
    /// (at most kGrowSteps times per face: the first steps give most of the gain).
    std::pair<Voxel, Voxel> expand(uint32_t c) const {
        constexpr int kGrowSteps = 8;
        const BaseCell& cell = cells[c];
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
    bool face_is_subset(const BaseCell& cell, int axis, int side, int32_t layer, const Voxel& lo, const Voxel& hi,
                        int32_t& reach) const {
        const int b = (axis + 1) % 3, d = (axis + 2) % 3;
        reach = side ? std::numeric_limits<int32_t>::max() : std::numeric_limits<int32_t>::min();
        for (int32_t vb = lo[b]; vb < hi[b];) {
            int32_t row_end = std::numeric_limits<int32_t>::max();
            for (int32_t vd = lo[d]; vd < hi[d];) {
                Voxel v;
                v[axis] = layer;
                v[b] = vb;
                v[d] = vd;
                const BaseCell& n = cells[root_of(g.lookup(v))];
                if (!std::includes(cell.tris.begin(), cell.tris.end(), n.tris.begin(), n.tris.end())) return false;
                reach = side ? std::min(reach, n.hi[axis]) : std::max(reach, n.lo[axis]);
                row_end = std::min(row_end, n.hi[b]);
                vd = n.hi[d];
            }
            vb = row_end;
        }
        return true;
    }

    uint32_t root_of(uint32_t c) const {
        while (parent[c] != c) c = parent[c];
        return c;
    }
};

IrregularGrid::IrregularGrid(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    for (size_t i = 0; i < scene.size(); ++i) triangles_[i] = scene.triangle(i);
    const BBox box = grid_bounds(scene.bounds());
    top_ = GridFrame::over(box, grid_resolution(box, double(scene.size()), config.top_lambda, 256, 1 << 20));
    depth_ = config.max_depth;
    for (int a = 0; a < 3; ++a) {
        vres_[a] = top_.res[a] << depth_;
        voxel_[a] = top_.cell[a] / float(1 << depth_);  // a power of two: voxel planes fall on the top cells' planes
        inv_voxel_[a] = 1.0f / voxel_[a];
    }
    const CellLists top = insert_triangles(top_, triangles_);

    // 1. Base cells: each top cell subdivided on its own, then laid out in order.
    Build b{*this, {}, {}};
    const size_t tops = top_.cells();
    std::vector<LocalTree> trees(tops);
    parallel_for(tops, 16, [&](size_t lo, size_t hi) {
        for (size_t c = lo; c < hi; ++c) {
            const int32_t x = int32_t(c % size_t(top_.res[0])),
                          y = int32_t(c / size_t(top_.res[0]) % size_t(top_.res[1])),
                          z = int32_t(c / (size_t(top_.res[0]) * size_t(top_.res[1])));
            std::vector<uint32_t> ids(top.refs.begin() + top.offsets[c], top.refs.begin() + top.offsets[c + 1]);
            trees[c].entries.resize(1);
            b.subdivide(trees[c], 0, {x << depth_, y << depth_, z << depth_}, 1 << depth_, std::move(ids), 0);
        }
    });
    map_.resize(tops);
    for (size_t c = 0; c < tops; ++c) {
        const uint32_t entry_base = uint32_t(map_.size()) - 1, leaf_base = uint32_t(b.cells.size());
        auto relocate = [&](uint32_t e) {
            return e & kLeafBit ? kLeafBit | (leaf_base + (e & ~kLeafBit)) : entry_base + e;
        };
        map_[c] = relocate(trees[c].entries[0]);
        for (size_t i = 1; i < trees[c].entries.size(); ++i) map_.push_back(relocate(trees[c].entries[i]));
        for (auto& leaf : trees[c].leaves) b.cells.push_back(std::move(leaf));
        trees[c] = {};
    }
    base_cells_ = b.cells.size();
    b.parent.resize(b.cells.size());
    std::iota(b.parent.begin(), b.parent.end(), 0u);

    // 2. Merging, 3. expansion (each cell on its own: parallel and deterministic).
    b.merge();
    std::vector<uint32_t> final_id(b.cells.size(), 0);
    std::vector<uint32_t> roots;
    for (uint32_t c = 0; c < b.cells.size(); ++c)
        if (b.parent[c] == c) {
            final_id[c] = uint32_t(roots.size());
            roots.push_back(c);
        }
    cells_.resize(roots.size());
    parallel_for(roots.size(), 256, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            auto [elo, ehi] = b.expand(roots[i]);
            cells_[i] = {elo, ehi, 0, uint32_t(b.cells[roots[i]].tris.size())};
        }
    });
    // 4. References and the voxel map's leaves, now naming merged cells.
    uint32_t offset = 0;
    for (size_t i = 0; i < roots.size(); ++i) {
        cells_[i].begin = offset;
        offset += cells_[i].end;
        cells_[i].end = offset;
    }
    refs_.resize(offset);
    for (size_t i = 0; i < roots.size(); ++i)
        std::copy(b.cells[roots[i]].tris.begin(), b.cells[roots[i]].tris.end(), refs_.begin() + cells_[i].begin);
    for (uint32_t& e : map_)
        if (e & kLeafBit) e = kLeafBit | final_id[b.root_of(e & ~kLeafBit)];
}

uint32_t IrregularGrid::lookup(const Voxel& v) const {
    uint32_t e = map_[top_.index(v[0] >> depth_, v[1] >> depth_, v[2] >> depth_)];
    for (int shift = depth_ - 1; !(e & kLeafBit); --shift)
        e = map_[e + ((((v[0] >> shift) & 1) << 2) | (((v[1] >> shift) & 1) << 1) | ((v[2] >> shift) & 1))];
    return e & ~kLeafBit;
}

uint64_t IrregularGrid::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + map_.size() * sizeof(uint32_t) + cells_.size() * sizeof(Cell) +
           refs_.size() * sizeof(uint32_t);
}

AccelStats IrregularGrid::stats() const {
    size_t empty = 0;
    for (const Cell& c : cells_) empty += c.begin == c.end;
    const double n = std::max<double>(1, double(triangles_.size()));
    return {build_ms(),
            memory_bytes(),
            {{"top resolution x", top_.res[0]},
             {"top resolution y", top_.res[1]},
             {"top resolution z", top_.res[2]},
             {"virtual resolution x", vres_[0]},
             {"virtual resolution y", vres_[1]},
             {"virtual resolution z", vres_[2]},
             {"base cells", double(base_cells_)},
             {"cells", double(cells_.size())},
             {"empty cells", double(empty)},
             {"references per triangle", double(refs_.size()) / n},
             {"bytes per triangle", double(memory_bytes()) / n},
             {"build Mtris/s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

template <Query kQuery, bool kCount, class Box>
Hit IrregularGrid::trace_ray(const Ray& ray, TraversalCounters* counters) const {
    if (!is_traceable(ray) || triangles_.empty()) return Hit::miss();
    const DdaRay r(ray);
    float t0, t1;
    if (!clip_to_box(r, top_.lo, top_.hi(), t0, t1)) return Hit::miss();
    CellRayState<Box> s(ray);
    const CounterSink<kCount> sink{counters};
    float base[3];
    Voxel v;
    const Vec3 p0 = r.org + r.dir * t0;
    for (int a = 0; a < 3; ++a) {
        base[a] = top_.lo[a] - r.org[a];
        const float f = std::floor((p0[a] - top_.lo[a]) * inv_voxel_[a]);
        v[a] = int32_t(std::min(std::max(f, 0.0f), float(vres_[a] - 1)));
    }
    // Every step advances the voxel on the exit axis and never moves one back,
    // so a ray takes at most vres x + vres y + vres z steps.
    while (true) {
        const Cell& cell = cells_[lookup(v)];
        sink.node();
        if (test_cell_triangles<kQuery, kCount>(refs_.data() + cell.begin, cell.end - cell.begin, triangles_.data(), s,
                                                sink))
            break;
        float t_exit = std::numeric_limits<float>::infinity();
        int axis = 0;
        for (int a = 0; a < 3; ++a) {
            if (r.dir[a] == 0.0f) continue;
            const int32_t plane = r.dir[a] > 0.0f ? cell.hi[a] : cell.lo[a];
            const float t = (base[a] + float(plane) * voxel_[a]) * r.inv_dir[a];
            if (t < t_exit) {
                t_exit = t;
                axis = a;
            }
        }
        const int32_t next = r.dir[axis] > 0.0f ? cell.hi[axis] : cell.lo[axis] - 1;
        const bool last = next < 0 || next >= vres_[axis] || t_exit >= r.tmax;
        if (last || (s.best.is_hit() && s.best.t <= t_exit)) break;
        // The voxel beyond the exit face: across it on the exit axis, and on the
        // others where the exit point lies, kept on the face and never behind
        // the current voxel (rounding may not move the ray backwards, so every
        // voxel coordinate only advances and the walk ends).
        const Vec3 p = r.org + r.dir * t_exit;
        for (int a = 0; a < 3; ++a) {
            if (a == axis || r.dir[a] == 0.0f) continue;
            float f = std::floor((p[a] - top_.lo[a]) * inv_voxel_[a]);
            f = r.dir[a] > 0.0f ? std::max(f, float(v[a])) : std::min(f, float(v[a]));
            v[a] = int32_t(std::min(std::max(f, float(cell.lo[a])), float(cell.hi[a] - 1)));
        }
        v[axis] = next;
    }
    return s.best.is_hit() ? s.best : Hit::miss();
}

template <Query kQuery, bool kCount>
void IrregularGrid::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    for (size_t i = 0; i < rays.size(); ++i) {
        TraversalCounters* c = kCount ? counters + i : nullptr;
        hits[i] = config_.mailbox ? trace_ray<kQuery, kCount, Mailbox>(rays[i], c)
                                  : trace_ray<kQuery, kCount, NoMailbox>(rays[i], c);
    }
}

void IrregularGrid::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                                TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQuery, bool kCount>() {
        trace_rays<kQuery, kCount>(rays, hits, kCount ? counters : nullptr);
    });
}

void register_irregular_grid(std::vector<AccelInfo>& registry) {
    registry.push_back({"grid-irregular", "irregular grid (Pérard-Gayot et al. 2017): merged and expanded cells",
                        [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                            config.require_known({"top_lambda", "split", "max_depth", "mailbox"}, "grid-irregular");
                            IrregularGrid::Config c;
                            c.top_lambda =
                                positive_param(config, "top_lambda", c.top_lambda, 1e-4, 1e2, "grid-irregular");
                            c.split = int_param(config, "split", c.split, 1, 1 << 20, "grid-irregular");
                            c.max_depth = int_param(config, "max_depth", c.max_depth, 0, 10, "grid-irregular");
                            c.mailbox = flag_param(config, "mailbox", c.mailbox, "grid-irregular");
                            return std::make_unique<IrregularGrid>(scene, c);
                        },
                        /*reference=*/false, /*watertight=*/true});
}

}  // namespace raysift
