// IrregularGrid: a grid of box-shaped cells of varying sizes over a fine
// virtual grid, after Pérard-Gayot, Kalojanov and Slusallek, "GPU Ray
// Tracing using Irregular Grids", Eurographics 2017, here on the CPU.
//
// The triangles large in the scene's bounds (spanning them on two axes: a
// room's floor and walls) are set apart as blocks every ray tests first, and
// the grid is built over the others (large=apart), as grid-nested's root.
// Build, in four steps, each parallel and deterministic for any thread count:
//  1. base cells: a two-level grid (Kalojanov et al. 2011) whose every top
//     cell (density rule, top_lambda) is split into 2^d cells per axis, d from
//     the cell's triangle count (leaf_lambda), at most max_depth and lowered
//     until the cell fits its share of the reference budget; then every base
//     cell that still holds more than refine_leaf triangles is split in
//     octants, again and again, while the split separates its triangles (as
//     in Jevans and Wyvill's adaptive subdivision, but on powers of two), so
//     a small dense object in a huge cell is divided as finely as it would be
//     alone; every base cell is aligned to one virtual grid of top resolution
//     x 2^(max_depth + refine_depth) voxels per axis; triangles inserted by
//     the SAT test, counting-sorted;
//  2. merging, axis by axis in rounds: every cell whose neighbour across its
//     upper face has the same face and whose union costs less (SAH-like,
//     area x (1 + triangles); empty space always merges) asks to absorb it; a
//     cell that is itself asked for does not absorb in that round, so no two
//     merges touch the same cell and every round runs in parallel;
//  3. expansion: each cell's box is grown, face by face, over neighbouring
//     cells whose triangles are a subset of its own, so a ray leaving the
//     grown box has met no triangle the cell did not test, and steps further;
//  4. the voxel map: per top cell its level d and first base cell, and per
//     base cell its merged cell or its octants: a lookup is two loads, and
//     one more per octant level where the base was refined;
//  then the triangles are renumbered in the order the cells first name them
//  (hits still name scene triangles), so neighbouring cells gather nearby ones.
// O(n + references + base cells x rounds). Traversal: look the current voxel
// up (from the deepest octant node it shares with the ray's last voxel),
// test the cell's triangles (its references, gathered, by default; or its
// own TriangleBlocks, triangles=blocks), accept a hit up to where the ray leaves the
// cell's grown box, and step to the voxel beyond that exit point (both in
// double, where the lattice's planes are exact at any distance from the
// grid's corner); a chunk's rays walk four at a time, a cell of each in turn.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/grid/cell_lists.h"
#include "accel/grid/grid_frame.h"
#include "geometry/triangle_lanes.h"

namespace raysift::grid {

class IrregularGrid final : public Accel {
public:
    struct Config {
        /// Top cells per triangle (docs/grids.md).
        double top_lambda = 1.0 / 8.0;
        /// Base cells per triangle inside a top cell, before merging. 1 builds twice as fast and
        /// traces Sponza as fast, but leaves the teapot in the stadium coarse (docs/grids.md).
        double leaf_lambda = 2.0;
        /// Finest level of the uniform split of a top cell (2^max_depth base cells per axis at most).
        int max_depth = 6;
        /// Octant levels a base cell may be refined by below that (0: none): voxels are
        /// 2^-(max_depth + refine_depth) of a top cell per axis, capped at 2^30 voxels per axis.
        int refine_depth = 14;
        /// A base cell with more triangles than this is split in octants (docs/grids.md).
        uint32_t refine_leaf = 8;
        /// References per triangle the base cells may make, counted by
        /// bounding boxes (fit_resolution_to_budget): the top grid fits it,
        /// and each top cell's level is lowered until it fits the cell's
        /// share, in proportion to its references. At 32 the shared scenes
        /// keep their cells within 1 % of triangle tests (16: 3 % more on
        /// Crytek Sponza); copies of one triangle made 2,000 per triangle.
        double reference_budget = 32;
        bool mailbox = true;
        /// Each cell's triangles copied into its own TriangleBlocks (triangles=blocks), tested with
        /// one contiguous load per four, without the mailbox; or read through references into one
        /// shared array and gathered (triangles=refs, the default: blocks cost about three times
        /// the memory on real scenes for a gain within the noise there). docs/grids.md has both's figures.
        bool blocks = false;
        /// The triangles large in the scene's bounds (a room's floor and walls) set apart as
        /// blocks that every ray tests first, the grid built over the others (large=apart), or
        /// in the grid's cells as the others (large=cells). docs/grids.md has both's figures.
        bool large_apart = true;
        /// Cell triangles through the lane kernel (kernel=simd) or the scalar test (kernel=scalar).
        bool simd = true;
    };

    /// A merged cell: its grown box in voxels [lo, hi) and its triangles.
    struct Cell {
        std::array<int32_t, 3> lo, hi;
        uint32_t begin, end;  ///< refs[begin, end)
    };

    IrregularGrid(const Scene& scene, const Config& config);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    const std::vector<Cell>& cells() const { return cells_; }
    /// Cell c's triangles are refs()[c.begin, c.end), ascending, in the grid's
    /// own numbering: its triangle i is scene triangle scene_id(i).
    const std::vector<uint32_t>& refs() const { return refs_; }
    uint32_t scene_id(uint32_t i) const { return scene_ids_[i]; }
    /// The cell holding voxel v.
    uint32_t lookup(const std::array<int32_t, 3>& v) const { return slot_at(v); }
    /// What a ray's last lookup went through: its voxel, the shift of the
    /// bits that chose its uniform base cell and of its leaf, and per octant
    /// level passed the node whose child bit `shift` chose.
    struct LookupPath {
        std::array<int32_t, 3> v{};
        int32_t base_shift = -1;  ///< -1: no lookup yet
        int32_t leaf_shift = 0;
        uint32_t leaf = 0;
        uint32_t node[32];
    };
    /// The cell holding voxel v, the lookup resumed from `path` (a ray's walk does this).
    uint32_t lookup(const std::array<int32_t, 3>& v, LookupPath& path) const { return slot_near(v, path); }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    struct Build;
    struct BaseCells;
    struct Refinement;
    /// A top cell in the voxel map: its uniform base cells are slots first .. first + 8^level, 2^level per axis.
    struct TopEntry {
        uint32_t first;
        uint32_t level;
    };
    /// A slot with this bit holds octants: slots (s & ~kOctants) + (x | y << 1 | z << 2).
    static constexpr uint32_t kOctants = 1u << 31;
    /// The slot value of voxel v: its base cell while building, its merged cell after.
    uint32_t slot_at(const std::array<int32_t, 3>& v) const {
        const TopEntry e = top_map_[top_.index(v[0] >> depth_, v[1] >> depth_, v[2] >> depth_)];
        const int32_t mask = (1 << depth_) - 1;
        int32_t shift = depth_ - int32_t(e.level);
        const uint32_t x = uint32_t((v[0] & mask) >> shift), y = uint32_t((v[1] & mask) >> shift),
                       z = uint32_t((v[2] & mask) >> shift);
        uint32_t s = slots_[e.first + (((z << e.level) + y) << e.level) + x];
        while (s & kOctants) {
            --shift;
            s = slots_[(s & ~kOctants) + uint32_t((v[0] >> shift) & 1) + (uint32_t((v[1] >> shift) & 1) << 1) +
                       (uint32_t((v[2] >> shift) & 1) << 2)];
        }
        return s;
    }
    /// slot_at(v), resumed from the deepest octant node that holds both v
    /// and the voxel of the ray's last lookup: the voxel beyond a cell's
    /// face mostly lies in the same octant a level or two up, so most of
    /// the dependent loads from the top map down are skipped.
    [[gnu::always_inline]] uint32_t slot_near(const std::array<int32_t, 3>& v, LookupPath& p) const {
        const uint32_t diff = uint32_t((v[0] ^ p.v[0]) | (v[1] ^ p.v[1]) | (v[2] ^ p.v[2]));
        const int32_t high = diff ? 31 - __builtin_clz(diff) : -1;  // the highest bit that differs
        int32_t shift;
        uint32_t s;
        if (high >= p.base_shift) {
            const TopEntry e = top_map_[top_.index(v[0] >> depth_, v[1] >> depth_, v[2] >> depth_)];
            const int32_t mask = (1 << depth_) - 1;
            shift = depth_ - int32_t(e.level);
            const uint32_t x = uint32_t((v[0] & mask) >> shift), y = uint32_t((v[1] & mask) >> shift),
                           z = uint32_t((v[2] & mask) >> shift);
            s = slots_[e.first + (((z << e.level) + y) << e.level) + x];
            p.base_shift = shift;
        } else if (high < p.leaf_shift) {
            p.v = v;
            return p.leaf;  // the same leaf
        } else {
            shift = high;
            s = slots_[p.node[shift] + octant_of(v, shift)];
        }
        while (s & kOctants) {
            --shift;
            p.node[shift] = s & ~kOctants;
            s = slots_[p.node[shift] + octant_of(v, shift)];
        }
        p.v = v;
        p.leaf_shift = shift;
        p.leaf = s;
        return s;
    }
    static uint32_t octant_of(const std::array<int32_t, 3>& v, int32_t shift) {
        return uint32_t((v[0] >> shift) & 1) | (uint32_t((v[1] >> shift) & 1) << 1) | (uint32_t((v[2] >> shift) & 1) << 2);
    }
    CellLists base_cells(const CellLists& top, double budget);
    /// The base cells of top cell (x, y, z) at `level`: 2^level per axis, on the voxel planes.
    GridFrame base_frame(int x, int y, int z, int level) const;
    BaseCells refine(const CellLists& uniform);
    void refine_cell(Refinement& out, const std::array<int32_t, 3>& lo, int32_t size, std::span<const uint32_t> ids,
                     int levels, double budget, uint32_t& slot) const;
    /// Lattice plane k on `axis` (the grid's corner + k voxels, in double), rounded to float.
    float voxel_plane(int axis, int32_t k) const;
    /// The octants of the base cell of `size` voxels at lo, on the voxel planes.
    GridFrame octant_frame(const std::array<int32_t, 3>& lo, int32_t size) const;
    double occupancy_zoom(const CellLists& top, size_t t, int x, int y, int z) const;
    void build_cells(Build& b);
    /// triangles=blocks: each cell's triangles copied into its blocks, in refs_' order.
    void build_blocks();
    /// The triangles renumbered in the order the cells first name them (refs_ and triangles_ after it).
    void renumber_triangles();
    void split_large(const BBox& scene, std::vector<uint32_t>& large, std::vector<uint32_t>& small) const;
    template <Query kQuery, bool kCount, class Box>
    struct RayWalk;
    template <Query kQuery, bool kCount, class Box>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    Config config_;
    GridFrame top_;
    int depth_ = 0;                  ///< finest level below the top cells
    std::array<int32_t, 3> vres_{};  ///< voxels per axis
    Vec3 voxel_;                     ///< voxel size
    std::vector<Triangle> triangles_;  ///< in the grid's numbering (renumber_triangles)
    std::vector<uint32_t> scene_ids_;  ///< triangles_[i] is scene triangle scene_ids_[i]
    std::vector<TopEntry> top_map_;  ///< voxel map, first level: per top cell
    /// voxel map, further levels: per uniform base cell, then per octant, its merged cell or kOctants | its octants
    std::vector<uint32_t> slots_;
    std::vector<Cell> cells_;
    std::vector<uint32_t> refs_;
    /// triangles=blocks: cell i's triangles are blocks_[block_first_[i], block_first_[i + 1]), refs_' order
    std::vector<uint32_t> block_first_;
    std::vector<TriangleBlock> blocks_;
    std::vector<TriangleBlock> large_;  ///< large=apart: the triangles set apart, tested first by every ray
    uint32_t large_count_ = 0;
    BBox scene_box_;  ///< where a ray must pass to meet any triangle
    size_t base_cells_ = 0;  ///< cells before merging
    size_t octant_nodes_ = 0;  ///< base cells split in octants
};

/// Registers "grid-irregular".
void register_irregular_grid(std::vector<AccelInfo>& registry);

}  // namespace raysift::grid
