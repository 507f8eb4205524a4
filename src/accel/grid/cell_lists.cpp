// Counting-sort construction of grid cell lists.
#include "accel/grid/cell_lists.h"

#include <utility>

#include "raysift/core/parallel.h"

namespace raysift::grid {

namespace {

using Pair = std::pair<uint32_t, uint32_t>;  // (cell, triangle)

// Counting sort of the pairs by cell, keeping their order within a cell.
// Offsets are counted shifted by one, turned into starts by a prefix sum,
// advanced while scattering, then shifted back: no second array of cursors.
CellLists sort_pairs(size_t cells, std::span<const std::vector<Pair>> chunks) {
    CellLists out;
    out.offsets.assign(cells + 1, 0);
    for (const auto& chunk : chunks)
        for (const Pair& p : chunk) ++out.offsets[p.first + 1];
    for (size_t c = 0; c < cells; ++c) out.offsets[c + 1] += out.offsets[c];
    out.refs.resize(out.offsets[cells]);
    for (const auto& chunk : chunks)
        for (const Pair& p : chunk) out.refs[out.offsets[p.first]++] = p.second;
    for (size_t c = cells; c > 0; --c) out.offsets[c] = out.offsets[c - 1];
    out.offsets[0] = 0;
    return out;
}

void collect(const GridFrame& frame, const Triangle& t, uint32_t id, std::vector<Pair>& out) {
    for_each_overlapped_cell(frame, t.v0, t.v1, t.v2, [&](int x, int y, int z) {
        out.push_back({uint32_t(frame.index(x, y, z)), id});
    });
}

}  // namespace

CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles) {
    constexpr size_t kGrain = 4096;
    std::vector<std::vector<Pair>> chunks((triangles.size() + kGrain - 1) / kGrain);
    parallel_for(triangles.size(), kGrain, [&](size_t lo, size_t hi) {
        auto& out = chunks[lo / kGrain];
        out.reserve(2 * (hi - lo));
        for (size_t i = lo; i < hi; ++i) collect(frame, triangles[i], uint32_t(i), out);
    });
    return sort_pairs(frame.cells(), chunks);
}

// Each fixed chunk of coarse cells collects its (cell, triangle) pairs and
// counts them per cell; a prefix over the chunks places each chunk's
// references, and each chunk then sorts its own pairs into place. Triangles
// stay in ascending id order within a cell (the coarse lists are).
CellLists insert_into_sub_grids(const CellLists& coarse, std::span<const GridFrame> frames,
                                std::span<const uint32_t> first_cell, uint32_t total_cells,
                                std::span<const Triangle> triangles) {
    constexpr size_t kCoarseCellsPerChunk = 64;
    const size_t cells = frames.size(), chunks = (cells + kCoarseCellsPerChunk - 1) / kCoarseCellsPerChunk;
    CellLists out;
    out.offsets.assign(size_t(total_cells) + 1, 0);
    uint32_t* counts = out.offsets.data();
    std::vector<std::vector<Pair>> pairs(chunks);
    parallel_for(cells, kCoarseCellsPerChunk, [&](size_t lo, size_t hi) {
        std::vector<Pair>& chunk = pairs[lo / kCoarseCellsPerChunk];
        chunk.reserve(4 * size_t(coarse.offsets[hi] - coarse.offsets[lo]));
        for (size_t c = lo; c < hi; ++c) {
            const GridFrame& f = frames[c];
            for (uint32_t r = coarse.offsets[c]; r < coarse.offsets[c + 1]; ++r) {
                const uint32_t id = coarse.refs[r];
                const Triangle& t = triangles[id];
                for_each_overlapped_cell(f, t.v0, t.v1, t.v2, [&](int x, int y, int z) {
                    const uint32_t cell = first_cell[c] + uint32_t(f.index(x, y, z));
                    ++counts[cell];
                    chunk.push_back({cell, id});
                });
            }
        }
    });
    std::vector<size_t> chunk_base(chunks + 1, 0);
    for (size_t k = 0; k < chunks; ++k) chunk_base[k + 1] = chunk_base[k] + pairs[k].size();
    out.refs.resize(chunk_base[chunks]);
    parallel_for(chunks, 1, [&](size_t lo, size_t hi) {
        for (size_t k = lo; k < hi; ++k) {
            const uint32_t first = first_cell[k * kCoarseCellsPerChunk];
            const uint32_t last = k + 1 < chunks ? first_cell[(k + 1) * kCoarseCellsPerChunk] : total_cells;
            // Counts to starts, advanced while scattering (each becomes its cell's end), then shifted back.
            const uint32_t base = uint32_t(chunk_base[k]);
            uint32_t start = base;
            for (uint32_t l = first; l < last; ++l) {
                const uint32_t n = counts[l];
                counts[l] = start;
                start += n;
            }
            for (const Pair& p : pairs[k]) out.refs[counts[p.first]++] = p.second;
            for (uint32_t l = last; l > first + 1; --l) counts[l - 1] = counts[l - 2];
            if (last > first) counts[first] = base;
            std::vector<Pair>().swap(pairs[k]);
        }
    });
    out.offsets[total_cells] = uint32_t(out.refs.size());
    return out;
}

CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles, std::span<const uint32_t> ids) {
    std::vector<Pair> pairs;
    pairs.reserve(2 * ids.size());
    for (uint32_t id : ids) collect(frame, triangles[id], id, pairs);
    return sort_pairs(frame.cells(), std::span<const std::vector<Pair>>(&pairs, 1));
}

}  // namespace raysift::grid
