// IrregularGrid: a grid of box-shaped cells of varying sizes over a fine
// virtual grid, after Pérard-Gayot, Kalojanov and Slusallek, "GPU Ray
// Tracing using Irregular Grids", Eurographics 2017, here on the CPU.
//
// Build, in four steps:
//  1. a coarse top grid (density rule, top_lambda), each non-empty top cell
//     subdivided octree-like while it holds more than `split` triangles, down
//     to a common finest level: the leaves are cells aligned to a virtual
//     grid of top resolution x 2^depth voxels per axis;
//  2. merging: neighbouring cells whose union is a box are merged, axis by
//     axis, in rounds, while the SAH-like cost area x (1 + triangles) of the
//     union is below the sum of the two (empty space merges always);
//  3. expansion: each cell's box is grown, face by face, over neighbouring
//     cells whose triangles are a subset of its own, so a ray leaving the
//     grown box has met no triangle the cell did not test, and steps further;
//  4. the voxel map: the octree-like hierarchy of step 1 with each leaf
//     naming its merged cell.
// Traversal: look the current voxel up, test the cell's triangles, accept a
// hit up to where the ray leaves the cell's grown box, and step to the voxel
// beyond that exit point. O(cells crossed x depth) per ray.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/accel/grid/grid_frame.h"

namespace raysift {

class IrregularGrid final : public Accel {
public:
    struct Config {
        /// Top cells per triangle (docs/grids.md).
        double top_lambda = 1.0 / 8.0;
        /// A base cell with more triangles is split in eight, down to max_depth.
        int split = 4;
        /// Finest level below a top cell: voxels are 2^-max_depth of a top cell per axis.
        int max_depth = 6;
        bool mailbox = true;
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
    /// The cell holding voxel v.
    uint32_t lookup(const std::array<int32_t, 3>& v) const;

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    struct Build;
    template <Query kQuery, bool kCount, class Box>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;
    template <Query kQuery, bool kCount>
    void trace_rays(std::span<const Ray> rays, std::span<Hit> hits, TraversalCounters* counters) const;

    static constexpr uint32_t kLeafBit = 0x80000000u;

    Config config_;
    GridFrame top_;
    int depth_ = 0;                  ///< finest level below the top cells
    std::array<int32_t, 3> vres_{};  ///< voxels per axis
    Vec3 voxel_, inv_voxel_;         ///< voxel size and its reciprocal
    std::vector<Triangle> triangles_;
    std::vector<uint32_t> map_;  ///< voxel map: per top cell its root, then inner nodes' children
    std::vector<Cell> cells_;
    std::vector<uint32_t> refs_;
    size_t base_cells_ = 0;  ///< cells before merging
};

/// Registers "grid-irregular".
void register_irregular_grid(std::vector<AccelInfo>& registry);

}  // namespace raysift
