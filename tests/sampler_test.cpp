// Samplers, pixel filters and the thin-lens camera: stratified samples put
// one sample in each stratum, Sobol points form (0,m,2)-nets and have a
// lower discrepancy than independent ones, every sampler is a pure function
// of (seed, pixel, index, dimension), filters integrate to 1 and their
// samples are distributed as the filters, and thin-lens rays through one
// film point meet on the plane in focus.
#include "raysift/render/sampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <vector>

#include "raysift/render/camera.h"
#include "raysift/render/filter.h"

using namespace raysift;

namespace {

/// The L2 star discrepancy of points in [0,1)^2 (Warnock's formula).
double l2_star_discrepancy(const std::vector<Sample2>& p) {
    const double n = double(p.size());
    double a = 0, b = 0;
    for (const auto& q : p) a += (1 - double(q.x) * q.x) * (1 - double(q.y) * q.y);
    for (const auto& q : p)
        for (const auto& r : p) b += (1 - std::max(q.x, r.x)) * (1 - std::max(q.y, r.y));
    return std::sqrt(1.0 / 9.0 - a / (2 * n) + b / (n * n));
}

std::vector<Sample2> pixel_points(const Sampler& s, uint64_t pixel, uint32_t n, uint32_t dim) {
    std::vector<Sample2> out;
    for (uint32_t i = 0; i < n; ++i) out.push_back(s.get_2d(pixel, i, dim));
    return out;
}

}  // namespace

TEST(Sampler, ParsesItsNames) {
    for (auto k : {SamplerKind::independent, SamplerKind::stratified, SamplerKind::sobol})
        EXPECT_EQ(parse_sampler(to_string(k)), k);
    EXPECT_THROW(parse_sampler("halton2"), std::invalid_argument);
}

TEST(Sampler, IsAPureFunctionOfItsKey) {
    for (auto k : {SamplerKind::independent, SamplerKind::stratified, SamplerKind::sobol}) {
        Sampler a(k, 7, 16), b(k, 7, 16), c(k, 8, 16);
        int differ = 0;
        for (uint32_t i = 0; i < 16; ++i) {
            EXPECT_EQ(a.get_1d(123, i, 5), b.get_1d(123, i, 5));
            EXPECT_EQ(a.get_2d(123, i, 2).x, b.get_2d(123, i, 2).x);
            differ += a.get_1d(123, i, 5) != c.get_1d(123, i, 5);
        }
        EXPECT_GT(differ, 8) << to_string(k) << ": another seed must give other samples";
    }
}

TEST(Sampler, ValuesLieInTheUnitInterval) {
    for (auto k : {SamplerKind::independent, SamplerKind::stratified, SamplerKind::sobol}) {
        Sampler s(k, 3, 64);
        for (uint64_t px = 0; px < 50; ++px)
            for (uint32_t i = 0; i < 64; ++i)
                for (uint32_t d = 0; d < 12; ++d) {
                    const float v = s.get_1d(px, i, d);
                    const Sample2 p = s.get_2d(px, i, d);
                    ASSERT_TRUE(v >= 0.0f && v < 1.0f) << to_string(k);
                    ASSERT_TRUE(p.x >= 0.0f && p.x < 1.0f && p.y >= 0.0f && p.y < 1.0f) << to_string(k);
                }
    }
}

TEST(Sampler, StratifiedPutsOneSampleInEachStratum) {
    for (int spp : {16, 12, 7}) {
        Sampler s(SamplerKind::stratified, 5, spp);
        for (uint64_t px = 0; px < 20; ++px)
            for (uint32_t dim = 0; dim < 6; ++dim) {
                std::set<int> strata1, strata2;
                int nx = int(std::sqrt(double(spp)));
                while (spp % nx) --nx;
                const int ny = spp / nx;
                for (uint32_t i = 0; i < uint32_t(spp); ++i) {
                    strata1.insert(int(s.get_1d(px, i, dim) * float(spp)));
                    const Sample2 p = s.get_2d(px, i, dim);
                    strata2.insert(int(p.y * float(ny)) * nx + int(p.x * float(nx)));
                }
                EXPECT_EQ(strata1.size(), size_t(spp)) << "1D, spp " << spp;
                EXPECT_EQ(strata2.size(), size_t(spp)) << "2D, spp " << spp;
            }
    }
}

TEST(Sampler, SobolPointsOfAPixelFormNets) {
    // 64 scrambled Sobol points in 2D: every elementary interval of area 1/64
    // (2^a by 2^(6-a) cells) holds exactly one point.
    Sampler s(SamplerKind::sobol, 9, 64);
    for (uint64_t px : {0ull, 17ull, 999ull})
        for (uint32_t dim : {0u, 2u, 6u, 9u}) {
            const auto pts = pixel_points(s, px, 64, dim);
            for (int a = 0; a <= 6; ++a) {
                const int cx = 1 << a, cy = 1 << (6 - a);
                std::set<int> cells;
                for (const auto& p : pts) cells.insert(int(p.y * float(cy)) * cx + int(p.x * float(cx)));
                EXPECT_EQ(cells.size(), 64u) << "pixel " << px << " dim " << dim << " cells " << cx << "x" << cy;
            }
            std::set<int> strata;  // and the 1D values are stratified too
            for (uint32_t i = 0; i < 64; ++i) strata.insert(int(s.get_1d(px, i, dim) * 64.0f));
            EXPECT_EQ(strata.size(), 64u);
        }
}

TEST(Sampler, SobolPixelsAndDimensionsAreDecorrelated) {
    Sampler s(SamplerKind::sobol, 1, 16);
    int same = 0;
    for (uint32_t i = 0; i < 16; ++i) {
        same += s.get_1d(4, i, 3) == s.get_1d(5, i, 3);
        same += s.get_1d(4, i, 3) == s.get_1d(4, i, 4);
    }
    EXPECT_LT(same, 3);
}

TEST(Sampler, LowDiscrepancyBeatsStratifiedBeatsIndependent) {
    constexpr uint32_t kN = 64;
    double d[3] = {0, 0, 0};
    const SamplerKind kinds[3] = {SamplerKind::independent, SamplerKind::stratified, SamplerKind::sobol};
    for (int k = 0; k < 3; ++k) {
        Sampler s(kinds[k], 11, int(kN));
        for (uint64_t px = 0; px < 40; ++px) d[k] += l2_star_discrepancy(pixel_points(s, px, kN, 6));
    }
    EXPECT_LT(d[1], 0.7 * d[0]) << "stratified vs independent";
    EXPECT_LT(d[2], d[1]) << "sobol vs stratified";
}

TEST(Sampler, SobolFirstDimensionsAreTheSequence) {
    // Dimension 0 is the van der Corput sequence, dimension 1 Sobol's second
    // (its points 0..3: 0, 1/2, 3/4, 1/4).
    EXPECT_EQ(sobol_dim0(1), 1u << 31);
    EXPECT_EQ(sobol_dim0(2), 1u << 30);
    EXPECT_EQ(sobol_dim0(3), 3u << 30);
    EXPECT_EQ(sobol_dim1(1), 1u << 31);
    EXPECT_EQ(sobol_dim1(2), 3u << 30);
    EXPECT_EQ(sobol_dim1(3), 1u << 30);
}

TEST(Sampler, PermutationIsABijection) {
    for (uint32_t n : {1u, 2u, 7u, 16u, 100u}) {
        std::set<uint32_t> seen;
        for (uint32_t i = 0; i < n; ++i) seen.insert(permute_index(i, n, 0xabcdu));
        EXPECT_EQ(seen.size(), size_t(n));
        EXPECT_LT(*seen.rbegin(), n);
    }
}

// ---- filters -----------------------------------------------------------------

TEST(Filter, IntegratesToOne) {
    for (auto k : {FilterKind::box, FilterKind::tent, FilterKind::gaussian})
        for (float r : {0.5f, 1.0f, 1.5f}) {
            Filter f(k, r);
            constexpr int kSteps = 400;
            const double h = 2.0 * r / kSteps;
            double sum = 0;
            for (int i = 0; i < kSteps; ++i)
                for (int j = 0; j < kSteps; ++j)
                    sum += f.evaluate(float(-r + (i + 0.5) * h), float(-r + (j + 0.5) * h)) * h * h;
            EXPECT_NEAR(sum, 1.0, 2e-3) << to_string(k) << " radius " << r;
            EXPECT_EQ(f.evaluate(r * 1.01f, 0), 0.0f);
        }
    EXPECT_THROW(Filter(FilterKind::box, 0), std::invalid_argument);
    EXPECT_THROW(parse_filter("mitchell"), std::invalid_argument);
}

TEST(Filter, SamplesAreDistributedAsTheFilter) {
    // A histogram of 8x8 cells over the support against the filter's integral over each cell.
    constexpr int kCells = 8, kSamples = 1 << 16;
    for (auto k : {FilterKind::box, FilterKind::tent, FilterKind::gaussian}) {
        const float r = 1.5f;
        Filter f(k, r);
        Sampler s(SamplerKind::sobol, 2, kSamples);
        std::vector<double> hist(kCells * kCells, 0.0);
        for (uint32_t i = 0; i < kSamples; ++i) {
            const Sample2 o = f.sample(s.get_2d(0, i, 0));
            ASSERT_LE(std::fabs(o.x), r);
            ASSERT_LE(std::fabs(o.y), r);
            const int cx = std::min(kCells - 1, int((o.x + r) / (2 * r) * kCells));
            const int cy = std::min(kCells - 1, int((o.y + r) / (2 * r) * kCells));
            hist[size_t(cy * kCells + cx)] += 1.0 / kSamples;
        }
        const double cell = 2.0 * r / kCells, h = cell / 20;
        for (int cy = 0; cy < kCells; ++cy)
            for (int cx = 0; cx < kCells; ++cx) {
                double expected = 0;
                for (int i = 0; i < 20; ++i)
                    for (int j = 0; j < 20; ++j)
                        expected += f.evaluate(float(-r + cx * cell + (i + 0.5) * h),
                                               float(-r + cy * cell + (j + 0.5) * h)) * h * h;
                EXPECT_NEAR(hist[size_t(cy * kCells + cx)], expected, 2e-3 + 0.03 * expected)
                    << to_string(k) << " cell " << cx << "," << cy;
            }
    }
}

// ---- the thin-lens camera ----------------------------------------------------

Camera lens_camera(float aperture, float focus) {
    Camera c;
    c.view = View{{1, 2, 10}, {0, 0, 0}, {0, 1, 0}, 50};
    c.width = 64;
    c.height = 48;
    c.aperture = aperture;
    c.focus_distance = focus;
    c.shutter_open = 0.25f;
    c.shutter_close = 0.75f;
    return c;
}

TEST(LensCamera, PinholeRaysAreThePrimaryRays) {
    const Camera c = lens_camera(0, 0);
    const LensCamera lens(c);
    const auto primary = primary_rays(c);
    for (int y = 0; y < c.height; y += 7)
        for (int x = 0; x < c.width; x += 5) {
            const Ray r = lens.ray(float(x) + 0.5f, float(y) + 0.5f, 0.3f, 0.8f);
            const Ray& p = primary[size_t(y) * size_t(c.width) + size_t(x)];
            EXPECT_EQ(r.org, p.org);
            EXPECT_NEAR(length(r.dir - p.dir), 0.0f, 1e-6f);
        }
}

TEST(LensCamera, RaysOfAFilmPointMeetOnThePlaneInFocus) {
    for (float focus : {0.0f, 4.0f, 25.0f}) {
        const Camera c = lens_camera(0.8f, focus);
        const LensCamera lens(c);
        const Vec3 forward = normalize(c.view.look_at - c.view.eye);
        const float d = focus > 0 ? focus : length(c.view.look_at - c.view.eye);
        EXPECT_NEAR(lens.focus_distance(), d, 1e-4f * d);
        for (auto [fx, fy] : {std::pair{10.3f, 7.7f}, std::pair{50.0f, 40.0f}}) {
            Vec3 first;
            float spread = 0, aperture_seen = 0;
            Sampler s(SamplerKind::sobol, 1, 16);
            for (uint32_t i = 0; i < 16; ++i) {
                const Sample2 u = s.get_2d(0, i, 2);
                const Ray r = lens.ray(fx, fy, u.x, u.y);
                EXPECT_NEAR(length(r.dir), 1.0f, 1e-5f);
                aperture_seen = std::max(aperture_seen, length(r.org - c.view.eye));
                const float t = (d - dot(r.org - c.view.eye, forward)) / dot(r.dir, forward);
                const Vec3 p = r.at(t);
                if (i == 0) first = p;
                spread = std::max(spread, length(p - first));
            }
            EXPECT_LT(spread, 1e-4f * d) << "focus " << focus;
            EXPECT_GT(aperture_seen, 0.25f) << "the lens points cover the aperture";
            EXPECT_LE(aperture_seen, 0.4f + 1e-5f);
        }
    }
}

TEST(LensCamera, TimesLieInTheShutterAndBadLensesAreRefused) {
    const LensCamera lens(lens_camera(0, 0));
    EXPECT_EQ(lens.time(0.0f), 0.25f);
    EXPECT_NEAR(lens.time(0.5f), 0.5f, 1e-6f);
    EXPECT_LE(lens.time(0.99999f), 0.75f);
    Camera bad = lens_camera(-1, 0);
    EXPECT_THROW(LensCamera{bad}, std::invalid_argument);
    bad = lens_camera(0, 0);
    bad.shutter_open = 0.8f;
    EXPECT_THROW(LensCamera{bad}, std::invalid_argument);
}

TEST(LensCamera, ConcentricMappingStaysOnTheDisk) {
    float reach = 0;
    for (int i = 0; i < 32; ++i)
        for (int j = 0; j < 32; ++j) {
            auto [x, y] = concentric_disk((i + 0.5f) / 32, (j + 0.5f) / 32);
            const float r = std::sqrt(x * x + y * y);
            EXPECT_LE(r, 1.0f + 1e-6f);
            reach = std::max(reach, r);
        }
    EXPECT_GT(reach, 0.95f);
}
