// Ray cones for texture level of detail (Akenine-Moller et al., "Texture
// Level of Detail Strategies for Real-Time Ray Tracing", Ray Tracing Gems,
// 2019, ch. 20): the mip-map pyramid's box-filtered levels, the trilinear
// lookup, the level of detail's growth with distance and grazing angle, and
// renders with and without cones.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "raysift/accel/accel.h"
#include "raysift/core/error.h"
#include "raysift/render/integrator.h"
#include "raysift/render/world.h"

namespace raysift {
namespace {

Texture random_texture(int w, int h, uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0, 1);
    Texture t;
    t.width = w, t.height = h;
    for (int i = 0; i < w * h; ++i) t.texels.push_back({u(rng), u(rng), u(rng)});
    t.build_mip_pyramid();
    return t;
}

Vec3 mean(const std::vector<Vec3>& texels) {
    Vec3 s{0, 0, 0};
    for (const Vec3& t : texels) s = s + t;
    return s * (1.0f / float(texels.size()));
}

void expect_near(const Vec3& a, const Vec3& b, float tol) {
    EXPECT_NEAR(a.x, b.x, tol);
    EXPECT_NEAR(a.y, b.y, tol);
    EXPECT_NEAR(a.z, b.z, tol);
}

TEST(RayCones, PyramidsAreBuiltOnlyWhenConesFilterTheTextures) {
    World w;
    Texture t;
    t.width = t.height = 4;
    t.texels.assign(16, Vec3{0.5f, 0.5f, 0.5f});
    w.textures.push_back(t);
    w.use_texture_filter(TextureFilter::bilinear);
    EXPECT_TRUE(w.textures[0].mips.empty());
    w.use_texture_filter(TextureFilter::cones);
    ASSERT_EQ(w.textures[0].mips.size(), 2u);  // 2 x 2, 1 x 1
    EXPECT_EQ(w.texture_filter, TextureFilter::cones);
}

TEST(RayCones, MipLevelsAreBoxFilteredAverages) {
    const Texture t = random_texture(8, 4, 1);
    ASSERT_EQ(t.mips.size(), 3u);  // 4 x 2, 2 x 1, 1 x 1
    EXPECT_EQ(t.mips[0].width, 4);
    EXPECT_EQ(t.mips[0].height, 2);
    EXPECT_EQ(t.mips[2].width, 1);
    EXPECT_EQ(t.mips[2].height, 1);
    for (int j = 0; j < 2; ++j)
        for (int i = 0; i < 4; ++i) {
            auto at = [&](int x, int y) { return t.texels[size_t(y * 8 + x)]; };
            const Vec3 block =
                (at(2 * i, 2 * j) + at(2 * i + 1, 2 * j) + at(2 * i, 2 * j + 1) + at(2 * i + 1, 2 * j + 1)) * 0.25f;
            expect_near(t.mips[0].texels[size_t(j * 4 + i)], block, 1e-6f);
        }
    expect_near(t.mips[2].texels[0], mean(t.texels), 1e-5f);
    // Odd sizes: every level keeps the mean (texels straddling a border are shared by area).
    const Texture odd = random_texture(7, 5, 2);
    ASSERT_FALSE(odd.mips.empty());
    for (const Texture::Level& level : odd.mips) expect_near(mean(level.texels), mean(odd.texels), 1e-5f);
    EXPECT_EQ(odd.mips.back().texels.size(), 1u);
}

TEST(RayCones, TrilinearLookupBlendsTheLevels) {
    const Texture t = random_texture(16, 16, 3);
    for (float u : {0.1f, 0.37f, 0.9f}) {
        const float v = 1.0f - u * 0.5f;
        expect_near(t.lookup(u, v, 0.0f), t.lookup(u, v), 0.0f);
        expect_near(t.lookup(u, v, -3.0f), t.lookup(u, v), 0.0f);   // clamped to level 0
        expect_near(t.lookup(u, v, 40.0f), mean(t.texels), 1e-5f);  // clamped to the 1 x 1 level
        expect_near(t.lookup(u, v, 1.5f), (t.lookup(u, v, 1.0f) + t.lookup(u, v, 2.0f)) * 0.5f, 1e-5f);
    }
    Texture flat;  // no pyramid: level 0 at any lod
    flat.width = flat.height = 2;
    flat.texels = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 1}};
    expect_near(flat.lookup(0.3f, 0.6f, 5.0f), flat.lookup(0.3f, 0.6f), 0.0f);
}

TEST(RayCones, LevelOfDetailGrowsWithDistanceAndGrazingAngle) {
    Texture t;
    t.width = t.height = 256;
    const Triangle tri{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    const std::array<std::array<float, 2>, 3> uv{{{0, 0}, {1, 0}, {0, 1}}};
    // One texel is 1/256 across: a cone 1/256 wide seen head-on is level 0, each doubling one level more.
    EXPECT_NEAR(ray_cone_lod(t, uv, tri, 1.0f / 256, 1.0f), 0.0f, 1e-4f);
    // The width grows with distance: each factor of 4 is two levels coarser.
    const float lod1 = ray_cone_lod(t, uv, tri, 0.001f, 1.0f), lod4 = ray_cone_lod(t, uv, tri, 0.004f, 1.0f),
                lod16 = ray_cone_lod(t, uv, tri, 0.016f, 1.0f);
    EXPECT_NEAR(lod4 - lod1, 2.0f, 1e-4f);
    EXPECT_NEAR(lod16 - lod4, 2.0f, 1e-4f);
    float last = -100;
    for (float cos_theta : {1.0f, 0.5f, 0.1f, 0.01f}) {  // and with the grazing angle
        const float lod = ray_cone_lod(t, uv, tri, 0.004f, cos_theta);
        EXPECT_GT(lod, last);
        last = lod;
    }
    EXPECT_NEAR(ray_cone_lod(t, uv, tri, 0.004f, 0.5f) - ray_cone_lod(t, uv, tri, 0.004f, 1.0f), 1.0f, 1e-4f);
    // Texture coordinates repeated 4 times over the triangle: 2 levels coarser.
    const std::array<std::array<float, 2>, 3> tiled{{{0, 0}, {4, 0}, {0, 4}}};
    EXPECT_NEAR(ray_cone_lod(t, tiled, tri, 0.004f, 1.0f) - ray_cone_lod(t, uv, tri, 0.004f, 1.0f), 2.0f, 1e-4f);
    EXPECT_EQ(ray_cone_lod(t, uv, Triangle{{0, 0, 0}, {1, 1, 1}, {2, 2, 2}}, 0.004f, 1.0f), 0.0f);  // degenerate
}

/// A textured floor seen at a grazing angle under a directional light.
World textured_floor(const Texture& texture) {
    World world;
    const float s = 50;
    world.scene.add_triangle({-s, 0, -s}, {s, 0, -s}, {s, 0, s});
    world.scene.add_triangle({-s, 0, -s}, {s, 0, s}, {-s, 0, s});
    world.uvs = {{{{0, 0}, {100, 0}, {100, 100}}}, {{{0, 0}, {100, 100}, {0, 100}}}};
    world.textures = {texture};
    Material m;
    m.diffuse = {1, 1, 1};
    m.diffuse_texture = 0;
    world.materials = {m};
    Light sun;
    sun.kind = Light::Kind::directional;
    sun.direction = normalize(Vec3{0.2f, -1, 0.3f});
    sun.intensity = {2, 2, 2};
    world.lights = {sun};
    world.camera.view = View{{0, 1, -s}, {0, 0.6f, 0}, {0, 1, 0}, 40};
    world.camera.width = 48;
    world.camera.height = 32;
    return world;
}

FloatImage render(const World& world, TextureFilter filter) {
    World w = world;
    w.use_texture_filter(filter);
    const auto accel = build_accel("bvh8", w.scene);
    IntegratorOptions o;
    o.spp = 2;
    o.max_depth = 1;
    return render_world(w, *accel, o).image;
}

TEST(RayCones, ConstantTextureRendersTheSameWithAndWithoutCones) {
    Texture grey;
    grey.width = grey.height = 64;
    grey.texels.assign(64 * 64, Vec3{0.5f, 0.25f, 0.125f});
    grey.build_mip_pyramid();
    const World world = textured_floor(grey);
    const FloatImage a = render(world, TextureFilter::bilinear), b = render(world, TextureFilter::cones);
    ASSERT_EQ(a.pixels.size(), b.pixels.size());
    for (size_t i = 0; i < a.pixels.size(); ++i) expect_near(a.pixels[i], b.pixels[i], 1e-6f * (1 + a.pixels[i].x));
}

TEST(RayCones, ConesBlurTheDistanceOfACheckerboard) {
    // One-texel checks: far away, bilinear lookups alias, cones return the mean.
    Texture checks;
    checks.width = checks.height = 64;
    for (int j = 0; j < 64; ++j)
        for (int i = 0; i < 64; ++i) checks.texels.push_back((i + j) % 2 ? Vec3{1, 1, 1} : Vec3{0, 0, 0});
    checks.build_mip_pyramid();
    const World world = textured_floor(checks);
    const FloatImage a = render(world, TextureFilter::bilinear), b = render(world, TextureFilter::cones);
    // The far rows (the top of the floor, under the horizon): neighbours differ much less with cones.
    auto contrast = [](const FloatImage& im, int y) {
        float c = 0;
        for (int x = 1; x < im.width; ++x) c += std::fabs(im.at(x, y).x - im.at(x - 1, y).x);
        return c;
    };
    float ca = 0, cb = 0;
    for (int y = 17; y < 22; ++y) ca += contrast(a, y), cb += contrast(b, y);
    EXPECT_GT(ca, 0.0f);
    EXPECT_LT(cb, 0.5f * ca);
}

TEST(RayCones, TextureFilterNames) {
    EXPECT_EQ(parse_texture_filter("bilinear"), TextureFilter::bilinear);
    EXPECT_EQ(parse_texture_filter("cones"), TextureFilter::cones);
    EXPECT_THROW(parse_texture_filter("trilinear"), InputError);
}

}  // namespace
}  // namespace raysift
