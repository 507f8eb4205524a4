// The instanced scene model (geometry/instances.h): affine maps, validation
// of the instance graph (and of moving placements' maps over the shutter),
// and walks over its leaf placements.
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

Affine Affine::lerp(const Affine& a, const Affine& b, float t) {
    Affine out;
    const float s = 1.0f - t;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) out.m[r][c] = s * a.m[r][c] + t * b.m[r][c];
    return out;
}

namespace {

/// Why a moving placement's map is unusable somewhere in the shutter, or
/// empty. det((1-t) M0 + t M1) is a cubic in t: it keeps its sign on [0, 1]
/// when it does at both ends and at its extremes inside. The extremes are
/// found from the cubic through its values at t = 0, 1/3, 2/3, 1 (Newton's
/// forward differences); besides them 64 evenly spaced times are checked,
/// each as the tracers compute the map (Affine::lerp, then the determinant).
std::string motion_fault(const Placement& p) {
    if (!p.close->is_finite()) return "the transform at close is not finite";
    auto det_at = [&](double t) { return p.at(float(t)).determinant(); };
    const double d0 = det_at(0.0);
    if (!(std::fabs(p.close->determinant()) > 1e-30)) return "the transform at close is singular (determinant 0)";
    auto keeps_sign = [&](double t) {
        const double d = det_at(t);
        return std::fabs(d) > 1e-30 && (d > 0) == (d0 > 0);
    };
    auto fault_at = [&](double t) {
        return "the interpolated transform turns singular within the shutter (its determinant changes sign by t = " +
               std::to_string(t) + ")";
    };
    for (int k = 1; k <= 64; ++k)
        if (!keeps_sign(k / 64.0)) return fault_at(k / 64.0);
    // p(s) at s = 3t: f0 + D1 s + D2 s(s-1)/2 + D3 s(s-1)(s-2)/6; p'(s) = a s^2 + b s + c.
    const double f0 = d0, f1 = det_at(1.0 / 3), f2 = det_at(2.0 / 3), f3 = det_at(1.0);
    const double d1 = f1 - f0, d2 = f2 - 2 * f1 + f0, d3 = f3 - 3 * f2 + 3 * f1 - f0;
    const double a = d3 / 2, b = d2 - d3, c = d1 - d2 / 2 + d3 / 3;
    std::vector<double> roots;
    if (a != 0) {
        const double disc = b * b - 4 * a * c;
        if (disc >= 0) roots = {(-b - std::sqrt(disc)) / (2 * a), (-b + std::sqrt(disc)) / (2 * a)};
    } else if (b != 0) {
        roots = {-c / b};
    }
    for (double s : roots)
        if (s > 0 && s < 3 && !keeps_sign(s / 3)) return fault_at(s / 3);
    return {};
}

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
        if (p.moving())
            if (const std::string fault = motion_fault(p); !fault.empty()) throw fail(fault);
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

using MotionVisit = std::function<void(uint32_t, uint32_t, const Affine&, const Affine&, uint32_t)>;

void walk_motion(const InstancedScene& s, uint32_t g, const Affine& open, const Affine& close, uint32_t moving,
                 uint32_t& next, const MotionVisit& fn) {
    for (const Placement& p : s.groups[g].placements) {
        const Affine m0 = open * p.transform, m1 = close * (p.moving() ? *p.close : p.transform);
        const uint32_t n = moving + (p.moving() ? 1 : 0);
        if (p.object.kind == ObjectRef::Kind::geometry) fn(next++, p.object.index, m0, m1, n);
        else walk_motion(s, p.object.index, m0, m1, n, next, fn);
    }
}

/// Group g's box in its own space over the whole shutter: the union of its
/// placements' object boxes carried by the open and the close map (see bounds()).
BBox group_box(const InstancedScene& s, uint32_t g, const std::vector<BBox>& geometry_boxes,
               std::vector<std::optional<BBox>>& memo) {
    if (memo[g]) return *memo[g];
    BBox out;
    for (const Placement& p : s.groups[g].placements) {
        const BBox b = p.object.kind == ObjectRef::Kind::geometry ? geometry_boxes[p.object.index]
                                                                  : group_box(s, p.object.index, geometry_boxes, memo);
        out.extend(p.transform.box(b));
        if (p.moving()) out.extend(p.close->box(b));
    }
    memo[g] = out;
    return out;
}

}  // namespace

bool InstancedScene::moving() const {
    for (const InstanceGroup& g : groups)
        for (const Placement& p : g.placements)
            if (p.moving()) return true;
    return false;
}

void InstancedScene::for_each_instance_motion(const MotionVisit& fn) const {
    uint32_t next = 0;
    walk_motion(*this, root, Affine::identity(), Affine::identity(), 0, next, fn);
}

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
    for_each_instance_motion([&](uint32_t inst, uint32_t geom, const Affine& open, const Affine&, uint32_t) {
        fn(inst, geom, open);
    });
}

Scene InstancedScene::flatten(std::vector<uint64_t>* first_prim, std::vector<uint32_t>* geometry_of) const {
    Scene flat;
    flat.name = name + " (flattened)";
    flat.view = view;
    const bool moves = moving();
    std::vector<Vec3> at_close;
    for_each_instance_motion([&](uint32_t inst, uint32_t geom, const Affine& m, const Affine& m_close,
                                 uint32_t moving_on_path) {
        if (moving_on_path > 1)
            throw InputError(name + ": instance " + std::to_string(inst) +
                             " moves in two levels, which a flattened scene of two time steps cannot follow");
        const Scene& g = geometries[geom];
        if (first_prim) first_prim->push_back(flat.size());
        if (geometry_of) geometry_of->push_back(geom);
        const auto base = uint32_t(flat.positions.size());
        for (const Vec3& p : g.positions) flat.positions.push_back(m.point(p));
        if (moves)
            for (const Vec3& p : g.positions) at_close.push_back(m_close.point(p));
        for (const auto& t : g.indices) flat.indices.push_back({base + t[0], base + t[1], base + t[2]});
    });
    // One moving placement on a path: the world map A M(t) B is linear in t, so every vertex moves linearly.
    if (moves) flat.time_steps = {flat.positions, std::move(at_close)};
    return flat;
}

BBox InstancedScene::bounds() const {
    // A moving scene level by level: a point p of a box B moves to
    // M(t) p = (1-t) M0 p + t M1 p, a convex combination of two points of the
    // box around M0 B and M1 B, which is convex.
    std::vector<BBox> geometry_bounds;
    for (const Scene& g : geometries) geometry_bounds.push_back(g.bounds());
    if (moving()) {
        std::vector<std::optional<BBox>> memo(groups.size());
        return group_box(*this, root, geometry_bounds, memo);
    }
    BBox out;  // a still scene: each instance's box under its composed map, tighter than box of boxes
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
