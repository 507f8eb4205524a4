// raysift trace's data-parallel tracer over MPI ranks (trace_mpi.cpp), in a
// build with MPI: one part of the scene per rank, rays forwarded between them.
#pragma once

#ifdef RAYSIFT_HAVE_MPI

#include <span>
#include <string>
#include <vector>

#include "mpi_session.h"
#include "raysift/accel/accel.h"
#include "raysift/geometry/scene.h"

namespace raysift::cli {

/// One rank's share of a data-parallel trace.
struct RankShare {
    uint64_t triangles = 0, memory_bytes = 0, visits = 0, forwards = 0;
    double trace_seconds = 0, build_ms = 0;
};

struct DistributedTrace {
    std::vector<Hit> hits;         ///< on rank 0: one per ray, the whole scene's prim ids
    std::vector<RankShare> ranks;  ///< on rank 0: one per rank
    // This rank's own figures.
    uint64_t triangles = 0, memory_bytes = 0, visits = 0, forwards = 0;
    double trace_seconds = 0, build_ms = 0;
    double seconds = 0;  ///< the whole distributed trace, from the barrier to the gathered hits
    int rounds = 0;
};

/// Traces `rays` (read by every rank) with one part of `scene` per rank.
DistributedTrace trace_over_ranks(const MpiSession& session, Scene scene, std::span<const Ray> rays, Query query,
                                  const std::string& accel_name, const AccelConfig& config);

}  // namespace raysift::cli

#endif
