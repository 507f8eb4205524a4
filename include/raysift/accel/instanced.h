// InstancedAccel: the two-level (multi-level) structure over an
// InstancedScene, as in Wald, Benthin and Slusallek, "Distributed
// interactive ray tracing of dynamic scenes" (PVG 2003) and Embree's and
// OptiX's TLAS/BLAS: any registered structure as the bottom level of each
// geometry, a binned SAH BVH (Wald 2007) over the placements' boxes at each
// group collapsed into 8-wide nodes with 8-bit child boxes (float ones in
// a level that places groups; src/accel/instance/top_level.h), nested to
// the scene's depth.
//
// A ray reaching a placement is carried into its object space by the
// inverse affine map without renormalising the direction, so t is the same
// in every level; the bottom structure is called through
// Accel::trace_serial with tmax shrunk to the best hit so far. A
// placement's box in its parent is the union of its object's cover boxes
// transformed (a geometry's eight octant boxes, a group's BVH nodes at
// depth 3), tighter than its transformed root box. Of equal t the hit with
// the smaller (inst, prim) wins, so hits do not depend on traversal order.
//
// A moving placement's box is the union of its boxes under the open and the
// close map: each object point moves as (1-t) M0 p + t M1 p, between two
// points of that box, which is convex. A ray reaching it is carried by the
// inverse of the map interpolated at the ray's time, computed per ray.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <vector>

#include "raysift/accel/accel.h"
#include "raysift/geometry/instances.h"
#include "raysift/io/ray_files.h"

namespace raysift {

namespace bvh {
struct BoxRay;
}

/// What a hit on an instanced scene adds to Hit: the .hits v2 ids (io/ray_files.h),
/// inst the leaf placement (depth first), geom the geometry; Hit::prim is the triangle within it.
using InstanceHit = HitIds;

struct InstancedOptions {
    std::string bottom = "bvh8";  ///< the registered structure built per geometry
    AccelConfig bottom_config{};
    uint32_t top_max_leaf = 4;    ///< placements per top-level leaf (1..16) where a level places only geometries
    bool top_morton = false;      ///< the top levels by the Morton builder (LBVH) instead of binned SAH
    /// One top level over every leaf placement with its composed map, as
    /// Embree's one instance level, instead of one level per group.
    bool collapse_nesting = false;
    /// trace() reports Hit::prim as the triangle's id in InstancedScene::flatten()
    /// (for a renderer that shades a flattened copy); trace_instanced is unchanged.
    bool flat_prim_ids = false;
};

namespace instance {
void install_traversal();
}

class InstancedAccel final : public Accel {
public:
    /// Validates the scene (InputError) and builds; the scene must outlive the structure.
    InstancedAccel(const InstancedScene& scene, const InstancedOptions& options);
    ~InstancedAccel() override;

    /// trace() with the instance and geometry of every hit; `times` (one per
    /// ray, or empty for time 0) are the rays' times in the shutter.
    void trace_instanced(Query query, std::span<const Ray> rays, std::span<Hit> hits,
                         std::span<InstanceHit> instance_hits, std::span<const float> times = {}) const;

    bool counts_traversal() const override { return false; }
    uint64_t memory_bytes() const override;
    /// Bytes of the top levels alone: nodes and placement records of every group.
    uint64_t top_level_bytes() const;
    AccelStats stats() const override;

    /// A placement record: 48 bytes of inverse map, the object, the first leaf placement id below it.
    struct Record {
        Affine to_object;
        uint32_t object;       ///< geometry index, or kGroupBit | group index; kMovingBit when it moves
        uint32_t leaf_offset;  ///< inst of its first leaf placement, relative to the group
    };
    static constexpr uint32_t kGroupBit = 0x80000000u;
    /// A moving placement: its level's motion maps at the record's slot carry the ray, not to_object.
    static constexpr uint32_t kMovingBit = 0x40000000u;
    static constexpr uint32_t kIndexMask = ~(kGroupBit | kMovingBit);

protected:
    void trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                     TraversalCounters* counters) const override;
    void trace_chunk_at(Query query, TraceMode mode, std::span<const Ray> rays, std::span<const float> times,
                        std::span<Hit> hits, TraversalCounters* counters) const override;

private:
    /// One group's top level (src/accel/instance/): a wide BVH whose leaves index its records.
    struct Level;
    /// A geometry's cover boxes, tested before its structure is called.
    struct Gate;
    struct Best {
        Hit hit;
        InstanceHit ids;
    };

    /// A placement of a level being built: its map (and its map at close
    /// when it moves, else null), object (kGroupBit for a group) and leaf offset.
    struct Entry {
        const Affine* to_parent;
        uint32_t object;
        uint32_t offset;
        const Affine* to_parent_close = nullptr;
    };
    friend void instance::install_traversal();
    /// The traversal of rays (src/accel/instance/traversal.cpp, compiled at
    /// every kernel level; the chosen level's copy is the one called): hits,
    /// and instance ids when `instance_hits` is not empty.
    static void trace_rays(const InstancedAccel& accel, Query query, std::span<const Ray> rays,
                           std::span<const float> times, std::span<Hit> hits, std::span<InstanceHit> instance_hits);
    void build_level(uint32_t group, std::vector<uint8_t>& built);
    void build_collapsed_root();
    void fill_level(Level& level, std::span<const Entry> entries);
    Best trace_ray(Query query, const Ray& ray, float time) const;
    /// Traverses level `group` in its own space; true when an any-hit query is done.
    bool trace_level(uint32_t group, Query query, const Ray& ray, float time, uint32_t leaf_base, Best& best) const;
    /// The mask of records[0, n) (n <= 4) worth trace_record: the ray carried
    /// into each one's object space meets its geometry's box within [tmin,
    /// tmax] (four placements in one SSE test), or the record moves or
    /// places a group (tested there).
    /// `plain`: the level places no groups (and, as it is called, moves
    /// nothing), so no record is forced.
    uint32_t leaf_candidates(const Record* records, int n, const Ray& ray, float tmax, bool plain) const;
    /// The same for records [first, first + n) (n <= 4) of a level where
    /// placements move: the moving ones whose box at the ray's time the ray
    /// meets (the test trace_record makes, four at once), and the still ones.
    uint32_t moving_candidates(const Level& level, uint32_t first, int n, const bvh::BoxRay& ray, float time,
                               float tmax) const;
    /// Carries the ray into the object of record `i` of `level` and traces it there; true when an any-hit query is done.
    bool trace_record(const Level& level, uint32_t i, Query query, const Ray& ray, const bvh::BoxRay& box_ray,
                      float time, uint32_t leaf_base, Best& best) const;

    const InstancedScene& scene_;
    InstancedOptions options_;
    std::vector<std::unique_ptr<Accel>> bottoms_;     ///< per geometry (null for an empty one)
    std::vector<std::vector<BBox>> geometry_cover_;  ///< per geometry, in object space
    std::vector<float> geometry_chance_;             ///< per geometry, for the top level's occlusion order
    std::vector<Gate> gates_;                        ///< per geometry, its cover as one wide node
    std::vector<Level> levels_;                      ///< per group
    std::vector<uint64_t> group_leaves_;             ///< leaf placements under each group
    std::vector<uint64_t> first_flat_prim_;          ///< per inst, with flat_prim_ids
};
static_assert(sizeof(InstancedAccel::Record) == 56, "a placement record is 56 bytes");

/// The options of `bottom` under `config`: the keys top_leaf=N (1..16),
/// top_builder=binned|morton and nesting=keep|collapse are the top level's
/// (std::invalid_argument on a bad value), every other key the bottom structure's.
InstancedOptions instanced_options(const std::string& bottom, const AccelConfig& config);
/// Builds the two-level structure, timing the build (stats().build_ms).
std::unique_ptr<InstancedAccel> build_instanced_accel(const InstancedScene& scene, const InstancedOptions& options);

/// A flat scene standing in for an instanced one where only its name, view
/// and bounds are read (cameras, lights): one degenerate triangle, never
/// hit, spanning the world bounds.
Scene bounds_proxy(const InstancedScene& scene);
/// The bounds proxy plus the world triangle of every primary ray's hit
/// (each once, in ray order): a small flat scene in which the standard workloads
/// (render/workloads.h) find the same surface points as in the instanced one.
Scene surface_proxy(const InstancedScene& scene, const InstancedAccel& accel, std::span<const Ray> primary);
/// Every leaf placement's object-to-world map, by inst.
std::vector<Affine> instance_transforms(const InstancedScene& scene);

/// The ground truth for instanced scenes: every leaf placement of every ray,
/// the ray carried down the instance graph exactly as InstancedAccel carries
/// it (at the ray's time: `times` one per ray, or empty for time 0), every
/// triangle of the geometry tested by brute force.
void trace_instanced_reference(const InstancedScene& scene, Query query, std::span<const Ray> rays,
                               std::span<Hit> hits, std::span<InstanceHit> instance_hits,
                               std::span<const float> times = {});

}  // namespace raysift
