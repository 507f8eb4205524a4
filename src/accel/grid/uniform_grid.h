// UniformGrid: one regular grid of cells over the scene, each cell listing
// the triangles that overlap it; traversed by 3D-DDA (Amanatides and Woo
// 1987) with per-ray mailboxing.
//
// Build: resolution by the density rule (grid_frame.h), lowered where the
// triangles' bounding boxes would make more references than the reference
// budget (fit_resolution_to_budget), each triangle
// inserted into the cells it really overlaps (Akenine-Möller's SAT test, not
// its bounding box), cells stored compactly by a counting sort: one
// reference array, one offset per cell. O(n + references + cells) time,
// parallel over triangles, deterministic for any thread count (fixed chunks
// concatenated in order). Traversal: O(cells crossed + triangles in them).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "raysift/accel/accel.h"
#include "accel/grid/grid_frame.h"

namespace raysift::grid {

class UniformGrid final : public Accel {
public:
    struct Config {
        /// Cells per triangle. Measured on the shared scenes (docs/grids.md):
        /// primary-ray speed is flat between 2 and 8, and build time and memory grow with it.
        double lambda = 4.0;
        /// References per triangle the grid may make, counted by the cells
        /// the triangles' bounding boxes reach (fit_resolution_to_budget):
        /// where the density rule's cells would exceed it, there are fewer.
        /// The shared scenes reach 3 to 6; copies of one triangle or
        /// overlapping coplanar ones would reach n x cells.
        double reference_budget = 16;
        /// Per-ray mailboxing; off only to measure what it saves.
        bool mailbox = true;
        /// Cell triangles through the lane kernel (kernel=simd) or the scalar test (kernel=scalar).
        bool simd = true;
    };

    UniformGrid(const Scene& scene, const Config& config);

    uint64_t memory_bytes() const override;
    AccelStats stats() const override;

    const GridFrame& frame() const { return frame_; }
    /// offsets()[c] .. offsets()[c + 1] index refs() for cell c.
    const std::vector<uint32_t>& offsets() const { return offsets_; }
    const std::vector<uint32_t>& refs() const { return refs_; }

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;

private:
    template <Query kQuery, bool kCount, class Box>
    Hit trace_ray(const Ray& ray, TraversalCounters* counters) const;

    Config config_;
    GridFrame frame_;
    std::vector<Triangle> triangles_;
    std::vector<uint32_t> offsets_;
    std::vector<uint32_t> refs_;
};

/// Registers "grid".
void register_uniform_grid(std::vector<AccelInfo>& registry);

}  // namespace raysift::grid
