// TraversalCounters: what one ray cost a structure, for heatmaps and for
// explaining why one structure beats another. Kernels take a template flag
// that compiles the counting away on the fast path.
#pragma once

#include <cstdint>

namespace raysift {

struct TraversalCounters {
    uint32_t nodes = 0;      ///< inner nodes, cells or voxels visited
    uint32_t triangles = 0;  ///< ray/triangle tests performed

    uint32_t total() const { return nodes + triangles; }
};

/// Increments a counter only when counting is compiled in.
template <bool kCount>
struct CounterSink {
    TraversalCounters* c = nullptr;
    void node(uint32_t n = 1) const { if constexpr (kCount) c->nodes += n; }
    void triangle(uint32_t n = 1) const { if constexpr (kCount) c->triangles += n; }
};

}  // namespace raysift
