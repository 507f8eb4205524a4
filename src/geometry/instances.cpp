// The instanced scene model (geometry/instances.h): affine maps, validation
// of the instance graph, and walks over its leaf placements.
#include "raysift/geometry/instances.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "raysift/core/error.h"

namespace raysift {

Affine Affine::translation(const Vec3& t) {
    Affine a;
    for (int r = 0; r < 3; ++r) a.m[r][3] = t[r];
    return a;
}

Affine Affine::scaling(const Vec3& s) {
    Affine a;
    for (int r = 0; r < 3; ++r) a.m[r][r] = s[r];
    return a;
}

Affine Affine::rotation(const Vec3& axis, float degrees) {
    const double angle = double(degrees) * std::numbers::pi / 180.0;
    const double c = std::cos(angle), s = std::sin(angle), k = 1.0 - c;
    const double x = axis.x, y = axis.y, z = axis.z;
    Affine a;
    const double rows[3][3] = {{c + x * x * k, x * y * k - z * s, x * z * k + y * s},
                               {y * x * k + z * s, c + y * y * k, y * z * k - x * s},
                               {z * x * k - y * s, z * y * k + x * s, c + z * z * k}};
    for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 3; ++col) a.m[r][col] = float(rows[r][col]);
    return a;
}

BBox Affine::box(const BBox& b) const {
    if (b.is_empty()) return {};
    // Arvo's box transform (Graphics Gems, 1990): the centre mapped, the half
    // extent by |L|; widened by the rounding of both, so it holds every corner.
    const Vec3 c = b.center(), e = b.diagonal() * 0.5f;
    BBox out;
    for (int r = 0; r < 3; ++r) {
        const float centre = m[r][0] * c.x + m[r][1] * c.y + m[r][2] * c.z + m[r][3];
        const float half = std::fabs(m[r][0]) * e.x + std::fabs(m[r][1]) * e.y + std::fabs(m[r][2]) * e.z;
        const float magnitude = std::fabs(m[r][0] * c.x) + std::fabs(m[r][1] * c.y) + std::fabs(m[r][2] * c.z) +
                                std::fabs(m[r][3]) + half;
        const float pad = 8.0f * std::numeric_limits<float>::epsilon() * magnitude;
        out.lo[r] = centre - half - pad;
        out.hi[r] = centre + half + pad;
    }
    return out;
}

double Affine::determinant() const {
    const auto& a = m;
    return double(a[0][0]) * (double(a[1][1]) * a[2][2] - double(a[1][2]) * a[2][1]) -
           double(a[0][1]) * (double(a[1][0]) * a[2][2] - double(a[1][2]) * a[2][0]) +
           double(a[0][2]) * (double(a[1][0]) * a[2][1] - double(a[1][1]) * a[2][0]);
}

bool Affine::is_finite() const {
    for (const auto& row : m)
        for (float v : row)
            if (!std::isfinite(v)) return false;
    return true;
}

Affine Affine::inverse() const {
    const double det = determinant();
    const auto& a = m;
    // The adjugate of L over the determinant, then t' = -L^-1 t.
    const double scale = 1.0 / det;
    double inv[3][3];
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
            const int r1 = (c + 1) % 3, r2 = (c + 2) % 3, c1 = (r + 1) % 3, c2 = (r + 2) % 3;
            inv[r][c] = (double(a[r1][c1]) * a[r2][c2] - double(a[r1][c2]) * a[r2][c1]) * scale;
        }
    }
    Affine out;
    for (int r = 0; r < 3; ++r) {
        double t = 0;
        for (int c = 0; c < 3; ++c) {
            out.m[r][c] = float(inv[r][c]);
            t -= inv[r][c] * a[c][3];
        }
        out.m[r][3] = float(t);
    }
    return out;
}

Vec3 Affine::normal(const Vec3& n) const {
    // The inverse transpose of L equals its cofactor matrix over the determinant;
    // the cofactors alone keep the direction (the sign of det flips it back below).
    const auto& a = m;
    Vec3 out;
    for (int r = 0; r < 3; ++r) {
        const int r1 = (r + 1) % 3, r2 = (r + 2) % 3;
        const Vec3 cof{a[r1][1] * a[r2][2] - a[r1][2] * a[r2][1], a[r1][2] * a[r2][0] - a[r1][0] * a[r2][2],
                       a[r1][0] * a[r2][1] - a[r1][1] * a[r2][0]};
        out[r] = dot(cof, n);
    }
    return determinant() < 0 ? -out : out;
}

Affine Affine::operator*(const Affine& inner) const {
    Affine out;
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) {
            double v = c == 3 ? m[r][3] : 0.0;
            for (int k = 0; k < 3; ++k) v += double(m[r][k]) * inner.m[k][c];
            out.m[r][c] = float(v);
        }
    }
    return out;
}

namespace {

std::string placement_label(const std::string& who, const InstanceGroup& g, size_t i) {
    const Placement& p = g.placements[i];
    std::string label = p.name.empty() ? "placement " + std::to_string(i) : p.name;
    if (!g.name.empty()) label = g.name + "/" + label;
    return who + ": " + label;
}

/// Depth-first check from group g at `depth` (placements above it); `on_path`
/// marks groups being visited; `who` names the scene in messages.
void check_group(const InstancedScene& s, const std::string& who, uint32_t g, uint32_t depth,
                 std::vector<uint8_t>& on_path, std::vector<uint32_t>& checked_depth) {
    if (checked_depth[g] != 0 && checked_depth[g] <= depth + 1) return;  // already checked from as deep
    on_path[g] = 1;
    const InstanceGroup& group = s.groups[g];
    for (size_t i = 0; i < group.placements.size(); ++i) {
        const Placement& p = group.placements[i];
        auto fail = [&](const std::string& what) { return InputError(placement_label(who, group, i) + ": " + what); };
        if (!p.transform.is_finite()) throw fail("the transform is not finite");
        const double det = p.transform.determinant();
        if (!(std::fabs(det) > 1e-30)) throw fail("the transform is singular (determinant 0)");
        if (depth + 1 > s.max_depth)
            throw fail("instances nested deeper than the maximum depth " + std::to_string(s.max_depth));
        if (p.object.kind == ObjectRef::Kind::geometry) {
            if (p.object.index >= s.geometries.size())
                throw fail("geometry " + std::to_string(p.object.index) + " does not exist");
            continue;
        }
        if (p.object.index >= s.groups.size()) throw fail("group " + std::to_string(p.object.index) + " does not exist");
        if (on_path[p.object.index]) throw fail("the instance graph has a cycle here");
        check_group(s, who, p.object.index, depth + 1, on_path, checked_depth);
    }
    on_path[g] = 0;
    checked_depth[g] = depth + 1;
}

}  // namespace

void InstancedScene::validate(const std::string& source) const {
    const std::string who = !source.empty() ? source : name.empty() ? std::string("instanced scene") : name;
    if (root >= groups.size()) throw InputError(who + ": the root group does not exist");
    if (max_depth == 0) throw InputError(who + ": the maximum instance depth must be at least 1");
    std::vector<uint8_t> on_path(groups.size(), 0);
    std::vector<uint32_t> checked_depth(groups.size(), 0);
    check_group(*this, who, root, 0, on_path, checked_depth);
    if (instance_count() >= uint64_t(kInvalidPrim))
        throw InputError(who + ": more than " + std::to_string(kInvalidPrim - 1) + " instances");
}

namespace {

uint64_t leaves_of(const InstancedScene& s, uint32_t g, std::vector<uint64_t>& memo) {
    if (memo[g] != std::numeric_limits<uint64_t>::max()) return memo[g];
    uint64_t n = 0;
    for (const Placement& p : s.groups[g].placements) {
        const uint64_t add = p.object.kind == ObjectRef::Kind::geometry ? 1 : leaves_of(s, p.object.index, memo);
        n = std::min(n + add, std::numeric_limits<uint64_t>::max() - 1);  // saturate: validate rejects it anyway
    }
    return memo[g] = n;
}

void walk(const InstancedScene& s, uint32_t g, const Affine& to_world, uint32_t& next,
          const std::function<void(uint32_t, uint32_t, const Affine&)>& fn) {
    for (const Placement& p : s.groups[g].placements) {
        const Affine m = to_world * p.transform;
        if (p.object.kind == ObjectRef::Kind::geometry) fn(next++, p.object.index, m);
        else walk(s, p.object.index, m, next, fn);
    }
}

}  // namespace

uint64_t InstancedScene::leaf_count(uint32_t group) const {
    std::vector<uint64_t> memo(groups.size(), std::numeric_limits<uint64_t>::max());
    return leaves_of(*this, group, memo);
}

uint64_t InstancedScene::unique_triangles() const {
    uint64_t n = 0;
    for (const Scene& g : geometries) n += g.size();
    return n;
}

uint64_t InstancedScene::virtual_triangles() const {
    // Per group: the triangles under one placement of it, memoised bottom up by a walk of counts.
    std::vector<double> tris(groups.size(), -1.0);
    std::function<double(uint32_t)> of = [&](uint32_t g) {
        if (tris[g] >= 0) return tris[g];
        double n = 0;
        for (const Placement& p : groups[g].placements)
            n += p.object.kind == ObjectRef::Kind::geometry ? double(geometries[p.object.index].size())
                                                           : of(p.object.index);
        return tris[g] = n;
    };
    return uint64_t(of(root));
}

void InstancedScene::for_each_instance(const std::function<void(uint32_t, uint32_t, const Affine&)>& fn) const {
    uint32_t next = 0;
    walk(*this, root, Affine::identity(), next, fn);
}

Scene InstancedScene::flatten(std::vector<uint64_t>* first_prim, std::vector<uint32_t>* geometry_of) const {
    Scene flat;
    flat.name = name + " (flattened)";
    flat.view = view;
    for_each_instance([&](uint32_t, uint32_t geom, const Affine& m) {
        const Scene& g = geometries[geom];
        if (first_prim) first_prim->push_back(flat.size());
        if (geometry_of) geometry_of->push_back(geom);
        const auto base = uint32_t(flat.positions.size());
        for (const Vec3& p : g.positions) flat.positions.push_back(m.point(p));
        for (const auto& t : g.indices) flat.indices.push_back({base + t[0], base + t[1], base + t[2]});
    });
    return flat;
}

BBox InstancedScene::bounds() const {
    std::vector<BBox> geometry_bounds;
    for (const Scene& g : geometries) geometry_bounds.push_back(g.bounds());
    BBox out;
    for_each_instance([&](uint32_t, uint32_t geom, const Affine& m) { out.extend(m.box(geometry_bounds[geom])); });
    return out;
}

InstancedScene single_instance(Scene scene) {
    InstancedScene s;
    s.name = scene.name;
    s.view = scene.view;
    s.geometries.push_back(std::move(scene));
    s.groups.push_back({"root", {Placement{{ObjectRef::Kind::geometry, 0}, Affine::identity(), "instance 0"}}});
    return s;
}

}  // namespace raysift
