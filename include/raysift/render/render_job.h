// How a render is cut into work for many workers: the frames of an
// animation (each a slice of the scene's time), the tiles of a frame, and
// the queue that hands (frame, tile) units to workers on request, in the
// manner of a render farm's dispatcher (image-parallel rendering with
// demand-driven load balancing; Chalmers, Davis and Reinhard, "Practical
// Parallel Rendering", 2002, ch. 3). The queue knows nothing of how units
// travel: the MPI renderer and the tests drive it alike.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "raysift/render/camera.h"
#include "raysift/render/image.h"
#include "raysift/render/integrator.h"

namespace raysift {

/// One frame of an animation of `count` frames over the scene's normalised
/// time [0, 1]: frame f sees [f/count, (f+1)/count], and the camera's
/// shutter [open, close] is taken within that slice.
struct Frame {
    int index = 0;
    float shutter_open = 0, shutter_close = 1;
    std::string path;  ///< the image it is written to
};

/// The frames first..last (inclusive) of `count`, their paths from
/// `pattern`, whose last run of '#' is replaced by the zero-padded frame
/// number (out/frame-####.png). Throws std::invalid_argument for a pattern
/// without '#' when count > 1, or a range outside [0, count).
std::vector<Frame> animation_frames(const std::string& pattern, int count, int first, int last, const Camera& camera);

/// The film cut into tiles of `size` x `size` pixels (smaller at the right
/// and bottom edges), row-major.
std::vector<PixelRect> split_tiles(int width, int height, int size);

/// Copies a rendered tile into its place in the image.
void place_tile(FloatImage& image, const PixelRect& where, const FloatImage& tile);

/// Work units 0..count-1 handed to workers (numbered from 0) on request. A
/// unit not completed within `timeout_seconds` of being handed out goes back
/// to the queue and its worker counts as lost: it is handed nothing more, and
/// a late result from it still counts if it is the unit's first.
class WorkQueue {
public:
    WorkQueue(size_t count, double timeout_seconds);

    /// The next unit for `worker` at time `now` (seconds on any steady
    /// clock), or none when nothing is left to hand out (or the worker is
    /// lost). A unit handed out with `expires` false never times out.
    std::optional<size_t> next(int worker, double now, bool expires = true);
    /// Records a result; true when it is the unit's first.
    bool complete(size_t unit);
    /// Units whose time ran out by `now` go back to the queue; returns the
    /// workers newly found lost, each with the unit it held.
    struct Lost {
        int worker;
        size_t unit;
    };
    std::vector<Lost> expire(double now);

    bool done() const { return remaining_ == 0; }
    size_t remaining() const { return remaining_; }
    bool lost(int worker) const;
    /// Workers found lost so far, in the order they were found.
    const std::vector<int>& lost_workers() const { return lost_; }

private:
    struct Unit {
        bool done = false;
        int worker = -1;  ///< holding it, or -1 when queued
        double deadline = 0;
    };
    std::vector<Unit> units_;
    std::vector<size_t> queued_;  ///< a stack: units put back are handed out first
    std::vector<int> lost_;
    size_t remaining_;
    double timeout_;
};

}  // namespace raysift
