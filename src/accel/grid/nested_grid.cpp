// NestedGrid (Jevans and Wyvill 1989; Klimaszewski and Sederberg 1997):
// built level by level, each level's grids in parallel; traced by one 3D-DDA
// per level, nested.
#include "accel/grid/nested_grid.h"

#include <algorithm>
#include <optional>

#include "accel/grid/cell_lists.h"
#include "accel/grid/cell_triangles.h"
#include "accel/grid/interleaved_walks.h"
#include "accel/grid/mailbox.h"
#include "raysift/core/parallel.h"
#include "geometry/triangle_lanes.h"

namespace raysift::grid {

namespace {

constexpr uint32_t kNoParent = ~0u;

/// Whether `box` is too small to divide: its overlap margin, set by the
/// float precision of its coordinates, would be over 1 % of it.
bool too_small_to_divide(const BBox& box) {
    const Vec3 d = box.diagonal();
    return GridFrame::over(box, {1, 1, 1}).margin > 0.01f * std::max({d.x, d.y, d.z});
}

}  // namespace

/// A grid to build: the cell it will replace, and the triangles of that cell.
struct NestedGrid::Job {
    BBox box;  ///< the part of the parent cell its triangles occupy (the root's: the scene's grid bounds)
    std::vector<uint32_t> ids;  ///< its triangles, ascending (empty for the root: all of them)
    std::vector<uint32_t> large;  ///< the parent cell's large triangles, ascending, kept in that cell
    uint32_t parent = kNoParent;
    uint32_t depth = 0;
};

/// A built grid: its frame and cell lists, and whether it separates its triangles.
struct NestedGrid::Built {
    GridFrame frame;
    CellLists lists;
    bool separates = true;
};

NestedGrid::NestedGrid(const Scene& scene, const Config& config) : config_(config), triangles_(scene.size()) {
    config_.max_depth = std::clamp(config_.max_depth, 0, kMaxLevels - 1);  // a ray's walk holds that many levels
    parallel_for(scene.size(), 1 << 14, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) triangles_[i] = scene.triangle(i);
    });
    const double n = double(std::max<size_t>(1, scene.size()));
    std::vector<Job> jobs(1);
    scene_box_ = grid_bounds(scene.bounds());
    jobs[0].box = scene_box_;
    if (config_.root_over_small) split_root(jobs[0], scene.bounds());
    while (!jobs.empty()) {
        // Each level shares reference_budget x n references, in proportion to each grid's triangles.
        double triangles = 0;
        for (const Job& j : jobs) triangles += j.parent == kNoParent && j.ids.empty() ? n : double(j.ids.size());
        const double budget_per_triangle = config.reference_budget * n / triangles;
        std::vector<Built> built(jobs.size());
        parallel_for(jobs.size(), 1, [&](size_t lo, size_t hi) {
            for (size_t j = lo; j < hi; ++j) built[j] = build_grid(jobs[j], budget_per_triangle);
        });
        jobs = place(jobs, built);
    }
    make_degenerate_unhittable(triangles_);
    const Grid& root = grids_.front();
    root_large_.resize(blocks_for(root.large_count));
    fill_blocks({refs_.data() + root.large_first, root.large_count}, triangles_, root_large_.data());
}

// The root job over the triangles that are not large in the scene's bounds
// (not grown: a floor spans them exactly), the large ones (the walls and
// floor of a room) kept in the root's own list; unchanged where there are
// none, or nothing else.
void NestedGrid::split_root(Job& root, const BBox& scene) const {
    std::vector<uint32_t> small;
    BBox bounds;
    for (uint32_t id = 0; id < triangles_.size(); ++id) {
        if (large_in(triangles_[id], scene)) {
            root.large.push_back(id);
        } else {
            small.push_back(id);
            bounds.extend(triangles_[id].bbox());
        }
    }
    if (root.large.empty() || small.empty()) {
        root.large.clear();
        return;
    }
    root.ids = std::move(small);
    root.box = grid_bounds(bounds);
}

NestedGrid::Built NestedGrid::build_grid(const Job& job, double budget_per_triangle) const {
    Built b;
    if (job.parent == kNoParent) {
        const double n = double(job.ids.empty() ? triangles_.size() : job.ids.size());
        const auto res = grid_resolution(job.box, n, config_.root_lambda);
        if (job.ids.empty()) {
            b.frame = GridFrame::over(job.box, fit_resolution_to_budget(job.box, res, budget_per_triangle * n, triangles_));
            b.lists = insert_triangles(b.frame, triangles_);
        } else {
            b.frame = GridFrame::over(
                job.box, fit_resolution_to_budget(job.box, res, budget_per_triangle * n, triangles_, job.ids));
            b.lists = insert_triangles(b.frame, triangles_, job.ids);
        }
        return b;
    }
    const double count = double(job.ids.size());
    const BBox& box = job.box;
    const auto res = grid_resolution(box, count, config_.lambda, 256, size_t(1) << 22);
    b.frame =
        GridFrame::over(box, fit_resolution_to_budget(box, res, budget_per_triangle * count, triangles_, job.ids));
    b.separates = false;
    if (b.frame.cells() == 1) return b;
    b.lists = insert_triangles(b.frame, triangles_, job.ids);
    for (size_t c = 0; c < b.frame.cells() && !b.separates; ++c) {
        const uint32_t k = b.lists.offsets[c + 1] - b.lists.offsets[c];
        b.separates = k > 0 && k < job.ids.size();
    }
    return b;
}

// The grid cell (x, y, z) of `f` becomes, or a job with no triangles where it
// stays a leaf: its small triangles, if more than max_leaf, go into a grid
// over the part of the cell they occupy; its large ones stay in the cell.
NestedGrid::Job NestedGrid::divide(const GridFrame& f, int x, int y, int z, std::span<const uint32_t> ids,
                                   uint32_t depth) const {
    Job job;
    const BBox cell = f.cell_box(x, y, z);
    if (ids.size() <= config_.max_leaf || int(depth) >= config_.max_depth || too_small_to_divide(cell)) return job;
    for (uint32_t id : ids) (large_in(triangles_[id], cell) ? job.large : job.ids).push_back(id);
    if (job.ids.size() <= config_.max_leaf) return {};
    job.box = occupied_bounds(f, x, y, z, triangles_, job.ids);
    job.depth = depth + 1;
    return job;
}

// Numbers the level's grids in order, fills their cells, and returns the
// next level's jobs. A grid that does not separate its triangles is
// dropped: its parent cell keeps them as a leaf.
std::vector<NestedGrid::Job> NestedGrid::place(const std::vector<Job>& jobs, std::vector<Built>& built) {
    auto leaf = [this](std::span<const uint32_t> ids) {
        const Cell c{uint32_t(refs_.size()), uint32_t(ids.size())};
        refs_.insert(refs_.end(), ids.begin(), ids.end());
        return c;
    };
    std::vector<Job> next;
    for (size_t j = 0; j < jobs.size(); ++j) {
        const Job& job = jobs[j];
        Built& b = built[j];
        if (!b.separates) {
            std::vector<uint32_t> all(job.ids.size() + job.large.size());
            std::merge(job.ids.begin(), job.ids.end(), job.large.begin(), job.large.end(), all.begin());
            cells_[job.parent] = leaf(all);
            continue;
        }
        const uint32_t g = uint32_t(grids_.size());
        const Cell large = leaf(job.large);
        grids_.push_back({b.frame, uint32_t(cells_.size()), job.depth, large.first, large.count});
        if (job.parent != kNoParent) cells_[job.parent] = {g, Cell::kSubGrid};
        const GridFrame& f = b.frame;
        for (int z = 0; z < f.res[2]; ++z)
            for (int y = 0; y < f.res[1]; ++y)
                for (int x = 0; x < f.res[0]; ++x) {
                    const size_t c = f.index(x, y, z);
                    const auto ids = std::span(b.lists.refs)
                                         .subspan(b.lists.offsets[c], b.lists.offsets[c + 1] - b.lists.offsets[c]);
                    Job child = divide(f, x, y, z, ids, job.depth);
                    if (!child.ids.empty()) {
                        child.parent = uint32_t(cells_.size());
                        next.push_back(std::move(child));
                        cells_.emplace_back();
                    } else {
                        cells_.push_back(leaf(ids));
                    }
                }
        b = {};  // its lists are placed: free them before the next level
    }
    return next;
}

uint64_t NestedGrid::memory_bytes() const {
    return triangles_.size() * sizeof(Triangle) + grids_.size() * sizeof(Grid) + cells_.size() * sizeof(Cell) +
           refs_.size() * sizeof(uint32_t) + root_large_.size() * sizeof(TriangleBlock);
}

AccelStats NestedGrid::stats() const {
    size_t empty = 0, leaves = 0;
    uint32_t depth = 0;
    for (const Cell& c : cells_) {
        leaves += !c.is_grid();
        empty += c.count == 0;
    }
    for (const Grid& g : grids_) depth = std::max(depth, g.depth);
    const double n = std::max<double>(1, double(triangles_.size()));
    const GridFrame& root = grids_.front().frame;
    return {build_ms(),
            memory_bytes(),
            {{"root_resolution_x", root.res[0]},
             {"root_resolution_y", root.res[1]},
             {"root_resolution_z", root.res[2]},
             {"grids", double(grids_.size())},
             {"levels", double(depth + 1)},
             {"cells", double(cells_.size())},
             {"leaf_cells", double(leaves)},
             {"empty_cells", double(empty)},
             {"refs_per_triangle", double(refs_.size()) / n},
             {"bytes_per_triangle", double(memory_bytes()) / n},
             {"build_mtris_per_s", build_ms() > 0 ? double(triangles_.size()) / (build_ms() * 1e3) : 0.0}}};
}

// One ray's walk down the hierarchy, a cell at a time: a stack of 3D-DDAs,
// one per level entered (at most max_depth + 1). A cell that is a grid has
// its large triangles tested, then the ray is clipped to the grid's box (an
// axis the ray runs parallel to does not reject it, see TwoLevelGrid) and
// the grid's own DDA is pushed, from where the ray entered the cell; its
// last cell accepts what the parent cell accepts. A cell is finished when
// its triangles or its grid are done: the ray ends there if its closest hit
// so far lies before the cell's accept distance, or the level was on its
// last cell and the root is reached; a finished last cell pops its level and
// finishes the parent's cell.
template <Query kQuery, bool kCount, class Box>
struct NestedGrid::RayWalk {
    struct Level {
        DdaCursor dda;
        const Cell* cells;
        float t_last;    ///< what the level's last cell accepts
        float t_accept;  ///< what the current cell accepts
    };

    const NestedGrid& g;
    DdaRay r;
    CellRayState<Box> s;
    CounterSink<kCount> sink;
    int depth = 0;
    Level levels[kMaxLevels];

    RayWalk(const NestedGrid& grid, const Ray& ray, TraversalCounters* counters)
        : g(grid), r(ray), s(ray, grid.config_.simd), sink{counters} {}

    /// Tests the root's large triangles and enters the root grid from t0.
    /// Returns true when the ray is done before that (a hit of an any query,
    /// or it misses the root grid's box).
    bool begin(float t0) {
        const Grid& root = g.grids_.front();
        if (root.large_count) {  // in no other cell: no mailbox needed
            sink.triangle(root.large_count);
            const uint32_t n = uint32_t(g.root_large_.size());
            const bool found = s.lanes ? intersect_block_run<true, kQuery>(g.root_large_.data(), n, s.ray, s.tmin, s.best)
                                       : intersect_block_run<false, kQuery>(g.root_large_.data(), n, s.ray, s.tmin, s.best);
            if (kQuery == Query::any && found) return true;
        }
        float l0, l1;
        if (!clip_to_box(r, root.frame.lo, root.frame.hi(), l0, l1)) return true;
        enter(root, std::max(l0, t0), r.tmax);
        return false;
    }

    void enter(const Grid& grid, float t_start, float t_last) {
        Level& l = levels[depth];
        l.dda.start(grid.frame, r, t_start);
        l.cells = g.cells_.data() + grid.first_cell;
        l.t_last = t_last;
    }

    /// refs_[first, first + count), out of line (test_cell_triangles_apart).
    bool test_refs(uint32_t first, uint32_t count) {
        return test_cell_triangles_apart<kQuery, kCount>(g.refs_.data() + first, count, g.triangles_.data(), s, sink);
    }

    /// Visits one cell. Returns true when the ray is done. Inlined into the walks' loop.
    [[gnu::always_inline]] bool step() {
        Level& l = levels[depth];
        l.dda.pick(r.tmax);
        l.t_accept = l.dda.last ? l.t_last : l.dda.t_exit;
        sink.node();
        const Cell c = l.cells[l.dda.cell];
        if (c.is_grid()) {
            const Grid& child = g.grids_[c.first];
            if (child.large_count && test_refs(child.large_first, child.large_count)) return true;
            float l0, l1;
            if (clip_to_box(r, child.frame.lo, child.frame.hi(), l0, l1, /*parallel_axes_reject=*/false) &&
                l1 >= l.dda.t_enter && l0 <= l.dda.t_exit) {
                ++depth;
                enter(child, std::max(l0, l.dda.t_enter), l.t_accept);
                return false;
            }
        } else if (c.count && test_refs(c.first, c.count)) {
            return true;
        }
        return finish();
    }

    /// The current cell of the deepest level is done: end the ray, step on, or pop.
    bool finish() {
        while (true) {
            Level& l = levels[depth];
            if (s.best.is_hit() && s.best.t <= l.t_accept) return true;
            if (!l.dda.last) {
                l.dda.advance();
                return false;
            }
            if (depth == 0) return true;
            --depth;
        }
    }

    Hit hit() const { return s.best.is_hit() ? s.best : Hit::miss(); }
};

// The rays of a chunk, four at a time, one cell of each in turn (interleaved_walks.h).
template <Query kQuery, bool kCount, class Box>
void NestedGrid::trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const {
    walk_interleaved<4, RayWalk<kQuery, kCount, Box>>(rays, hits, [&](size_t i, auto& walk) {
        const Ray& ray = rays[i];
        if (!is_traceable(ray) || triangles_.empty()) return false;
        const DdaRay r(ray);
        float t0, t1;
        if (!clip_to_box(r, scene_box_.lo, scene_box_.hi, t0, t1)) return false;
        walk.emplace(*this, ray, kCount ? counters + i : nullptr);
        return !walk->begin(t0);  // done on entry when its large triangles end it
    });
}

void NestedGrid::trace_chunk(Query query, TraceMode, std::span<const Ray> rays, std::span<Hit> hits,
                             TraversalCounters* counters) const {
    dispatch_kernel(query, counters, [&]<Query kQuery, bool kCount>() {
        if (config_.mailbox)
            trace_rays<kQuery, kCount, Mailbox>(rays, hits, counters);
        else
            trace_rays<kQuery, kCount, NoMailbox>(rays, hits, counters);
    });
}

void register_nested_grid(std::vector<AccelInfo>& registry) {
    AccelInfo& info = registry.emplace_back(
        AccelInfo{.name = "grid-nested",
                  .description = "nested grids (Jevans and Wyvill 1989): crowded cells are grids, to any depth",
                  .factory = [](const Scene& scene, const AccelConfig& config) -> std::unique_ptr<Accel> {
                      config.require_known({"lambda", "root_lambda", "max_leaf", "max_depth", "root", "mailbox", "kernel"});
                      NestedGrid::Config c;
                      c.lambda = config.number("lambda", c.lambda, {1e-2, 1e2});
                      c.root_lambda = config.number("root_lambda", c.root_lambda, {1e-4, 1e2});
                      c.max_leaf = uint32_t(config.whole_number("max_leaf", c.max_leaf, {1, 1000}));
                      c.max_depth = int(config.whole_number("max_depth", c.max_depth, {0, 10}));
                      c.root_over_small = config.choice("root", "small", {"small", "scene"}) == "small";
                      read_cell_options(config, c);
                      return std::make_unique<NestedGrid>(scene, c);
                  },
                  .capabilities = {.counts_traversal = true, .has_packets = false}});
    add_cell_variants(info);
    info.add_variant("scene-root", {.params = {{"root", "scene"}}});
}

}  // namespace raysift::grid
