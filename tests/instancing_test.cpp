// Instancing: the scene model (geometry/instances.h) and the two-level
// structure (accel/instanced.h) over several bottom structures, against the
// brute-force walk over every placement, on scenes with non-uniform scale,
// mirroring, large translations and nesting; moving placements at random
// ray times; and the graph's errors.
#include <gtest/gtest.h>

#include <bit>
#include <functional>
#include <random>

#include "accel/bvh/binned_sah_builder.h"
#include "accel/instance/top_level.h"
#include "raysift/accel/embree.h"
#include "raysift/accel/instanced.h"
#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/instanced.h"
#include "test_support.h"

namespace raysift {
namespace {

using test::random_triangles;

Placement place(ObjectRef::Kind kind, uint32_t index, const Affine& m, std::string name = {}) {
    return {{kind, index}, m, std::move(name)};
}

/// A random map with non-uniform scale, a random rotation and, where asked, a mirror.
Affine random_map(std::mt19937& rng, float spread, bool mirror) {
    std::uniform_real_distribution<float> u(-1, 1), scale(0.3f, 3.0f);
    const Vec3 axis = normalize(Vec3{u(rng), u(rng), u(rng)} + Vec3{0, 0, 0.01f});
    Vec3 s{scale(rng), scale(rng), scale(rng)};
    if (mirror) s.x = -s.x;
    return Affine::translation(Vec3{u(rng), u(rng), u(rng)} * spread) * Affine::rotation(axis, u(rng) * 180.0f) *
           Affine::scaling(s);
}

/// Three random meshes placed `n` times (every third mirrored), and, when
/// nested, groups of them placed again: leaf placements in three levels.
InstancedScene random_instanced(uint32_t seed, size_t n, bool nested, float spread = 6.0f) {
    std::mt19937 rng(seed);
    InstancedScene s;
    s.name = "random-instanced";
    for (uint32_t g = 0; g < 3; ++g) s.geometries.push_back(random_triangles(60 + 40 * g, seed + g));
    s.groups.push_back({"root", {}});
    for (size_t i = 0; i < n; ++i)
        s.groups[0].placements.push_back(
            place(ObjectRef::Kind::geometry, uint32_t(i % 3), random_map(rng, spread, i % 3 == 0)));
    if (nested) {
        // A group of four meshes, and a group placing that group twice, each placed at the root.
        s.groups.push_back({"inner", {}});
        for (uint32_t i = 0; i < 4; ++i)
            s.groups[1].placements.push_back(place(ObjectRef::Kind::geometry, i % 3, random_map(rng, 2.0f, i == 1)));
        s.groups.push_back({"outer", {}});
        for (uint32_t i = 0; i < 2; ++i)
            s.groups[2].placements.push_back(place(ObjectRef::Kind::group, 1, random_map(rng, 3.0f, i == 0)));
        for (uint32_t i = 0; i < 3; ++i)
            s.groups[0].placements.push_back(place(ObjectRef::Kind::group, 2, random_map(rng, spread, i == 2)));
        s.groups[0].placements.push_back(place(ObjectRef::Kind::group, 1, random_map(rng, spread, false)));
    }
    return s;
}

/// random_instanced with moving placements: every other mesh placed at the
/// root, and the inner group's first two, get a close map (moved, turned
/// about a random axis by up to 60 degrees, rescaled by up to 30 %): one
/// moving placement on every path. With `every_level` the root's group
/// placements move too, so paths move in two or three levels.
InstancedScene moving_instanced(uint32_t seed, size_t n, bool nested, bool every_level = false) {
    InstancedScene s = random_instanced(seed, n, nested);
    std::mt19937 rng(seed + 100);
    std::uniform_real_distribution<float> u(-1, 1);
    auto move = [&](Placement& p, float spread) {
        const Vec3 axis = normalize(Vec3{u(rng), u(rng), u(rng)} + Vec3{0, 0.01f, 0});
        const float grow = 1.0f + 0.3f * u(rng);
        p.close = Affine::translation(Vec3{u(rng), u(rng), u(rng)} * spread) * p.transform *
                  Affine::rotation(axis, 60.0f * u(rng)) * Affine::scaling({grow, grow, grow});
    };
    for (size_t i = 0; i < n; i += 2) move(s.groups[0].placements[i], 1.5f);
    if (nested) {
        move(s.groups[1].placements[0], 0.8f);
        move(s.groups[1].placements[1], 0.8f);
        if (every_level)
            for (size_t i = n; i < s.groups[0].placements.size(); ++i) move(s.groups[0].placements[i], 1.5f);
    }
    return s;
}

/// Rays from around the scene's box towards random points inside it, some with a finite window.
std::vector<Ray> rays_through(const BBox& box, size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    const Vec3 d = box.diagonal();
    auto inside = [&] { return box.lo + Vec3{u(rng) * d.x, u(rng) * d.y, u(rng) * d.z}; };
    std::vector<Ray> rays;
    for (size_t i = 0; i < n; ++i) {
        const Vec3 from = box.center() + (inside() - box.center()) * 2.5f;
        Ray r{from, 0.0f, inside() - from};
        if (i % 5 == 0) r.tmax = 0.8f;
        rays.push_back(r);
    }
    return rays;
}

/// Instanced agreement (shared/spec/ray-files.md v2): both miss, or both hit with
/// equal (inst, prim) or t within the tolerance; for occlusion only hit or miss.
bool instanced_agree(const Hit& a, const InstanceHit& ia, const Hit& b, const InstanceHit& ib, Query q) {
    if (a.is_hit() != b.is_hit()) return false;
    if (!a.is_hit() || q == Query::any) return true;
    if (ia.inst == ib.inst && a.prim == b.prim) return ia.geom == ib.geom;
    return hits_agree(a, b, q);
}

void expect_matches_reference(const InstancedScene& scene, const InstancedAccel& accel, std::span<const Ray> rays,
                              const std::string& what, std::span<const float> times = {}) {
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> want(rays.size()), got(rays.size());
        std::vector<InstanceHit> want_ids(rays.size()), got_ids(rays.size());
        trace_instanced_reference(scene, q, rays, want, want_ids, times);
        accel.trace_instanced(q, rays, got, got_ids, times);
        size_t hits = 0, bad = 0, other_ids = 0;
        for (size_t i = 0; i < rays.size(); ++i) {
            hits += want[i].is_hit();
            if (!instanced_agree(got[i], got_ids[i], want[i], want_ids[i], q) && bad++ < 3)
                ADD_FAILURE() << what << " ray " << i << " " << test::describe(rays[i]) << ": got "
                              << test::describe(got[i]) << " inst " << got_ids[i].inst << ", want "
                              << test::describe(want[i]) << " inst " << want_ids[i].inst;
            // The rule above forgives another (inst, prim) at the same t; the same
            // arithmetic must find the same one but for near-ties between kernels.
            if (q == Query::closest && want[i].is_hit() &&
                (got_ids[i].inst != want_ids[i].inst || got[i].prim != want[i].prim))
                ++other_ids;
        }
        EXPECT_EQ(bad, 0u) << what;
        EXPECT_LE(other_ids, hits / 200) << what << ": hits on another instance or triangle";
        EXPECT_GT(hits, rays.size() / 10) << what << ": too few rays hit to test anything";
    }
}

TEST(InstancingAffine, InverseUndoesTheMapAndNormalsStayPerpendicular) {
    std::mt19937 rng(3);
    for (int k = 0; k < 20; ++k) {
        const Affine m = random_map(rng, 1000.0f, k % 2 == 1);
        const Affine inv = m.inverse();
        const Vec3 p{0.3f, -1.2f, 2.5f};
        const Vec3 back = inv.point(m.point(p));
        EXPECT_NEAR(length(back - p), 0.0f, 1e-2f) << k;  // translations up to 1000
        // A tangent and the normal carried to the placed surface stay perpendicular; mirrors keep the side.
        const Vec3 e1{1, 0, 0}, e2{0, 1, 0}, n{0, 0, 1};
        const Vec3 placed_n = m.normal(n);
        EXPECT_NEAR(dot(normalize(placed_n), normalize(m.vector(e1))), 0.0f, 1e-4f);
        EXPECT_GT(dot(placed_n, cross(m.vector(e1), m.vector(e2))) * float(m.determinant() > 0 ? 1 : -1), 0.0f);
    }
}

TEST(InstancingScene, CountsInstancesAndVirtualTriangles) {
    const InstancedScene s = random_instanced(1, 9, true);
    // Root: 9 meshes, 3 x outer (2 x inner of 4) and 1 x inner: 9 + 24 + 4 leaves.
    EXPECT_EQ(s.instance_count(), 37u);
    uint64_t tris = 0;
    std::vector<uint32_t> seen;
    s.for_each_instance([&](uint32_t inst, uint32_t geom, const Affine&) {
        seen.push_back(inst);
        tris += s.geometries[geom].size();
    });
    EXPECT_EQ(s.virtual_triangles(), tris);
    EXPECT_EQ(s.unique_triangles(), 60u + 100u + 140u);
    for (uint32_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], i);
    std::vector<uint64_t> first;
    EXPECT_EQ(s.flatten(&first).size(), tris);
    EXPECT_EQ(first.size(), 37u);
}

class InstancingBottom : public ::testing::TestWithParam<const char*> {};

TEST_P(InstancingBottom, MatchesTheBruteForceWalkOverEveryPlacement) {
    for (bool nested : {false, true}) {
        const InstancedScene scene = random_instanced(7, 24, nested);
        const InstancedAccel accel(scene, {GetParam(), {}, 4});
        const auto rays = rays_through(scene.bounds(), test::scaled(1500), 11);
        expect_matches_reference(scene, accel, rays, std::string(GetParam()) + (nested ? " nested" : " flat"));
    }
}

TEST(InstancingAccel, CollapsedNestingAndOtherTopLevelsGiveTheSameHits) {
    // nesting=collapse (one level over the composed maps), the Morton top level, larger leaves and quantised bottoms.
    const InstancedScene scene = random_instanced(13, 20, true);
    const auto rays = rays_through(scene.bounds(), test::scaled(800), 3);
    for (const char* param : {"nesting=collapse", "top_builder=morton", "top_leaf=16", "nodes=quantised"}) {
        AccelConfig config;
        const std::string kv = param;
        config.params[kv.substr(0, kv.find('='))] = kv.substr(kv.find('=') + 1);
        const InstancedAccel accel(scene, instanced_options("bvh8", config));
        expect_matches_reference(scene, accel, rays, param);
    }
    AccelConfig bad;
    bad.params["nesting"] = "flat";
    EXPECT_THROW(instanced_options("bvh8", bad), std::invalid_argument);
}

TEST_P(InstancingBottom, LargeTranslationsAndExtremeScales) {
    // Copies far from the origin (1e5) at scales from 1e-3 to 1e3, all mirrored along one axis.
    InstancedScene s;
    s.name = "far";
    s.geometries.push_back(random_triangles(80, 5));
    s.groups.push_back({"root", {}});
    std::mt19937 rng(9);
    for (int i = 0; i < 12; ++i) {
        const float scale = std::pow(10.0f, float(i % 7) - 3.0f);
        const Vec3 at{1e5f + float(i) * 2e3f, -1e5f, 3e4f};
        s.groups[0].placements.push_back(place(ObjectRef::Kind::geometry, 0,
                                               Affine::translation(at) * Affine::scaling({-scale, scale, 0.5f * scale})));
    }
    const InstancedAccel accel(s, {GetParam(), {}, 2});
    // Rays aimed at each copy from near it, so small copies are hit too.
    std::vector<Ray> rays;
    std::uniform_real_distribution<float> u(-0.5f, 0.5f);
    s.for_each_instance([&](uint32_t, uint32_t, const Affine& m) {
        for (int k = 0; k < 60; ++k) {
            const Vec3 target = m.point({u(rng), u(rng), u(rng)});
            const Vec3 from = m.point(Vec3{u(rng), u(rng), u(rng)} * 8.0f + Vec3{0, 0, 6});
            rays.push_back({from, 0.0f, target - from});
        }
    });
    expect_matches_reference(s, accel, rays, GetParam());
}

INSTANTIATE_TEST_SUITE_P(Bottoms, InstancingBottom,
                         ::testing::Values("bvh8", "bvh2", "kdtree-sah", "grid", "grid2", "octree", "brute-force"),
                         [](const auto& info) {
                             std::string n = info.param;
                             for (char& c : n)
                                 if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                             return n;
                         });

/// The binned SAH tree a top level is collapsed from, over `boxes` with
/// their centres, leaves of at most `max_leaf` records (16 bins).
bvh::BinaryBvh top_tree(const std::vector<BBox>& boxes, uint32_t max_leaf) {
    std::vector<Vec3> centres;
    centres.reserve(boxes.size());
    for (const BBox& b : boxes) centres.push_back(b.center());
    bvh::BinnedSahBuilder::Config config;
    config.max_leaf = max_leaf;
    config.bins = 16;
    return bvh::BinnedSahBuilder::build({boxes, centres}, config);
}

/// The union of the input boxes under `ref`, checking on the way that every
/// slot's dequantised box holds the boxes below it and counting each record reached.
BBox check_top_subtree(const std::vector<instance::TopNode>& nodes, uint32_t ref, const bvh::BinaryBvh& tree,
                       std::span<const BBox> boxes, std::vector<int>& reached) {
    using instance::TopRef;
    BBox under;
    if (TopRef::is_leaf(ref)) {
        for (uint32_t k = TopRef::first(ref); k < TopRef::first(ref) + TopRef::count(ref); ++k) {
            ++reached.at(k);
            under.extend(boxes[tree.prims[k]]);
        }
        return under;
    }
    const instance::TopNode& node = nodes.at(ref);
    for (int j = 0; j < instance::kTopWidth; ++j) {
        EXPECT_EQ(node.valid >> j & 1, node.child[j] != TopRef::kEmpty ? 1 : 0) << "slot " << j;
        if (node.child[j] == TopRef::kEmpty) continue;
        const BBox below = check_top_subtree(nodes, node.child[j], tree, boxes, reached);
        for (int a = 0; a < 3; ++a) {
            EXPECT_LE(instance::dequantise(node.origin[a], node.exponent[a], node.q[2 * a][j]), below.lo[a]);
            EXPECT_GE(instance::dequantise(node.origin[a], node.exponent[a], node.q[2 * a + 1][j]), below.hi[a]);
        }
        under.extend(below);
    }
    return under;
}

TEST(InstancingTopLevel, FloatPlaneNodesTestAsTheQuantisedOnes) {
    // widen_top's nodes (levels that place groups) must give every ray the
    // quantised nodes' masks and entry distances, bit for bit, in Ize's form
    // of the node tests (their fused form is checked against exact slabs in
    // WideBvh.FusedNodeTestKeepsEveryBoxTheRayCrosses); the quantised nodes'
    // fused form, where the target has FMA, keeps every child and enters no later.
    std::mt19937 rng(23);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<BBox> boxes;
    for (int i = 0; i < 500; ++i) {
        const Vec3 at = Vec3{-300.0f, 2e4f, 5.0f} + Vec3{u(rng), u(rng), u(rng)} * 100.0f;
        const Vec3 d = Vec3{u(rng), u(rng), i % 4 == 0 ? 0.0f : u(rng)} * 3.0f;
        boxes.push_back({at, at + d});
    }
    const std::vector<instance::TopNode> nodes = instance::collapse_top(top_tree(boxes, 1));
    const std::vector<bvh::WideNode<instance::kTopWidth>> full = instance::widen_top(nodes);
    ASSERT_EQ(full.size(), nodes.size());
    BBox all;
    for (const BBox& b : boxes) all.extend(b);
    size_t hit_slots = 0;
    const std::vector<Ray> rays = rays_through(all, 400, 5);
    for (size_t i = 0; i < rays.size(); ++i) {
        Ray ray = rays[i];
        if (i % 7 == 0) ray.dir.y = 0.0f;  // a zero component: infinite reciprocals
        const instance::TopRay top_ray(ray);
        instance::TopRay slab_ray = top_ray;
        slab_ray.fused = false;
        for (size_t n = 0; n < nodes.size(); ++n) {
            alignas(32) float tq[instance::kTopWidth], tf[instance::kTopWidth], tz[instance::kTopWidth];
            const uint32_t mq = instance::intersect_top_node(nodes[n], slab_ray, ray.tmax, tq);
            const uint32_t mf = bvh::detail::intersect_node(full[n], slab_ray, ray.tmax, tf);
            ASSERT_EQ(mq, mf) << "node " << n;
            for (int j = 0; j < instance::kTopWidth; ++j) {
                EXPECT_EQ(full[n].child[j].bits, nodes[n].child[j]);
                if (mq >> j & 1) {
                    EXPECT_EQ(std::bit_cast<uint32_t>(tq[j]), std::bit_cast<uint32_t>(tf[j]));
                }
            }
            // The fused form (with FMA): every child the slab test meets, entered no later.
            const uint32_t mz = instance::intersect_top_node(nodes[n], top_ray, ray.tmax, tz);
            ASSERT_EQ(mf & ~mz, 0u) << "node " << n << ": the fused test loses a child";
            for (uint32_t m = mf; m; m &= m - 1) EXPECT_LE(tz[std::countr_zero(m)], tf[std::countr_zero(m)]);
            hit_slots += std::popcount(mq);
        }
    }
    EXPECT_GT(hit_slots, 1000u);  // the rays do meet the boxes
}

TEST(InstancingTopLevel, QuantisedChildBoxesHoldEveryPlacementBelowThem) {
    // Boxes of every size far from the origin, flat ones (a zero-extent axis), and a lone leaf.
    std::mt19937 rng(17);
    std::uniform_real_distribution<float> u(0, 1);
    for (size_t n : {size_t(1), size_t(3), size_t(2000)}) {
        for (uint32_t top_leaf : {1u, 4u, 16u}) {
            std::vector<BBox> boxes;
            for (size_t i = 0; i < n; ++i) {
                const Vec3 at = Vec3{1e5f, -3e4f, 7.0f} + Vec3{u(rng), u(rng), 0.0f} * 400.0f;
                const float size = std::pow(10.0f, u(rng) * 6.0f - 4.0f);
                const Vec3 d{size * u(rng), size * u(rng), i % 3 == 0 ? 0.0f : size * u(rng)};
                boxes.push_back({at, at + d});
            }
            const bvh::BinaryBvh tree = top_tree(boxes, top_leaf);
            // The collapse's own order, and the occlusion order over random occluding areas.
            std::vector<float> occluding(n);
            for (size_t k = 0; k < n; ++k) occluding[k] = boxes[tree.prims[k]].area() * u(rng);
            for (const bool ordered : {false, true}) {
                const std::vector<instance::TopNode> nodes = instance::collapse_top(
                    tree, ordered ? std::span<const float>(occluding) : std::span<const float>());
                ASSERT_FALSE(nodes.empty());
                std::vector<int> reached(n, 0);
                check_top_subtree(nodes, 0, tree, boxes, reached);
                for (size_t k = 0; k < n; ++k) ASSERT_EQ(reached[k], 1) << "record " << k << " of " << n;
            }
        }
    }
}

/// The leaves under `ref` in slot order, depth first.
void top_leaves_in_slot_order(const std::vector<instance::TopNode>& nodes, uint32_t ref, std::vector<uint32_t>& out) {
    if (instance::TopRef::is_leaf(ref)) {
        out.push_back(ref);
        return;
    }
    for (uint32_t child : nodes.at(ref).child)
        if (child != instance::TopRef::kEmpty) top_leaves_in_slot_order(nodes, child, out);
}

TEST(InstancingTopLevel, OcclusionOrderOnlyReordersChildren) {
    // The same leaves (the same record ranges) under either order, visited in
    // another order: the occlusion order permutes children, nothing else.
    std::mt19937 rng(23);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<BBox> boxes;
    for (int i = 0; i < 3000; ++i) {
        const Vec3 at = Vec3{u(rng), u(rng), u(rng)} * 100.0f;
        boxes.push_back({at, at + Vec3{1, 1, 1} * (0.1f + 4.0f * u(rng))});
    }
    const bvh::BinaryBvh tree = top_tree(boxes, 4);
    std::vector<float> occluding(boxes.size());
    for (size_t k = 0; k < occluding.size(); ++k) occluding[k] = boxes[tree.prims[k]].area() * u(rng);
    std::vector<uint32_t> plain, ordered;
    top_leaves_in_slot_order(instance::collapse_top(tree), 0, plain);
    top_leaves_in_slot_order(instance::collapse_top(tree, occluding), 0, ordered);
    EXPECT_NE(plain, ordered);
    std::sort(plain.begin(), plain.end());
    std::sort(ordered.begin(), ordered.end());
    EXPECT_EQ(plain, ordered);
}

TEST(InstancingAccel, TopLeafExtremesAndThreadCountsGiveTheSameHits) {
    const InstancedScene scene = random_instanced(31, 40, true);
    const auto rays = rays_through(scene.bounds(), test::scaled(1200), 6);
    for (const char* top_leaf : {"1", "16"}) {
        AccelConfig config;
        config.params["top_leaf"] = top_leaf;
        const InstancedAccel accel(scene, instanced_options("bvh8", config));
        expect_matches_reference(scene, accel, rays, std::string("top_leaf=") + top_leaf);
        for (Query q : {Query::closest, Query::any}) {
            std::vector<Hit> hits[2];
            std::vector<InstanceHit> ids[2];
            for (unsigned t : {1u, 2u}) {
                hits[t - 1].resize(rays.size());
                ids[t - 1].resize(rays.size());
                with_threads(t, [&] { accel.trace_instanced(q, rays, hits[t - 1], ids[t - 1]); });
            }
            for (size_t i = 0; i < rays.size(); ++i) {
                ASSERT_EQ(hits[0][i].t, hits[1][i].t) << i;
                ASSERT_EQ(hits[0][i].prim, hits[1][i].prim) << i;
                ASSERT_EQ(hits[0][i].u, hits[1][i].u) << i;
                ASSERT_EQ(ids[0][i].inst, ids[1][i].inst) << i;
            }
        }
    }
}

TEST(InstancingAccel, CoplanarPlacementsOfAFlatQuad) {
    // Copies of a unit quad in the plane z = 0, some mirrored, some far out: the
    // top level's boxes are flat, so its grids have no extent in z.
    InstancedScene s;
    s.name = "tiles";
    Scene quad;
    quad.add_triangle({0, 0, 0}, {1, 0, 0}, {1, 1, 0});
    quad.add_triangle({0, 0, 0}, {1, 1, 0}, {0, 1, 0});
    s.geometries.push_back(quad);
    s.groups.push_back({"root", {}});
    for (int i = 0; i < 30; ++i) {
        const float far = i % 5 == 0 ? 1e5f : 0.0f;
        const Vec3 scale{i % 2 ? -1.0f : 1.0f, 0.5f + 0.1f * float(i % 4), 1.0f};
        s.groups[0].placements.push_back(place(ObjectRef::Kind::geometry, 0,
                                               Affine::translation({far + 1.1f * float(i % 6), 1.3f * float(i / 6), 0}) *
                                                   Affine::scaling(scale)));
    }
    std::vector<Ray> rays;
    std::mt19937 rng(12);
    std::uniform_real_distribution<float> u(-0.2f, 1.2f);
    s.for_each_instance([&](uint32_t, uint32_t, const Affine& m) {
        for (int k = 0; k < 40; ++k) {
            const Vec3 target = m.point({u(rng), u(rng), 0});
            const Vec3 from = target + Vec3{u(rng) - 0.5f, u(rng) - 0.5f, k % 2 ? 3.0f : -3.0f};
            rays.push_back({from, 0.0f, target - from});
        }
    });
    for (const char* top_leaf : {"1", "4"}) {
        AccelConfig config;
        config.params["top_leaf"] = top_leaf;
        const InstancedAccel accel(s, instanced_options("bvh8", config));
        expect_matches_reference(s, accel, rays, std::string("tiles, top_leaf=") + top_leaf);
    }
}

TEST(InstancingAccel, LevelsOfOnePlacement) {
    // A root placing one group that places one mirrored, stretched mesh: every
    // top level is a lone leaf under a root node of one child.
    InstancedScene s;
    s.name = "lone";
    s.geometries.push_back(random_triangles(120, 3));
    s.groups.push_back({"root", {place(ObjectRef::Kind::group, 1, Affine::translation({3, -2, 1}) *
                                                                    Affine::rotation(normalize(Vec3{1, 2, 3}), 40.0f))}});
    s.groups.push_back({"one", {place(ObjectRef::Kind::geometry, 0, Affine::scaling({-2.0f, 0.5f, 1.5f}))}});
    const auto rays = rays_through(s.bounds(), test::scaled(600), 9);
    for (const char* nesting : {"keep", "collapse"}) {
        AccelConfig config;
        config.params["nesting"] = nesting;
        const InstancedAccel accel(s, instanced_options("bvh8", config));
        expect_matches_reference(s, accel, rays, std::string("lone, nesting=") + nesting);
    }
}

TEST(InstancingAccel, AgreesWithTheFlattenedSceneUnderBruteForce) {
    const InstancedScene scene = random_instanced(21, 30, true);
    std::vector<uint64_t> first;
    const Scene flat = scene.flatten(&first);
    const InstancedAccel accel(scene, {});
    BruteForce brute(flat);
    const auto rays = rays_through(scene.bounds(), test::scaled(2000), 4);
    std::vector<Hit> got(rays.size()), want(rays.size());
    std::vector<InstanceHit> ids(rays.size());
    accel.trace_instanced(Query::closest, rays, got, ids);
    brute.trace(Query::closest, rays, want);
    size_t agree = 0, hits = 0;
    for (size_t i = 0; i < rays.size(); ++i) {
        hits += want[i].is_hit();
        Hit mapped = got[i];
        if (got[i].is_hit()) mapped.prim = uint32_t(first[ids[i].inst] + got[i].prim);
        agree += hits_agree(mapped, want[i], Query::closest);
    }
    // The flattened triangles are rounded once in world space, the placed ones
    // meet rays rounded into object space: edge rays may differ, rarely.
    EXPECT_GE(double(agree), 0.995 * double(rays.size())) << agree << " of " << rays.size();
    EXPECT_GT(hits, rays.size() / 5);
}

TEST(InstancingAccel, TraceGivesTheSameHitsAsTraceInstanced) {
    const InstancedScene scene = random_instanced(2, 16, true);
    const InstancedAccel accel(scene, {"bvh8", {}, 4});
    const auto rays = rays_through(scene.bounds(), 500, 8);
    std::vector<Hit> a(rays.size()), b(rays.size());
    std::vector<InstanceHit> ids(rays.size());
    accel.trace(Query::closest, rays, a);
    accel.trace_instanced(Query::closest, rays, b, ids);
    for (size_t i = 0; i < rays.size(); ++i) {
        EXPECT_EQ(a[i].prim, b[i].prim);
        EXPECT_EQ(a[i].t, b[i].t);
        EXPECT_EQ(b[i].is_hit(), ids[i].inst != kInvalidPrim);
    }
}

TEST(InstancingAccel, UntraceableRaysMissAndStatsCountInstances) {
    const InstancedScene scene = random_instanced(4, 10, false);
    const InstancedAccel accel(scene, {});
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<Ray> rays{{{nan, 0, 0}, 0, {1, 0, 0}}, {{0, 0, 0}, 0, {0, 0, 0}}, {{0, 0, 0}, 1, {1, 0, 0}, 0}};
    std::vector<Hit> hits(rays.size());
    std::vector<InstanceHit> ids(rays.size());
    accel.trace_instanced(Query::closest, rays, hits, ids);
    for (size_t i = 0; i < rays.size(); ++i) EXPECT_FALSE(hits[i].is_hit()) << i;
    const AccelStats s = accel.stats();
    auto figure = [&](const std::string& name) {
        for (const auto& [k, v] : s.figures)
            if (k == name) return v;
        ADD_FAILURE() << "no figure " << name;
        return 0.0;
    };
    EXPECT_EQ(figure("instances"), 10.0);
    EXPECT_EQ(figure("virtual triangles"), double(scene.virtual_triangles()));
    EXPECT_GT(figure("top-level bytes per placement"), double(sizeof(InstancedAccel::Record)));
    EXPECT_LE(figure("top-level bytes per placement"), 120.0);
}

InstancedScene two_groups() {
    InstancedScene s;
    s.name = "graph";
    s.geometries.push_back(random_triangles(10, 1));
    s.groups.push_back({"root", {place(ObjectRef::Kind::group, 1, Affine::identity(), "tree")}});
    s.groups.push_back({"tree", {place(ObjectRef::Kind::geometry, 0, Affine::identity(), "leaf")}});
    return s;
}

void expect_input_error(const InstancedScene& s, const std::string& fragment) {
    try {
        s.validate();
        ADD_FAILURE() << "no error, expected one naming '" << fragment << "'";
    } catch (const InputError& e) {
        EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    }
}

TEST(InstancingScene, RejectsCyclesDanglingIdsSingularMapsAndDeepNesting) {
    InstancedScene cycle = two_groups();
    cycle.groups[1].placements.push_back(place(ObjectRef::Kind::group, 0, Affine::identity(), "back-to-root"));
    expect_input_error(cycle, "tree/back-to-root");

    InstancedScene dangling = two_groups();
    dangling.groups[1].placements[0].object.index = 5;
    expect_input_error(dangling, "tree/leaf: geometry 5 does not exist");

    InstancedScene singular = two_groups();
    singular.groups[1].placements[0].transform = Affine::scaling({1, 0, 1});
    expect_input_error(singular, "singular");

    InstancedScene nan = two_groups();
    nan.groups[0].placements[0].transform.m[1][3] = std::numeric_limits<float>::quiet_NaN();
    expect_input_error(nan, "root/tree: the transform is not finite");

    // A chain of groups deeper than the limit: every level is counted, the error names the first one too deep.
    InstancedScene deep = two_groups();
    deep.max_depth = 2;
    EXPECT_NO_THROW(deep.validate());
    deep.groups[1].placements[0] = place(ObjectRef::Kind::group, 2, Affine::identity(), "branch");
    deep.groups.push_back({"twig", {place(ObjectRef::Kind::geometry, 0, Affine::identity(), "bud")}});
    expect_input_error(deep, "twig/bud: instances nested deeper than the maximum depth 2");
    EXPECT_THROW(InstancedAccel(deep, {}), InputError);
}

TEST(InstancingBuiltin, ForestsAreDeterministicAndNested) {
    const InstancedScene a = load_instanced_scene("builtin:forest-50");
    const InstancedScene b = load_instanced_scene("builtin:forest-50");
    ASSERT_EQ(a.groups[a.root].placements.size(), b.groups[b.root].placements.size());
    EXPECT_EQ(a.instance_count(), 51u);  // 50 models and the ground
    EXPECT_EQ(a.groups[a.root].placements[7].transform.m, b.groups[b.root].placements[7].transform.m);
    const InstancedScene nested = load_instanced_scene("builtin:forest-nested-3");
    EXPECT_EQ(nested.instance_count(), 3u * 16u + 1u);
    EXPECT_NO_THROW(nested.validate());
    EXPECT_THROW(load_instanced_scene("builtin:forest-0"), InputError);
    EXPECT_THROW(load_instanced_scene("builtin:forest-x"), InputError);
    const InstancedAccel accel(nested, {});
    const auto rays = rays_through(nested.bounds(), test::scaled(200), 2);
    expect_matches_reference(nested, accel, rays, "forest-nested-3");
}

/// Where to aim rays at a moving scene: its box at shutter open, tighter than
/// bounds()'s box of boxes over the shutter, so that enough rays hit.
BBox aim_box(const InstancedScene& scene) {
    InstancedScene still = scene;
    for (InstanceGroup& g : still.groups)
        for (Placement& p : g.placements) p.close.reset();
    return still.bounds();
}

std::vector<float> random_times(size_t n, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<float> times(n);
    for (float& t : times) t = u(rng);
    times[0] = 0.0f;  // the ends of the shutter
    times[1] = 1.0f;
    return times;
}

class InstancingMotionBottom : public ::testing::TestWithParam<const char*> {};

TEST_P(InstancingMotionBottom, MovingPlacementsMatchTheReferenceAtRandomTimes) {
    for (bool nested : {false, true}) {
        const InstancedScene scene = moving_instanced(17, 24, nested);
        const auto rays = rays_through(aim_box(scene), test::scaled(1500), 19);
        const auto times = random_times(rays.size(), 23);
        for (const char* nesting : {"keep", "collapse"}) {
            AccelConfig config;
            config.params["nesting"] = nesting;
            const InstancedAccel accel(scene, instanced_options(GetParam(), config));
            EXPECT_TRUE(accel.moving());
            expect_matches_reference(scene, accel, rays,
                                     std::string(GetParam()) + (nested ? " nested " : " flat ") + nesting, times);
        }
    }
}

INSTANTIATE_TEST_SUITE_P(Bottoms, InstancingMotionBottom, ::testing::Values("bvh8", "kdtree-sah"));

TEST(InstancingMotion, PathsMovingInSeveralLevelsMatchTheReference) {
    const InstancedScene scene = moving_instanced(29, 12, true, true);
    const auto rays = rays_through(aim_box(scene), test::scaled(1500), 31);
    const auto times = random_times(rays.size(), 37);
    const InstancedAccel accel(scene, {});
    expect_matches_reference(scene, accel, rays, "moving in three levels", times);
    // One level of two time steps cannot hold a motion composed of two: refused, naming the instance.
    AccelConfig collapse;
    collapse.params["nesting"] = "collapse";
    EXPECT_THROW(InstancedAccel(scene, instanced_options("bvh8", collapse)), InputError);
    EXPECT_THROW(scene.flatten(), InputError);
}

TEST(InstancingMotion, ThreadCountsGiveBitIdenticalHits) {
    const InstancedScene scene = moving_instanced(41, 30, true);
    const auto rays = rays_through(aim_box(scene), test::scaled(1500), 43);
    const auto times = random_times(rays.size(), 47);
    const InstancedAccel accel(scene, {});
    for (Query q : {Query::closest, Query::any}) {
        std::vector<Hit> hits[2], flat[2];
        std::vector<InstanceHit> ids[2];
        for (unsigned t : {1u, 2u}) {
            hits[t - 1].resize(rays.size());
            flat[t - 1].resize(rays.size());
            ids[t - 1].resize(rays.size());
            with_threads(t, [&] {
                accel.trace_instanced(q, rays, hits[t - 1], ids[t - 1], times);
                accel.trace(q, rays, times, flat[t - 1]);  // Accel::trace at the rays' times
            });
        }
        for (size_t i = 0; i < rays.size(); ++i) {
            ASSERT_EQ(hits[0][i].t, hits[1][i].t) << i;
            ASSERT_EQ(hits[0][i].prim, hits[1][i].prim) << i;
            ASSERT_EQ(hits[0][i].u, hits[1][i].u) << i;
            ASSERT_EQ(ids[0][i].inst, ids[1][i].inst) << i;
            ASSERT_EQ(flat[0][i].t, hits[0][i].t) << i;
            ASSERT_EQ(flat[1][i].prim, hits[0][i].prim) << i;
        }
    }
}

TEST(InstancingMotion, TheShutterEndsAreTheStillScenesOfTheOpenAndCloseMaps) {
    const InstancedScene scene = moving_instanced(53, 24, true);
    InstancedScene at_open = scene, at_close = scene;
    for (InstanceGroup& g : at_open.groups)
        for (Placement& p : g.placements) p.close.reset();
    for (InstanceGroup& g : at_close.groups)
        for (Placement& p : g.placements)
            if (p.close) p.transform = *p.close, p.close.reset();
    ASSERT_FALSE(at_open.moving());
    const auto rays = rays_through(aim_box(scene), test::scaled(1500), 59);
    for (const char* nesting : {"keep", "collapse"}) {
        AccelConfig config;
        config.params["nesting"] = nesting;
        const InstancedAccel moving(scene, instanced_options("bvh8", config));
        for (const auto& [still_scene, time] : {std::pair{&at_open, 0.0f}, std::pair{&at_close, 1.0f}}) {
            const InstancedAccel still(*still_scene, instanced_options("bvh8", config));
            const std::vector<float> times(rays.size(), time);
            for (Query q : {Query::closest, Query::any}) {
                std::vector<Hit> a(rays.size()), b(rays.size());
                std::vector<InstanceHit> ia(rays.size()), ib(rays.size());
                moving.trace_instanced(q, rays, a, ia, times);
                still.trace_instanced(q, rays, b, ib);
                size_t hits = 0;
                for (size_t i = 0; i < rays.size(); ++i) {
                    hits += b[i].is_hit();
                    ASSERT_EQ(a[i].is_hit(), b[i].is_hit()) << nesting << " t=" << time << " ray " << i;
                    if (q == Query::any || !b[i].is_hit()) continue;
                    ASSERT_EQ(a[i].t, b[i].t) << nesting << " t=" << time << " ray " << i;
                    ASSERT_EQ(a[i].prim, b[i].prim) << i;
                    ASSERT_EQ(ia[i].inst, ib[i].inst) << i;
                }
                EXPECT_GT(hits, rays.size() / 10);
            }
        }
    }
}

TEST(InstancingMotion, BoundsHoldTheMovingTrianglesThroughTheShutter) {
    const InstancedScene scene = moving_instanced(61, 16, true, true);
    const BBox box = scene.bounds();
    // Every world vertex at 33 times, carried down its path as the tracers carry rays up it.
    std::function<void(uint32_t, const Affine&, float)> visit = [&](uint32_t g, const Affine& to_world, float t) {
        for (const Placement& p : scene.groups[g].placements) {
            const Affine m = to_world * p.at(t);
            if (p.object.kind == ObjectRef::Kind::group) {
                visit(p.object.index, m, t);
                continue;
            }
            for (const Vec3& v : scene.geometries[p.object.index].positions) {
                const Vec3 w = m.point(v);
                for (int a = 0; a < 3; ++a) ASSERT_TRUE(w[a] >= box.lo[a] && w[a] <= box.hi[a]) << t;
            }
        }
    };
    for (int k = 0; k <= 32; ++k) visit(scene.root, Affine::identity(), k / 32.0f);
}

TEST(InstancingMotion, RejectsCloseMapsSingularSomewhereInTheShutter) {
    auto with_close = [](const Affine& close) {
        InstancedScene s = two_groups();
        s.groups[1].placements[0].close = close;
        return s;
    };
    EXPECT_NO_THROW(with_close(Affine::rotation({0, 1, 0}, 90.0f)).validate());
    Affine nan = Affine::identity();
    nan.m[0][3] = std::numeric_limits<float>::infinity();
    expect_input_error(with_close(nan), "tree/leaf: the transform at close is not finite");
    expect_input_error(with_close(Affine::scaling({1, 1, 0})), "the transform at close is singular");
    // A mirror at close: the determinant goes from 1 to -1 through 0.
    expect_input_error(with_close(Affine::scaling({-1, 1, 1})), "turns singular within the shutter");
    // Half a turn: (1-t) I + t R(180) is singular at t = 1/2 though both ends have determinant 1.
    expect_input_error(with_close(Affine::rotation({0, 0, 1}, 180.0f)), "turns singular within the shutter");
    // Positive at both ends and at every t = k/64, negative in a window inside
    // (0.505, 0.51): found at the cubic's extreme, not at the samples.
    expect_input_error(with_close(Affine::scaling({-0.9802f, -0.9608f, 1})), "turns singular within the shutter");
    EXPECT_THROW(InstancedAccel(with_close(Affine::scaling({-1, 1, 1})), {}), InputError);
}

TEST(InstancingBuiltin, TheMovingForestMovesEveryModelAndStaysOnTheSamePlaces) {
    const InstancedScene still = load_instanced_scene("builtin:forest-30");
    const InstancedScene moving = load_instanced_scene("builtin:forest-motion-30");
    ASSERT_TRUE(moving.moving());
    const auto& a = still.groups[still.root].placements;
    const auto& b = moving.groups[moving.root].placements;
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i + 1 < a.size(); ++i) {  // the ground (last) holds still
        EXPECT_EQ(a[i].transform.m, b[i].transform.m) << i;
        ASSERT_TRUE(b[i].moving()) << i;
    }
    EXPECT_FALSE(b.back().moving());
    const Scene flat = moving.flatten();
    EXPECT_EQ(flat.time_step_count(), 2u);
    const InstancedAccel accel(moving, {});
    const auto rays = rays_through(moving.bounds(), test::scaled(400), 67);
    expect_matches_reference(moving, accel, rays, "forest-motion-30", random_times(rays.size(), 71));
}

#ifdef RAYSIFT_HAVE_EMBREE
TEST(InstancingEmbree, EmbreesMovingInstancesFindTheSameHits) {
    for (bool nested : {false, true}) {
        const InstancedScene scene = moving_instanced(73, 30, nested);
        const auto embree = build_embree_instanced(scene, {});
        const InstancedAccel ours(scene, {});
        const auto rays = rays_through(aim_box(scene), 3000, 79);
        const auto times = random_times(rays.size(), 83);
        for (Query q : {Query::closest, Query::any}) {
            std::vector<Hit> a(rays.size()), b(rays.size());
            embree->trace(q, rays, times, a);
            ours.trace(q, rays, times, b);
            const Agreement agreement = compare_hits(a, b, q);
            size_t hits = 0;
            for (const Hit& h : b) hits += h.is_hit();
            EXPECT_GT(hits, rays.size() / 10);
            EXPECT_GE(agreement.fraction(), 0.995) << (nested ? "nested" : "flat") << (q == Query::closest ? " closest" : " any");
        }
    }
    EXPECT_THROW(build_embree_instanced(moving_instanced(73, 12, true, true), {}), InputError);
}

TEST(InstancingEmbree, EmbreesInstancingFindsTheSameHits) {
    for (const char* spec : {"builtin:forest-40", "builtin:forest-nested-4"}) {
        const InstancedScene scene = load_instanced_scene(spec);
        const auto embree = build_embree_instanced(scene, {});
        const InstancedAccel ours(scene, {});
        const auto rays = rays_through(scene.bounds(), 2000, 5);
        for (Query q : {Query::closest, Query::any}) {
            std::vector<Hit> a(rays.size()), b(rays.size());
            embree->trace(q, rays, a);
            ours.trace(q, rays, b);
            const Agreement agreement = compare_hits(a, b, q);
            size_t hits = 0;
            for (const Hit& h : b) hits += h.is_hit();
            EXPECT_GT(hits, rays.size() / 10) << spec;
            // Embree is not watertight: a few edge rays may differ.
            EXPECT_GE(agreement.fraction(), 0.995) << spec << (q == Query::closest ? " closest" : " any");
        }
    }
}
#endif

}  // namespace
}  // namespace raysift
