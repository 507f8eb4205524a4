// raysift render's frames, rendered here or over MPI ranks: the figures a
// render reports, and (in a build with MPI) the image-parallel renderer of
// render_farm_mpi.cpp, where rank 0 hands (frame, tile) units to every rank
// on demand and writes each frame as its last tile arrives.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "mpi_session.h"
#include "raysift/render/integrator.h"
#include "raysift/render/render_job.h"

namespace raysift::cli {

/// What rendering the frames cost, summed over frames (and ranks).
struct FrameFigures {
    std::array<RayKindStats, kRayKinds> kinds{};
    uint64_t dropped = 0;
    int written = 0, skipped = 0;  ///< frames written, and frames found already written

    void add(const IntegratorResult& r);
};

/// Writes an image through a hidden temporary file renamed into place, so
/// that a frame on disk is always whole (a restarted animation trusts it).
void write_frame(const std::string& path, const FloatImage& image, float exposure);
/// The temporary file write_frame writes `path` through: DIR/.NAME.partial.EXT.
std::string partial_path(const std::string& path);

/// How the ranks share the frames.
struct FarmOptions {
    int tile_size = 64;
    double rank_timeout = 300;  ///< seconds a rank may hold a unit before it counts as lost
    float exposure = 0;
    bool skip_written = false;  ///< frames whose image exists are not rendered again
};

/// One rank's share, gathered on rank 0.
struct RankFigures {
    uint64_t units = 0, rays = 0;
    double busy_seconds = 0;  ///< rendering, of the wall time
};

struct FarmResult {
    FrameFigures frames;
    std::vector<RankFigures> ranks;  ///< on rank 0: one per rank
    std::vector<int> lost_ranks;     ///< ranks that held a unit past the timeout
};

#ifdef RAYSIFT_HAVE_MPI
/// Renders the frames over every rank of the session: each rank has built
/// the same world's structure; rank 0 hands out the units, renders units
/// itself on a thread of its own, and writes the frames. Returns on every
/// rank; the figures are whole on rank 0.
FarmResult render_frames_over_ranks(const MpiSession& session, const World& world, const Accel& accel,
                                    const IntegratorOptions& options, const std::vector<Frame>& frames,
                                    const FarmOptions& farm);
#endif

}  // namespace raysift::cli
