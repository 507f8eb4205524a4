// InstancedAccel (accel/instanced.h): the two-level structure after Wald,
// Benthin and Slusallek (PVG 2003), top levels built with the binned SAH
// builder of Wald (IEEE RT 2007) and collapsed into quantised wide nodes
// (top_level.h), boxes tested with Ize's robust slab test (JCGT 2013);
// moving placements (two maps interpolated at the ray's time, as Embree's
// two-step instances) tested by their linear bounds in the leaves; and the
// brute-force-over-placements reference.
#include "raysift/accel/instanced.h"

#include <algorithm>
#include <bit>
#include <functional>
#include <limits>
#include <numeric>
#include <stdexcept>

#include <tbb/parallel_invoke.h>

#include "raysift/accel/brute_force.h"
#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/build_memory.h"
#include "accel/bvh/morton_builder.h"
#include "accel/instance/top_level.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/core/ray_time.h"

namespace raysift {

namespace {

constexpr int kGateWidth = 8;  // the octant cover's eight boxes

/// Depth of the BVH nodes that cover a group in its parent (up to 2^3 boxes).
constexpr int kCoverDepth = 3;

/// The order of instanced hits: nearer, or as near with a smaller (inst, prim).
bool instance_precedes(float t, uint32_t inst, uint32_t prim, const Hit& best, const InstanceHit& best_ids) {
    if (t != best.t) return t < best.t;
    if (inst != best_ids.inst) return inst < best_ids.inst;
    return prim < best.prim;
}

/// Eight boxes covering a mesh: its triangles split by the octant of their centroid in the mesh's box.
std::vector<BBox> octant_cover(const Scene& mesh) {
    const BBox all = mesh.bounds();
    const Vec3 mid = all.center();
    std::vector<BBox> boxes(8);
    for (size_t i = 0; i < mesh.size(); ++i) {
        const Triangle t = mesh.triangle(i);
        const Vec3 c = (t.v0 + t.v1 + t.v2) * (1.0f / 3.0f);
        const int octant = (c.x > mid.x ? 1 : 0) | (c.y > mid.y ? 2 : 0) | (c.z > mid.z ? 4 : 0);
        boxes[octant].extend(BBox::of_point(t.v0)).extend(t.v1).extend(t.v2);
    }
    std::erase_if(boxes, [](const BBox& b) { return b.is_empty(); });
    return boxes;
}

/// The nodes of a binary BVH at depth kCoverDepth (or leaves above it).
std::vector<BBox> tree_cover(const std::vector<bvh::Bvh2Node>& nodes) {
    std::vector<BBox> boxes;
    if (nodes.empty()) return boxes;
    std::function<void(uint32_t, int)> visit = [&](uint32_t n, int depth) {
        if (nodes[n].is_leaf() || depth == kCoverDepth) {
            boxes.push_back(nodes[n].bbox());
            return;
        }
        visit(nodes[n].index, depth + 1);
        visit(nodes[n].index + 1, depth + 1);
    };
    visit(0, 0);
    return boxes;
}

BBox placed_box(const Affine& m, const std::vector<BBox>& cover) {
    BBox out;
    for (const BBox& b : cover) out.extend(m.box(b));
    return out;
}

/// The top level over placement boxes (binned SAH, 16 bins as Wald, or Morton), at most max_leaf per leaf.
bvh::BinaryBvh build_top(std::span<const BBox> boxes, std::span<const Vec3> centres, bool morton, uint32_t max_leaf) {
    if (morton) {
        bvh::MortonBuilder::Config config;
        config.max_leaf = max_leaf;
        return bvh::MortonBuilder::build({boxes, centres}, config);
    }
    bvh::BinnedSahBuilder::Config config;
    config.max_leaf = max_leaf;
    config.bins = 16;  // Wald's count
    config.leaf_block = max_leaf;  // leaves costed whole: fewer nodes, more placements per leaf
    return bvh::BinnedSahBuilder::build({boxes, centres}, config);
}

}  // namespace

/// A geometry's cover boxes in one wide node: a ray carried into the
/// geometry's space that misses them all is not handed to its structure.
struct InstancedAccel::Gate {
    bvh::WideNode<kGateWidth> node;
};

namespace {

/// A moving placement's maps at shutter open and close (object to parent),
/// and its boxes in the parent at both ends, each widened by the rounding of
/// their interpolation: every point of the object is at time t inside
/// (1-t) open_box + t close_box, since M(t) p = (1-t) M0 p + t M1 p (linear
/// bounds, as Embree's motion BVH), tested before the map is inverted.
struct MotionMaps {
    Affine open, close;
    BBox open_box, close_box;
};

/// The two end boxes widened by 8 ulps of the largest coordinate either holds,
/// more than the float interpolation of the planes strays (two roundings).
void widen_for_interpolation(BBox& a, BBox& b) {
    for (int k = 0; k < 3; ++k) {
        const float magnitude = std::max({std::fabs(a.lo[k]), std::fabs(a.hi[k]), std::fabs(b.lo[k]), std::fabs(b.hi[k])});
        const float pad = 8.0f * std::numeric_limits<float>::epsilon() * magnitude;
        a.lo[k] -= pad, b.lo[k] -= pad;
        a.hi[k] += pad, b.hi[k] += pad;
    }
}

/// Whether the ray meets the placement's box at its time (the robust slab test on the interpolated box).
bool meets_box_at(const MotionMaps& m, const bvh::BoxRay& ray, float time, float tmax) {
    const float s = 1.0f - time;
    const Vec3 lo = m.open_box.lo * s + m.close_box.lo * time, hi = m.open_box.hi * s + m.close_box.hi * time;
    float tnear;
    return bvh::intersect_box(ray, lo, hi, tmax, tnear);
}

}  // namespace

struct InstancedAccel::Level {
    std::vector<instance::TopNode> nodes;   ///< nodes[0] is the root
    bvh::detail::BuildArray<Record> records;  ///< in leaf order: a leaf's range indexes them directly
    std::vector<MotionMaps> motion;         ///< by record slot where any placement moves; empty otherwise
    std::vector<BBox> cover;                ///< a few boxes covering the group in its own space (whole shutter)
};

InstancedAccel::~InstancedAccel() = default;

InstancedAccel::InstancedAccel(const InstancedScene& scene, const InstancedOptions& options)
    : scene_(scene), options_(options) {
    if (options_.top_max_leaf < 1 || options_.top_max_leaf > 16)
        throw std::invalid_argument("instancing: top_max_leaf must be 1..16");
    scene.validate();
    set_moving(scene.moving());
    const size_t geometries = scene.geometries.size();
    bottoms_.resize(geometries);
    geometry_cover_.resize(geometries);
    // Only the geometries that something places are built.
    std::vector<uint8_t> placed(geometries, 0);
    for (const InstanceGroup& g : scene.groups)
        for (const Placement& p : g.placements)
            if (p.object.kind == ObjectRef::Kind::geometry) placed[p.object.index] = 1;
    for (size_t i = 0; i < geometries; ++i)
        if (placed[i]) geometry_cover_[i] = octant_cover(scene.geometries[i]);  // none for an empty mesh
    gates_.resize(geometries);
    for (size_t i = 0; i < geometries; ++i) {
        bvh::WideNode<kGateWidth>& node = gates_[i].node;
        for (int j = 0; j < kGateWidth; ++j) {
            const BBox b = j < int(geometry_cover_[i].size()) ? geometry_cover_[i][j] : BBox::empty();
            for (int a = 0; a < 3; ++a) node.bounds[2 * a][j] = b.lo[a], node.bounds[2 * a + 1][j] = b.hi[a];
        }
    }
    levels_.resize(scene.groups.size());
    for (uint32_t g = 0; g < scene.groups.size(); ++g) group_leaves_.push_back(scene.leaf_count(g));
    // The top levels need only the geometries' cover boxes, not their
    // structures: the two are built side by side (each build's result does
    // not depend on the threads it gets).
    tbb::parallel_invoke(
        [&] {
            for (size_t i = 0; i < geometries; ++i)
                if (!geometry_cover_[i].empty())
                    bottoms_[i] = build_accel(options_.bottom, scene.geometries[i], options_.bottom_config);
        },
        [&] {
            if (options_.collapse_nesting) {
                build_collapsed_root();
            } else {
                std::vector<uint8_t> built(scene.groups.size(), 0);
                build_level(scene.root, built);
            }
        });
    if (options_.flat_prim_ids) {
        if (scene.virtual_triangles() >= kInvalidPrim)
            throw InputError(scene.name + ": too many triangles to number them flat (flat_prim_ids)");
        uint64_t next = 0;
        scene.for_each_instance([&](uint32_t, uint32_t geom, const Affine&) {
            first_flat_prim_.push_back(next);
            next += scene.geometries[geom].size();
        });
    }
}

void InstancedAccel::build_level(uint32_t group, std::vector<uint8_t>& built) {
    if (built[group]) return;
    built[group] = 1;
    const std::vector<Placement>& placements = scene_.groups[group].placements;
    for (const Placement& p : placements)
        if (p.object.kind == ObjectRef::Kind::group) build_level(p.object.index, built);

    // The placements that hold any triangle, with their leaf offsets.
    std::vector<Entry> entries;
    entries.reserve(placements.size());
    uint32_t offset = 0;
    for (const Placement& p : placements) {
        const bool is_group = p.object.kind == ObjectRef::Kind::group;
        if (is_group ? !levels_[p.object.index].nodes.empty() : !geometry_cover_[p.object.index].empty())
            entries.push_back({&p.transform, is_group ? (kGroupBit | p.object.index) : p.object.index, offset,
                               p.moving() ? &*p.close : nullptr});
        offset += is_group ? uint32_t(group_leaves_[p.object.index]) : 1u;
    }
    fill_level(levels_[group], entries);
}

void InstancedAccel::build_collapsed_root() {
    // Every leaf placement with its composed map, in one level (Embree's one
    // instance level); a path with one moving placement composes to A M(t) B,
    // linear in t, so its world maps at open and close interpolate it.
    std::vector<Affine> to_world, to_world_close;
    std::vector<Entry> entries;
    std::vector<uint8_t> moves;
    scene_.for_each_instance_motion([&](uint32_t inst, uint32_t geom, const Affine& m0, const Affine& m1,
                                        uint32_t moving_on_path) {
        if (moving_on_path > 1)
            throw InputError(scene_.name + ": nesting=collapse: instance " + std::to_string(inst) +
                             " moves in two levels, whose composed motion is not linear (use nesting=keep)");
        if (geometry_cover_[geom].empty()) return;
        to_world.push_back(m0);
        to_world_close.push_back(m1);
        moves.push_back(moving_on_path == 1);
        entries.push_back({nullptr, geom, inst});
    });
    for (size_t i = 0; i < entries.size(); ++i) {
        entries[i].to_parent = &to_world[i];
        if (moves[i]) entries[i].to_parent_close = &to_world_close[i];
    }
    fill_level(levels_[scene_.root], entries);
}

void InstancedAccel::fill_level(Level& level, std::span<const Entry> entries) {
    if (entries.empty()) return;
    // Uninitialised, so that the parallel loops are the first to touch them.
    bvh::detail::BuildArray<BBox> boxes(entries.size());
    bvh::detail::BuildArray<Vec3> centres(entries.size());
    parallel_for(entries.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t r = lo; r < hi; ++r) {
            const Entry& e = entries[r];
            const std::vector<BBox>& cover =
                e.object & kGroupBit ? levels_[e.object & kIndexMask].cover : geometry_cover_[e.object];
            boxes[r] = placed_box(*e.to_parent, cover);
            if (e.to_parent_close) boxes[r].extend(placed_box(*e.to_parent_close, cover));  // the shutter's hull
            centres[r] = boxes[r].center();
        }
    });
    // A group placement is entered through its level's own root node, dearer
    // than a geometry's gate test: a level that places groups has one placement per leaf.
    const bool places_groups =
        std::any_of(entries.begin(), entries.end(), [](const Entry& e) { return e.object & kGroupBit; });
    bvh::BinaryBvh tree = build_top(boxes.span(), centres.span(), options_.top_morton,
                                    places_groups ? 1 : options_.top_max_leaf);
    boxes = {};
    centres = {};
    // The records in leaf order, so that a leaf indexes them directly: the
    // placements read in their own order and each record stored at its slot
    // (independent stores, where reading in leaf order waits on two misses each).
    if (tree.prims.size() != entries.size()) throw std::logic_error("instancing: the top level lost a placement");
    bvh::detail::BuildArray<uint32_t> slot(entries.size());
    parallel_for(tree.prims.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t k = lo; k < hi; ++k) slot[tree.prims[k]] = uint32_t(k);
    });
    level.records = bvh::detail::BuildArray<Record>(tree.prims.size());
    const bool any_moves =
        std::any_of(entries.begin(), entries.end(), [](const Entry& e) { return e.to_parent_close != nullptr; });
    if (any_moves) level.motion.resize(entries.size());
    parallel_for(entries.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const Entry& e = entries[i];
            level.records[slot[i]] = {e.to_parent->inverse(), e.object | (e.to_parent_close ? kMovingBit : 0u),
                                      e.offset};
            if (e.to_parent_close) {
                const std::vector<BBox>& cover =
                    e.object & kGroupBit ? levels_[e.object & kIndexMask].cover : geometry_cover_[e.object];
                MotionMaps m{*e.to_parent, *e.to_parent_close, placed_box(*e.to_parent, cover),
                             placed_box(*e.to_parent_close, cover)};
                widen_for_interpolation(m.open_box, m.close_box);
                level.motion[slot[i]] = m;
            }
        }
    });
    level.cover = tree_cover(tree.nodes);
    level.nodes = instance::collapse_top(tree);
}

bool InstancedAccel::trace_record(const Level& level, uint32_t i, Query query, const Ray& ray,
                                  const bvh::BoxRay& box_ray, float time, uint32_t leaf_base, Best& best) const {
    const Record& rec = level.records[i];
    Ray local;
    if (rec.object & kMovingBit) {
        // The map at the ray's time, inverted per ray (as the reference does), where the box at that time is met.
        const MotionMaps& m = level.motion[i];
        if (!meets_box_at(m, box_ray, time, best.hit.t)) return false;
        local = Affine::lerp(m.open, m.close, time).inverse().ray(ray);
    } else {
        local = rec.to_object.ray(ray);
    }
    local.tmax = std::min(ray.tmax, best.hit.t);
    const uint32_t inst = leaf_base + rec.leaf_offset;
    const uint32_t object = rec.object & kIndexMask;
    if (rec.object & kGroupBit) return trace_level(object, query, local, time, inst, best);
    const bvh::detail::NodeRay<kGateWidth, true> gate_ray(local);
    alignas(32) float tnear[kGateWidth];
    if (!bvh::detail::intersect_node(gates_[object].node, gate_ray, local.tmax, tnear)) return false;
    Hit h;
    bottoms_[object]->trace_serial(query, {&local, 1}, {&h, 1});
    if (!h.is_hit() || (query == Query::closest && !instance_precedes(h.t, inst, h.prim, best.hit, best.ids)))
        return false;
    best = {h, {inst, object}};
    return query == Query::any;
}

bool InstancedAccel::trace_level(uint32_t group, Query query, const Ray& ray, float time, uint32_t leaf_base,
                                 Best& best) const {
    const Level& level = levels_[group];
    if (level.nodes.empty()) return false;
    const instance::TopRay top_ray(ray);
    const instance::TopNode* nodes = level.nodes.data();
    bvh::detail::StackEntry stack[bvh::detail::kStackSize];
    int sp = 0;
    uint32_t cur = 0;  // the root
    while (true) {
        if (!instance::TopRef::is_leaf(cur)) {
            const instance::TopNode& node = nodes[cur];
            alignas(32) float tnear[instance::kTopWidth];
            uint32_t mask = instance::intersect_top_node(node, top_ray, best.hit.t, tnear);
            if (mask) {
                const int first = std::countr_zero(mask);
                mask &= mask - 1;
                if (!mask) {
                    cur = node.child[first];
                    continue;
                }
                // Closest hit: the nearest child descended first, the farthest deepest
                // on the stack (insertion sort); any hit: in slot order.
                const int base = sp;
                stack[sp++] = {node.child[first], tnear[first]};
                for (; mask; mask &= mask - 1) {
                    const int j = std::countr_zero(mask);
                    const bvh::detail::StackEntry e{node.child[j], tnear[j]};
                    int k = sp++;
                    if (query == Query::closest)
                        for (; k > base && stack[k - 1].tnear < e.tnear; --k) stack[k] = stack[k - 1];
                    stack[k] = e;
                }
                cur = stack[--sp].ref;
                continue;
            }
        } else {
            const uint32_t end = instance::TopRef::first(cur) + instance::TopRef::count(cur);
            for (uint32_t i = instance::TopRef::first(cur); i < end; ++i)
                if (trace_record(level, i, query, ray, top_ray.box, time, leaf_base, best)) return true;
        }
        while (sp > 0 && stack[sp - 1].tnear > best.hit.t) --sp;
        if (sp == 0) return false;
        cur = stack[--sp].ref;
    }
}

InstancedAccel::Best InstancedAccel::trace_ray(Query query, const Ray& ray, float time) const {
    Best best;
    if (!is_traceable(ray)) return best;
    best.hit.t = ray.tmax;  // the window's end: a first hit at exactly tmax is taken (its prim beats kInvalidPrim)
    trace_level(scene_.root, query, ray, time, 0, best);
    if (!best.hit.is_hit()) best = Best{};
    return best;
}

void InstancedAccel::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                                 TraversalCounters* counters) const {
    trace_chunk_at(query, mode, rays, {}, hits, counters);
}

void InstancedAccel::trace_chunk_at(Query query, TraceMode, std::span<const Ray> rays, std::span<const float> times,
                                    std::span<Hit> hits, TraversalCounters*) const {
    for (size_t i = 0; i < rays.size(); ++i) {
        const Best b = trace_ray(query, rays[i], ray_time(times, i));
        hits[i] = b.hit;
        if (options_.flat_prim_ids && b.hit.is_hit()) hits[i].prim = uint32_t(first_flat_prim_[b.ids.inst] + b.hit.prim);
    }
}

void InstancedAccel::trace_instanced(Query query, std::span<const Ray> rays, std::span<Hit> hits,
                                     std::span<InstanceHit> instance_hits, std::span<const float> times) const {
    if (hits.size() != rays.size() || instance_hits.size() != rays.size() ||
        (!times.empty() && times.size() != rays.size()))
        throw std::invalid_argument("trace_instanced: hits, times and rays differ in size");
    parallel_for(rays.size(), kChunk, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            const Best b = trace_ray(query, rays[i], ray_time(times, i));
            hits[i] = b.hit;
            instance_hits[i] = b.ids;
        }
    });
}

uint64_t InstancedAccel::top_level_bytes() const {
    uint64_t bytes = 0;
    for (const Level& l : levels_)
        bytes += l.nodes.size() * sizeof(instance::TopNode) + l.records.size() * sizeof(Record) +
                 l.motion.size() * sizeof(MotionMaps);
    return bytes;
}

uint64_t InstancedAccel::memory_bytes() const {
    uint64_t bytes = top_level_bytes() + gates_.size() * sizeof(Gate);
    for (const auto& b : bottoms_)
        if (b) bytes += b->memory_bytes();
    return bytes;
}

AccelStats InstancedAccel::stats() const {
    AccelStats s{build_ms(), memory_bytes(), {}};
    const double instances = double(scene_.instance_count());
    uint64_t records = 0, moving_records = 0;
    for (const Level& l : levels_) {
        records += l.records.size();
        for (size_t i = 0; i < l.records.size(); ++i) moving_records += (l.records[i].object & kMovingBit) ? 1 : 0;
    }
    s.figures = {{"instances", instances},
                 {"geometries", double(scene_.geometries.size())},
                 {"unique triangles", double(scene_.unique_triangles())},
                 {"virtual triangles", double(scene_.virtual_triangles())},
                 {"top-level bytes", double(top_level_bytes())},
                 {"top-level bytes per placement", records ? double(top_level_bytes()) / double(records) : 0.0},
                 {"top-level bytes per instance", instances > 0 ? double(top_level_bytes()) / instances : 0.0},
                 {"top-level width", double(instance::kTopWidth)},
                 {"instance motion", 1.0},  // every bottom: the placements move, the geometries do not
                 {"moving placements", double(moving_records)},
                 {"bottom-level bytes", double(memory_bytes() - top_level_bytes())},
                 {"bytes per instance", instances > 0 ? double(memory_bytes()) / instances : 0.0}};
    return s;
}

namespace {

struct ReferenceWalk {
    const InstancedScene& scene;
    const std::vector<std::unique_ptr<BruteForce>>& brute;
    const std::vector<uint64_t>& leaves;  // per group
    Query query;

    void group(uint32_t g, const Ray& ray, float time, uint32_t leaf_base, Hit& best, InstanceHit& ids) const {
        uint32_t offset = 0;
        for (const Placement& p : scene.groups[g].placements) {
            Ray local = p.at(time).inverse().ray(ray);
            local.tmax = std::min(ray.tmax, best.is_hit() ? best.t : ray.tmax);
            const uint32_t inst = leaf_base + offset;
            if (p.object.kind == ObjectRef::Kind::group) {
                group(p.object.index, local, time, inst, best, ids);
                offset += uint32_t(leaves[p.object.index]);
                continue;
            }
            ++offset;
            if (!brute[p.object.index]) continue;
            Hit h;
            brute[p.object.index]->trace_serial(query, {&local, 1}, {&h, 1});
            if (!h.is_hit()) continue;
            const bool better = !best.is_hit() || instance_precedes(h.t, inst, h.prim, best, ids);
            if (better && (query == Query::closest || !best.is_hit())) best = h, ids = {inst, p.object.index};
        }
    }
};

}  // namespace

void trace_instanced_reference(const InstancedScene& scene, Query query, std::span<const Ray> rays,
                               std::span<Hit> hits, std::span<InstanceHit> instance_hits,
                               std::span<const float> times) {
    scene.validate();
    std::vector<std::unique_ptr<BruteForce>> brute(scene.geometries.size());
    for (size_t i = 0; i < brute.size(); ++i)
        if (!scene.geometries[i].empty()) brute[i] = std::make_unique<BruteForce>(scene.geometries[i]);
    std::vector<uint64_t> leaves(scene.groups.size());
    for (uint32_t g = 0; g < leaves.size(); ++g) leaves[g] = scene.leaf_count(g);
    const ReferenceWalk walk{scene, brute, leaves, query};
    parallel_for(rays.size(), 64, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) {
            Hit best;
            InstanceHit ids;
            if (is_traceable(rays[i])) walk.group(scene.root, rays[i], ray_time(times, i), 0, best, ids);
            hits[i] = best;
            instance_hits[i] = ids;
        }
    });
}

}  // namespace raysift
