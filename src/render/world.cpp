// Worlds: meshes with their materials (OBJ .mtl, mapped to the surfaces of
// render/world.h as docs/scenes.md tabulates), textures (stb_image, sRGB
// made linear, decoded in parallel), UVs and PLY vertex colours; builtin
// worlds and JSON scene files; several joined; the default light of the
// workloads for a world without any; lights and colours from the command
// line. The surfaces follow Whitted (1980) and Phong (1975); pbrt (Pharr,
// Jakob and Humphreys) for the radiometric units.
#include "raysift/render/world.h"

#include <stb_image.h>

#include <array>
#include <charconv>
#include <cmath>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <numbers>
#include <stdexcept>

#include "raysift/core/error.h"
#include "raysift/core/parallel.h"
#include "raysift/io/mesh.h"
#include "raysift/render/builtin_worlds.h"
#include "raysift/render/scene_file.h"
#include "raysift/render/workloads.h"

namespace raysift {

// ---------------------------------------------------------------- textures

namespace {

/// Bilinear lookup with repeat wrapping in a w x h grid of texels.
Vec3 bilinear(const std::vector<Vec3>& texels, int width, int height, float u, float v) {
    if (width <= 0 || height <= 0) return {1, 1, 1};
    const float x = (u - std::floor(u)) * float(width) - 0.5f;
    const float y = (1.0f - (v - std::floor(v))) * float(height) - 0.5f;
    const float fx = std::floor(x), fy = std::floor(y);
    const float wx = x - fx, wy = y - fy;
    auto texel = [&](int i, int j) {
        i = ((i % width) + width) % width;
        j = ((j % height) + height) % height;
        return texels[size_t(j) * size_t(width) + size_t(i)];
    };
    const int i = int(fx), j = int(fy);
    return lerp(lerp(texel(i, j), texel(i + 1, j), wx), lerp(texel(i, j + 1), texel(i + 1, j + 1), wx), wy);
}

/// The box filter from n to m <= n texels along one axis: output texel i
/// averages the input interval [i n / m, (i + 1) n / m), each input texel
/// weighted by the length of it inside. Calls add(out, in, weight).
template <class F>
void box_weights(int n, int m, F&& add) {
    const double scale = double(n) / double(m);
    for (int i = 0; i < m; ++i) {
        const double lo = i * scale, hi = (i + 1) * scale;
        for (int k = int(lo); k < n && k < hi; ++k) {
            const double w = std::min(hi, double(k + 1)) - std::max(lo, double(k));
            if (w > 0) add(i, k, float(w / scale));
        }
    }
}

/// The next coarser level: max(1, w / 2) x max(1, h / 2), box-filtered, separably.
Texture::Level coarser(const std::vector<Vec3>& texels, int w, int h) {
    Texture::Level out;
    out.width = std::max(1, w / 2);
    out.height = std::max(1, h / 2);
    std::vector<Vec3> rows(size_t(out.width) * size_t(h), Vec3{0, 0, 0});
    box_weights(w, out.width, [&](int i, int k, float weight) {
        for (int j = 0; j < h; ++j) {
            Vec3& o = rows[size_t(j) * size_t(out.width) + size_t(i)];
            o = o + texels[size_t(j) * size_t(w) + size_t(k)] * weight;
        }
    });
    out.texels.assign(size_t(out.width) * size_t(out.height), Vec3{0, 0, 0});
    box_weights(h, out.height, [&](int j, int k, float weight) {
        for (int i = 0; i < out.width; ++i) {
            Vec3& o = out.texels[size_t(j) * size_t(out.width) + size_t(i)];
            o = o + rows[size_t(k) * size_t(out.width) + size_t(i)] * weight;
        }
    });
    return out;
}

}  // namespace

Vec3 Texture::lookup(float u, float v) const { return bilinear(texels, width, height, u, v); }

Vec3 Texture::lookup(float u, float v, float lod) const {
    const float top = float(mips.size());
    const float level = std::isnan(lod) ? 0.0f : std::clamp(lod, 0.0f, top);
    const int lo = int(level);
    const float f = level - float(lo);
    auto at = [&](int k) {
        return k == 0 ? lookup(u, v) : bilinear(mips[size_t(k - 1)].texels, mips[size_t(k - 1)].width,
                                                mips[size_t(k - 1)].height, u, v);
    };
    const Vec3 a = at(lo);
    return f > 0 && lo < int(mips.size()) ? a + (at(lo + 1) - a) * f : a;
}

void Texture::build_mip_pyramid() {
    mips.clear();
    if (width <= 0 || height <= 0 || texels.size() != size_t(width) * size_t(height)) return;
    int w = width, h = height;
    const std::vector<Vec3>* below = &texels;
    while (w > 1 || h > 1) {
        mips.push_back(coarser(*below, w, h));
        w = mips.back().width, h = mips.back().height;
        below = &mips.back().texels;
    }
}

float ray_cone_lod(const Texture& texture, const std::array<std::array<float, 2>, 3>& uv, const Triangle& tri,
                   float width, float cos_theta) {
    const float du1 = uv[1][0] - uv[0][0], dv1 = uv[1][1] - uv[0][1];
    const float du2 = uv[2][0] - uv[0][0], dv2 = uv[2][1] - uv[0][1];
    const float texel_area = std::fabs(du1 * dv2 - du2 * dv1) * float(texture.width) * float(texture.height);
    const float world_area = length(tri.normal());
    if (!(texel_area > 0) || !(world_area > 0) || !(width > 0) || !(cos_theta > 0)) return 0.0f;
    return 0.5f * std::log2(texel_area / world_area) + std::log2(width / cos_theta);
}

Texture load_texture(const std::string& path) {
    static const std::array<float, 256> linear = [] {
        std::array<float, 256> table{};
        for (int i = 0; i < 256; ++i) table[size_t(i)] = srgb_to_linear(float(i) / 255.0f);
        return table;
    }();
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw InputError::at(path, "cannot open (no such image file)");
    int w = 0, h = 0, channels = 0;
    std::unique_ptr<unsigned char, void (*)(void*)> pixels(stbi_load(path.c_str(), &w, &h, &channels, 3),
                                                           &stbi_image_free);
    if (!pixels) throw InputError::at(path, std::string("not a readable image (") + stbi_failure_reason() + ")");
    Texture t;
    t.path = path;
    t.width = w;
    t.height = h;
    t.texels.resize(size_t(w) * size_t(h));
    const unsigned char* p = pixels.get();
    for (size_t i = 0; i < t.texels.size(); ++i, p += 3) t.texels[i] = {linear[p[0]], linear[p[1]], linear[p[2]]};
    return t;
}

// ---------------------------------------------------------------- World

std::vector<uint32_t> World::emitters() const {
    std::vector<uint32_t> out;
    for (uint32_t i = 0; i < uint32_t(scene.size()); ++i)
        if (material(i).emits()) out.push_back(i);
    return out;
}

bool World::has_normals(uint32_t prim) const {
    if (prim >= normals.size()) return false;
    for (const Vec3& n : normals[prim])
        if (!(dot(n, n) > 0)) return false;
    return true;
}

namespace {

/// A right-handed orthonormal frame of a triangle: its first edge, the
/// geometric normal, and their cross product; false when it is degenerate.
bool triangle_frame(const Triangle& t, Vec3& e, Vec3& n, Vec3& b) {
    const Vec3 edge = t.v1 - t.v0, cn = t.normal();
    const float le = length(edge), ln = length(cn);
    if (!(le > 0) || !(ln > 0)) return false;
    e = edge * (1.0f / le);
    n = cn * (1.0f / ln);
    b = cross(n, e);
    return true;
}

}  // namespace

Vec3 World::shading_normal(uint32_t prim, float u, float v, float time) const {
    const bool moving = scene.moving();
    const Triangle now = moving ? scene.triangle_at(prim, time) : scene.triangle(prim);
    const Vec3 cn = now.normal();
    const float len = length(cn);
    const Vec3 ng = len > 0 ? cn * (1.0f / len) : Vec3{0, 0, 1};
    if (!has_normals(prim)) return ng;
    const auto& c = normals[prim];
    Vec3 n = c[0] * (1.0f - u - v) + c[1] * u + c[2] * v;
    if (moving) {  // turn from the frame at time step 0 to the frame now
        const auto& idx = scene.indices[prim];
        const Triangle rest{scene.time_steps[0][idx[0]], scene.time_steps[0][idx[1]], scene.time_steps[0][idx[2]]};
        Vec3 e0, n0, b0, e1, n1, b1;
        if (triangle_frame(rest, e0, n0, b0) && triangle_frame(now, e1, n1, b1))
            n = e1 * dot(n, e0) + n1 * dot(n, n0) + b1 * dot(n, b0);
    }
    const float ln = length(n);
    return ln > 0 && std::isfinite(ln) ? n * (1.0f / ln) : ng;
}

int World::find_material(const std::string& name) const {
    for (size_t i = 0; i < materials.size(); ++i)
        if (materials[i].name == name) return int(i);
    return -1;
}

void World::assign_material(uint32_t m, uint32_t first) {
    if (material_of.empty()) material_of.assign(scene.size(), 0);
    std::fill(material_of.begin() + first, material_of.end(), m);
}

void World::append(const World& other) {
    const size_t triangles = scene.size(), vertices = scene.positions.size();
    const auto material_base = uint32_t(materials.size());
    const int texture_base = int(textures.size());
    scene.append(other.scene);
    for (Material m : other.materials) {
        if (m.diffuse_texture >= 0) m.diffuse_texture += texture_base;
        materials.push_back(m);
    }
    textures.insert(textures.end(), other.textures.begin(), other.textures.end());
    if (!material_of.empty() || !other.material_of.empty() || material_base != 0) {
        material_of.resize(triangles, 0);
        for (size_t i = 0; i < other.scene.size(); ++i)
            material_of.push_back(material_base + (other.material_of.empty() ? 0 : other.material_of[i]));
    }
    if (!uvs.empty() || !other.uvs.empty()) {
        uvs.resize(triangles);
        if (other.uvs.empty())
            uvs.resize(scene.size());
        else
            uvs.insert(uvs.end(), other.uvs.begin(), other.uvs.end());
    }
    if (!normals.empty() || !other.normals.empty()) {  // (0, 0, 0): no shading normals
        normals.resize(triangles, {});
        if (other.normals.empty())
            normals.resize(scene.size(), {});
        else
            normals.insert(normals.end(), other.normals.begin(), other.normals.end());
    }
    if (!vertex_colours.empty() || !other.vertex_colours.empty()) {
        vertex_colours.resize(vertices, Vec3{1, 1, 1});
        if (other.vertex_colours.empty())
            vertex_colours.resize(scene.positions.size(), Vec3{1, 1, 1});
        else
            vertex_colours.insert(vertex_colours.end(), other.vertex_colours.begin(), other.vertex_colours.end());
    }
    lights.insert(lights.end(), other.lights.begin(), other.lights.end());
}

void World::use_texture_filter(TextureFilter filter) {
    texture_filter = filter;
    if (filter == TextureFilter::cones)
        for (Texture& t : textures)
            if (t.mips.empty()) t.build_mip_pyramid();
}

void World::add_default_light_if_dark() {
    if (!lights.empty() || !emitters().empty()) return;
    Light light;
    light.position = default_light(scene, camera.view);
    const float r = 0.5f * length(scene.bounds().diagonal());
    light.intensity = Vec3{1, 1, 1} * (r > 0 ? r * r : 1.0f);
    lights.push_back(light);
}

World world_of(Scene scene) {
    World world;
    world.camera.view = default_view(scene);
    world.scene = std::move(scene);
    return world;
}

// ---------------------------------------------------------------- meshes

namespace {

/// docs/scenes.md, "The .mtl mapping": illum 3 is a mirror of reflectance
/// Ks; illum 4, 6 and 7 are glass transmitting Tf with index Ni (1.5 when
/// not given), reflecting by Fresnel; otherwise Ks and Ns are the glossy lobe.
Material material_of_mtl(const MeshMaterial& m) {
    Material out;
    out.name = m.name;
    out.diffuse = m.kd;
    out.emission = m.ke;
    if (m.illum == 3) {
        out.mirror = m.ks;
    } else if (m.illum == 4 || m.illum == 6 || m.illum == 7) {
        out.transmission = m.tf;
        out.ior = m.ni > 0 ? m.ni : 1.5f;
    } else {
        out.specular = m.ks;
        out.exponent = m.ns;
    }
    return out;
}

/// Decodes every distinct map_Kd file once, in parallel, and points the
/// materials at them. A missing or unreadable image names the image and
/// the .mtl line that names it.
void load_textures(const std::vector<MeshMaterial>& source, World& world, uint32_t first_material) {
    std::map<std::string, int> index_of;
    std::vector<const MeshMaterial*> first_use;
    for (size_t i = 0; i < source.size(); ++i) {
        if (source[i].map_kd.empty()) continue;
        auto [it, fresh] = index_of.try_emplace(source[i].map_kd, int(world.textures.size() + first_use.size()));
        if (fresh) first_use.push_back(&source[i]);
        world.materials[first_material + i].diffuse_texture = it->second;
    }
    const size_t base = world.textures.size();
    world.textures.resize(base + first_use.size());
    std::vector<std::exception_ptr> errors(first_use.size());
    parallel_for(first_use.size(), 1, [&](size_t lo, size_t hi) {
        for (size_t i = lo; i < hi; ++i) try {
                world.textures[base + i] = load_texture(first_use[i]->map_kd);
            } catch (...) {
                errors[i] = std::current_exception();
            }
    });
    for (size_t i = 0; i < errors.size(); ++i) {
        if (!errors[i]) continue;
        try {
            std::rethrow_exception(errors[i]);
        } catch (const InputError& e) {
            throw InputError(std::string(e.what()) + " (map_Kd of " + first_use[i]->file + ":" +
                             std::to_string(first_use[i]->map_kd_line) + ")");
        }
    }
}

/// A mesh file with its materials, textures, UVs and colours. Material 0 is
/// the default grey, for faces before any usemtl.
World mesh_world(const std::string& path) {
    MeshAttributes attributes;
    World world = world_of(load_mesh_file(path, attributes));
    if (!attributes.material_of.empty() && !attributes.materials.empty()) {
        for (const auto& m : attributes.materials) world.materials.push_back(material_of_mtl(m));
        world.material_of.reserve(attributes.material_of.size());
        for (int32_t m : attributes.material_of) world.material_of.push_back(uint32_t(m + 1));
        load_textures(attributes.materials, world, 1);
    }
    world.uvs = std::move(attributes.uvs);
    world.normals = std::move(attributes.normals);
    world.vertex_colours = std::move(attributes.vertex_colours);
    return world;
}

bool ends_with_json(const std::string& spec) {
    return spec.size() >= 5 && spec.compare(spec.size() - 5, 5, ".json") == 0;
}

/// Turns a world as rotate_scene turns its scene: geometry, views, shading normals, lights, camera.
void rotate_world(World& world, const std::string& suffix, const std::string& spec) {
    const SceneRotation r = rotate_scene(world.scene, suffix, spec);
    for (auto& corners : world.normals)
        for (Vec3& n : corners) n = r.direction(n);
    for (Light& light : world.lights) light.position = r.point(light.position), light.direction = r.direction(light.direction);
    View& view = world.camera.view;
    view.eye = r.point(view.eye), view.look_at = r.point(view.look_at), view.up = r.direction(view.up);
}

/// One spec's world, and whether its camera was chosen for it (a scene
/// file's, a builtin world's or a known view) rather than framed around it.
/// A trailing @rotate= turns whatever the rest of the spec gives.
World one_world(const std::string& spec, bool& framed) {
    if (const auto [base, suffix] = split_rotation_suffix(spec); !suffix.empty()) {
        World world = one_world(base, framed);
        rotate_world(world, suffix, spec);
        return world;
    }
    framed = true;
    if (ends_with_json(spec)) return load_scene_file(spec);
    if (auto builtin = builtin_world(spec)) return std::move(*builtin);
    World world = spec.rfind("builtin:", 0) == 0 ? world_of(load_scene(spec)) : mesh_world(spec);
    framed = world.scene.view.has_value();
    return world;
}

}  // namespace

World load_world(const std::vector<std::string>& specs) {
    if (specs.empty()) throw InputError("no scene given (a mesh file, builtin:NAME or a .json scene file)");
    bool framed = false, ignored = false;
    World world = one_world(specs.front(), framed);
    for (size_t i = 1; i < specs.size(); ++i) {
        World next = one_world(specs[i], ignored);
        try {
            world.append(next);
        } catch (const std::invalid_argument& e) {  // moving scenes of different step counts
            throw InputError(std::string("cannot join the scenes: ") + e.what());
        }
        world.scene.name += "+" + next.scene.name;
    }
    if (!framed) world.camera.view = default_view(world.scene);
    world.add_default_light_if_dark();
    return world;
}

World load_world(const std::string& spec) {
    return load_world(std::vector<std::string>{spec});
}

// ---------------------------------------------------------------- the command line

namespace {

std::vector<std::string> split(const std::string& text, char separator) {
    std::vector<std::string> parts;
    size_t start = 0;
    for (size_t at; (at = text.find(separator, start)) != std::string::npos; start = at + 1)
        parts.push_back(text.substr(start, at - start));
    parts.push_back(text.substr(start));
    return parts;
}

float number(const std::string& text, const std::string& flag, const std::string& what) {
    float v = 0;
    const char* end = text.data() + text.size();
    auto [ptr, ec] = std::from_chars(text.data(), end, v);
    if (text.empty() || ec != std::errc() || ptr != end || !std::isfinite(v))
        throw InputError(flag + ": bad number '" + text + "' in " + what);
    return v;
}

Vec3 triple(const std::string& text, const std::string& flag, const std::string& what) {
    auto parts = split(text, ',');
    if (parts.size() != 3) throw InputError(flag + ": " + what + " needs three numbers x,y,z, got '" + text + "'");
    return {number(parts[0], flag, what), number(parts[1], flag, what), number(parts[2], flag, what)};
}

Vec3 unit_direction(const std::string& text, const std::string& flag) {
    Vec3 d = triple(text, flag, "the direction");
    if (length(d) == 0) throw InputError(flag + ": the direction is zero");
    return normalize(d);
}

}  // namespace

Vec3 parse_colour(const std::string& text, const std::string& flag) {
    auto parts = split(text, ',');
    if (parts.size() != 1 && parts.size() != 3)
        throw InputError(flag + ": a colour is R,G,B or one number, got '" + text + "'");
    Vec3 c = parts.size() == 1 ? Vec3(number(parts[0], flag, "the colour")) : triple(text, flag, "the colour");
    if (c.x < 0 || c.y < 0 || c.z < 0) throw InputError(flag + ": a colour cannot be negative, got '" + text + "'");
    return c;
}

TextureFilter parse_texture_filter(const std::string& text, const std::string& flag) {
    if (text == "bilinear") return TextureFilter::bilinear;
    if (text == "cones") return TextureFilter::cones;
    throw InputError(flag + ": unknown texture filter '" + text + "' (bilinear or cones)");
}

Light parse_light(const std::string& text, const std::string& flag) {
    auto parts = split(text, ':');
    const std::string& kind = parts[0];
    auto expect = [&](size_t n, const char* form) {
        if (parts.size() != n) throw InputError(flag + ": expected " + form + ", got '" + text + "'");
    };
    Light light;
    if (kind == "point") {
        expect(3, "point:X,Y,Z:R,G,B");
        light.position = triple(parts[1], flag, "the position");
        light.intensity = parse_colour(parts[2], flag);
    } else if (kind == "spot") {
        expect(5, "spot:X,Y,Z:DX,DY,DZ:R,G,B:INNER,OUTER");
        light.kind = Light::Kind::spot;
        light.position = triple(parts[1], flag, "the position");
        light.direction = unit_direction(parts[2], flag);
        light.intensity = parse_colour(parts[3], flag);
        auto cone = split(parts[4], ',');
        if (cone.size() != 2) throw InputError(flag + ": the cone is INNER,OUTER in degrees, got '" + parts[4] + "'");
        const float inner = number(cone[0], flag, "the cone"), outer = number(cone[1], flag, "the cone");
        if (!(0 <= inner && inner <= outer && outer <= 180))
            throw InputError(flag + ": the cone needs 0 <= INNER <= OUTER <= 180 degrees, got '" + parts[4] + "'");
        light.cos_inner = std::cos(inner * std::numbers::pi_v<float> / 180);
        light.cos_outer = std::cos(outer * std::numbers::pi_v<float> / 180);
    } else if (kind == "directional") {
        expect(3, "directional:DX,DY,DZ:R,G,B");
        light.kind = Light::Kind::directional;
        light.direction = unit_direction(parts[1], flag);
        light.intensity = parse_colour(parts[2], flag);
    } else {
        throw InputError(flag + ": unknown light kind '" + kind + "' (point, spot or directional)");
    }
    return light;
}

}  // namespace raysift
