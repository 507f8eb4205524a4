// Data-parallel tracing for scenes larger than one machine's memory: the
// scene's box cut into disjoint regions by a top-level kd partition (planes
// at the median of the triangles' box centres), each region with every
// triangle that overlaps it (triangles across a plane are held by both
// sides), one structure per region, as the data-distributed renderers
// assign regions to ranks; and rays
// forwarded from part to part in the order they enter the parts' boxes until
// no part left can hold a closer hit (the ray-forwarding model of
// Navrátil, Childs, Fussell and Lin, "Exploring the spectrum of dynamic
// scheduling algorithms for scalable distributed-memory ray tracing", 2014,
// and of OSPRay's data-parallel mode, Wald et al. 2017). Forwarding runs in
// bulk-synchronous rounds: every part traces the rays it holds as one batch,
// then the rays move. DataParallelTracer runs every part in one process (the
// measured simulation of N ranks); the MPI tracer of `raysift trace` runs one
// part per rank with the same routing functions.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/core/bbox.h"
#include "raysift/geometry/scene.h"

namespace raysift {

/// One part of a partitioned scene.
struct ScenePart {
    Scene scene;                    ///< its triangles
    std::vector<uint32_t> prim_of;  ///< part triangle -> the whole scene's triangle
    BBox bounds;                    ///< of its triangles (parts' boxes may overlap)
};

/// `scene` cut into `parts` parts of (nearly) equal triangle counts by
/// recursive median splits of the centroids along the longest axis;
/// deterministic. Throws std::invalid_argument for parts < 1. A part may be
/// empty when the scene has fewer triangles than parts.
std::vector<ScenePart> partition_scene(const Scene& scene, int parts);

/// A ray on its way through the parts: its id in the batch, the ray (its
/// tmax the best hit so far), the best hit, and the part it was last traced in.
struct TravellingRay {
    Ray ray;
    Hit hit;  ///< prim in the whole scene's numbering
    uint32_t id = 0;
    int32_t part = -1;  ///< the part it was last traced in; -1 before the first
};
static_assert(sizeof(TravellingRay) == 56, "the forwarded record");

/// The part a travelling ray goes to now, or -1 when it is done (any: done
/// at its first hit). A ray's route is the parts whose boxes its half-line
/// [tmin, inf) meets, in order of entry (ties by part number): the same at
/// every hop, since tmin and the direction never change. The ray goes to
/// the part after its last one on that route that it enters before its best
/// hit. Conservative: the boxes are slightly grown, so no part that holds a
/// hit is left out. O(parts), no allocation.
int next_part(const std::vector<BBox>& bounds, const TravellingRay& ray, Query query);

/// Traces `rays` (all in part number `index`) through the part's structure,
/// keeping each one's best hit (renumbered to the whole scene).
void trace_in_part(const ScenePart& part, uint32_t index, const Accel& accel, Query query,
                   std::span<TravellingRay> rays);

/// What forwarding cost, over one batch.
struct ForwardingFigures {
    uint64_t rays = 0;
    uint64_t visits = 0;    ///< part traces, over every ray (a ray traced by 3 parts counts 3)
    uint64_t forwards = 0;  ///< rays sent from one part to another
    uint64_t bytes = 0;     ///< forwarded bytes (TravellingRay records)
    int rounds = 0;
    std::vector<uint64_t> visits_per_part;
};

/// Every part of a partitioned scene in one process, each with its own structure.
class DataParallelTracer {
public:
    /// Builds structure `accel_name` (with `config`) over each of `parts` parts of `scene`.
    DataParallelTracer(const Scene& scene, int parts, const std::string& accel_name, const AccelConfig& config = {});

    /// Traces the rays as the ranks would, round by round; the hits are the
    /// whole scene's (prim in its numbering).
    ForwardingFigures trace(Query query, std::span<const Ray> rays, std::span<Hit> hits) const;

    const std::vector<ScenePart>& parts() const { return parts_; }
    const std::vector<BBox>& bounds() const { return bounds_; }
    size_t memory_bytes(size_t part) const { return accels_[part]->memory_bytes(); }

private:
    std::vector<ScenePart> parts_;
    std::vector<BBox> bounds_;
    std::vector<std::unique_ptr<Accel>> accels_;
};

}  // namespace raysift
