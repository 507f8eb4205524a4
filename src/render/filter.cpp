// Box, tent and Gaussian pixel filters, sampled by importance
// (pbrt-v4 sec. 5.4.3; Ernst et al. 2006). All three are separable.
#include "raysift/render/filter.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace raysift {

namespace {

constexpr int kTableSize = 1024;

}  // namespace

FilterKind parse_filter(const std::string& s) {
    if (s == "box") return FilterKind::box;
    if (s == "tent") return FilterKind::tent;
    if (s == "gaussian") return FilterKind::gaussian;
    throw std::invalid_argument("unknown filter '" + s + "' (expected box, tent or gaussian)");
}

const char* to_string(FilterKind kind) {
    switch (kind) {
        case FilterKind::box: return "box";
        case FilterKind::tent: return "tent";
        case FilterKind::gaussian: return "gaussian";
    }
    return "?";
}

Filter::Filter(FilterKind kind, float radius) : kind_(kind), radius_(radius) {
    if (!(radius > 0.0f) || !std::isfinite(radius))
        throw std::invalid_argument("filter radius must be a positive number of pixels");
    switch (kind) {
        case FilterKind::box: norm_1d_ = 2.0f * radius; break;
        case FilterKind::tent: norm_1d_ = radius * radius; break;
        case FilterKind::gaussian: {
            // The CDF of the profile by the trapezoid rule on kTableSize cells.
            cdf_.resize(kTableSize + 1);
            cdf_[0] = 0.0f;
            const float dx = 2.0f * radius / kTableSize;
            double sum = 0;
            for (int i = 0; i < kTableSize; ++i) {
                const float x0 = -radius + dx * float(i);
                sum += 0.5 * double(profile(x0) + profile(x0 + dx)) * dx;
                cdf_[size_t(i) + 1] = float(sum);
            }
            norm_1d_ = float(sum);
            for (float& c : cdf_) c /= norm_1d_;
            break;
        }
    }
}

float Filter::profile(float x) const {
    const float a = std::fabs(x);
    if (a > radius_) return 0.0f;
    switch (kind_) {
        case FilterKind::box: return 1.0f;
        case FilterKind::tent: return radius_ - a;
        case FilterKind::gaussian: {
            const float s = radius_ / 3.0f;
            return std::max(0.0f, std::exp(-x * x / (2 * s * s)) - std::exp(-radius_ * radius_ / (2 * s * s)));
        }
    }
    return 0.0f;
}

float Filter::evaluate(float x, float y) const {
    return profile(x) * profile(y) / (norm_1d_ * norm_1d_);
}

float Filter::sample_axis(float u) const {
    switch (kind_) {
        case FilterKind::box: return (2.0f * u - 1.0f) * radius_;
        case FilterKind::tent:  // the two halves of the triangle, each inverted in closed form
            if (u < 0.5f) return radius_ * (std::sqrt(2.0f * u) - 1.0f);
            return radius_ * (1.0f - std::sqrt(2.0f - 2.0f * u));
        case FilterKind::gaussian: {
            // Within the cell of the tabulated CDF, the profile is taken as linear
            // (the trapezoid rule): invert the cell's CDF linearly.
            const auto it = std::upper_bound(cdf_.begin(), cdf_.end(), u);
            const size_t i = size_t(std::clamp<std::ptrdiff_t>(it - cdf_.begin() - 1, 0, kTableSize - 1));
            const float span = cdf_[i + 1] - cdf_[i];
            const float f = span > 0 ? (u - cdf_[i]) / span : 0.5f;
            return -radius_ + (float(i) + f) * (2.0f * radius_ / kTableSize);
        }
    }
    return 0.0f;
}

Sample2 Filter::sample(Sample2 u) const {
    return {sample_axis(u.x), sample_axis(u.y)};
}

}  // namespace raysift
