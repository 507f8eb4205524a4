// InstancedAccel (accel/instanced.h): the two-level structure after Wald,
// Benthin and Slusallek (PVG 2003), top levels built with the binned SAH
// builder of Wald (IEEE RT 2007) and collapsed into quantised wide nodes
// (top_level.h); moving placements (two maps interpolated at the ray's
// time, as Embree's two-step instances) bounded linearly in the leaves; the
// traversal is traversal.cpp's, at the chosen kernel level; and the
// brute-force-over-placements reference.
#include "raysift/accel/instanced.h"

#include <algorithm>
#include <bit>
#include <functional>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <utility>

#include "raysift/accel/brute_force.h"
#include "accel/bvh/binned_sah_builder.h"
#include "accel/bvh/build_memory.h"
#include "accel/bvh/morton_builder.h"
#include "accel/instance/two_level.h"
#include "core/parallel_invoke.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/core/ray_time.h"

namespace raysift {

namespace {

/// Depth of the BVH nodes that cover a group in its parent (up to 2^3 boxes).
constexpr int kCoverDepth = 3;

/// The chance that a line through a mesh's box meets the mesh, rated as
/// bvh::WideBvh's occlusion order rates a leaf (bvh::line_misses).
float occlusion_chance(const Scene& mesh) {
    const double box_area = double(mesh.bounds().area());
    if (!(box_area > 0)) return 1.0f;
    double miss = 1.0;
    for (uint32_t t = 0; t < mesh.size(); ++t) miss *= bvh::line_misses(mesh.triangle(t), box_area);
    return float(1.0 - miss);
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

}  // namespace

instance::TraceRays instance::installed_trace_rays = nullptr;

InstancedAccel::~InstancedAccel() = default;

InstancedAccel::InstancedAccel(const InstancedScene& scene, const InstancedOptions& options)
    : scene_(scene), options_(options) {
    if (options_.top_max_leaf < 1 || options_.top_max_leaf > 16)
        throw std::invalid_argument("instancing: top_max_leaf must be 1..16");
    scene.validate();
    accel_registry();  // made once: its kernel level installs the traversal
    set_moving(scene.moving());
    const size_t geometries = scene.geometries.size();
    bottoms_.resize(geometries);
    geometry_cover_.resize(geometries);
    geometry_chance_.resize(geometries, 0.0f);
    // Only the geometries that something places are built.
    std::vector<uint8_t> placed(geometries, 0);
    for (const InstanceGroup& g : scene.groups)
        for (const Placement& p : g.placements)
            if (p.object.kind == ObjectRef::Kind::geometry) placed[p.object.index] = 1;
    for (size_t i = 0; i < geometries; ++i)
        if (placed[i]) {
            geometry_cover_[i] = octant_cover(scene.geometries[i]);  // none for an empty mesh
            geometry_chance_[i] = occlusion_chance(scene.geometries[i]);
        }
    gates_.resize(geometries);
    for (size_t i = 0; i < geometries; ++i) {
        bvh::WideNode<instance::kGateWidth>& node = gates_[i].node;
        for (int j = 0; j < instance::kGateWidth; ++j) {
            const BBox b = j < int(geometry_cover_[i].size()) ? geometry_cover_[i][j] : BBox::empty();
            for (int a = 0; a < 3; ++a) node.bounds[2 * a][j] = b.lo[a], node.bounds[2 * a + 1][j] = b.hi[a];
        }
        BBox all;
        for (const BBox& b : geometry_cover_[i]) all.extend(b);
        for (int a = 0; a < 3 && !all.is_empty(); ++a) gates_[i].lo[a] = all.lo[a], gates_[i].hi[a] = all.hi[a];
    }
    levels_.resize(scene.groups.size());
    for (uint32_t g = 0; g < scene.groups.size(); ++g) group_leaves_.push_back(scene.leaf_count(g));
    // The top levels need only the geometries' cover boxes, not their
    // structures: the two are built side by side (each build's result does
    // not depend on the threads it gets).
    parallel_invoke(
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
    for (size_t i = 0; i < geometries; ++i) gates_[i].tree = instance::wide_bottom(bottoms_[i].get());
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
        if (is_group ? !levels_[p.object.index].empty() : !geometry_cover_[p.object.index].empty())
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
    // The boxes covering a placement's object in its own space.
    const auto cover_of = [&](const Entry& e) -> const std::vector<BBox>& {
        return e.object & kGroupBit ? levels_[e.object & kIndexMask].cover : geometry_cover_[e.object];
    };
    // Uninitialised, so that the parallel loops are the first to touch them.
    bvh::detail::BuildArray<BBox> boxes(entries.size());
    bvh::detail::BuildArray<Vec3> centres(entries.size());
    parallel_for(entries.size(), 4096, [&](size_t lo, size_t hi) {
        for (size_t r = lo; r < hi; ++r) {
            const Entry& e = entries[r];
            const std::vector<BBox>& cover = cover_of(e);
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
    // Each record's occluding area (its box's area times its object's chance), in leaf order, for
    // the top level's occlusion order; a group counts as always occluding what enters its box.
    std::vector<float> occluding(tree.prims.size());
    for (size_t k = 0; k < occluding.size(); ++k) {
        const uint32_t r = tree.prims[k];
        const uint32_t object = entries[r].object;
        occluding[k] = boxes[r].area() * (object & kGroupBit ? 1.0f : geometry_chance_[object]);
    }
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
                instance::MotionMaps m{*e.to_parent, *e.to_parent_close, placed_box(*e.to_parent, cover_of(e)),
                                       placed_box(*e.to_parent_close, cover_of(e))};
                widen_for_interpolation(m.open_box, m.close_box);
                level.motion[slot[i]] = m;
            }
        }
    });
    level.cover = tree_cover(tree.nodes);
    level.nodes = instance::collapse_top(tree, occluding);
    // Where placements are groups, each stands for many instances: float
    // planes there cost few bytes per instance and spare every node test
    // its decoding (docs/instancing.md).
    if (places_groups) level.full = instance::widen_top(std::exchange(level.nodes, {}));
}

void InstancedAccel::trace_chunk(Query query, TraceMode mode, std::span<const Ray> rays, std::span<Hit> hits,
                                 TraversalCounters* counters) const {
    trace_chunk_at(query, mode, rays, {}, hits, counters);
}

void InstancedAccel::trace_chunk_at(Query query, TraceMode, std::span<const Ray> rays, std::span<const float> times,
                                    std::span<Hit> hits, TraversalCounters*) const {
    instance::installed_trace_rays(*this, query, rays, times, hits, {});
}

void InstancedAccel::trace_instanced(Query query, std::span<const Ray> rays, std::span<Hit> hits,
                                     std::span<InstanceHit> instance_hits, std::span<const float> times) const {
    if (hits.size() != rays.size() || instance_hits.size() != rays.size() ||
        (!times.empty() && times.size() != rays.size()))
        throw std::invalid_argument("trace_instanced: hits, times and rays differ in size");
    parallel_for(rays.size(), kChunk, [&](size_t lo, size_t hi) {
        instance::installed_trace_rays(*this, query, rays.subspan(lo, hi - lo),
                                       times.empty() ? times : times.subspan(lo, hi - lo),
                                       hits.subspan(lo, hi - lo), instance_hits.subspan(lo, hi - lo));
    });
}

uint64_t InstancedAccel::top_level_bytes() const {
    uint64_t bytes = 0;
    for (const Level& l : levels_)
        bytes += l.nodes.size() * sizeof(instance::TopNode) + l.full.size() * sizeof(l.full[0]) +
                 l.records.size() * sizeof(Record) +
                 l.motion.size() * sizeof(instance::MotionMaps);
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
            const bool better = !best.is_hit() || instance::instance_precedes(h.t, inst, h.prim, best, ids);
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
