// Counting-sort construction of grid cell lists.
#include "raysift/accel/grid/cell_lists.h"

#include <utility>

#include "raysift/core/parallel.h"

namespace raysift {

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

CellLists insert_triangles(const GridFrame& frame, std::span<const Triangle> triangles, std::span<const uint32_t> ids) {
    std::vector<Pair> pairs;
    pairs.reserve(2 * ids.size());
    for (uint32_t id : ids) collect(frame, triangles[id], id, pairs);
    return sort_pairs(frame.cells(), std::span<const std::vector<Pair>>(&pairs, 1));
}

}  // namespace raysift
