// Pixel reconstruction filters sampled by importance (pbrt-v4, sec. 5.4.3;
// Ernst et al., "Filter Importance Sampling", 2006): a film sample's offset
// from the pixel centre is drawn from the filter itself, so that every
// sample of a positive filter weighs 1 and the film is a plain average.
//   box       uniform over [-r, r]^2
//   tent      (r - |x|)(r - |y|), sampled exactly by inverting its CDF
//   gaussian  exp(-x^2 / 2s^2) - exp(-r^2 / 2s^2) per axis with s = r / 3,
//             sampled from a tabulated inverse CDF
#pragma once

#include <string>
#include <vector>

#include "raysift/render/sampler.h"

namespace raysift {

enum class FilterKind { box, tent, gaussian };
/// "box", "tent" or "gaussian"; throws std::invalid_argument.
FilterKind parse_filter(const std::string& s);
const char* to_string(FilterKind kind);

class Filter {
public:
    /// radius in pixels, > 0 (std::invalid_argument otherwise).
    Filter(FilterKind kind, float radius);

    /// The filter normalised to integrate to 1 over its support.
    float evaluate(float x, float y) const;
    /// An offset from the pixel centre distributed as evaluate(), from u in [0, 1)^2.
    Sample2 sample(Sample2 u) const;

    FilterKind kind() const { return kind_; }
    float radius() const { return radius_; }

private:
    float profile(float x) const;  ///< the unnormalised 1D profile
    float sample_axis(float u) const;

    FilterKind kind_;
    float radius_;
    float norm_1d_;             ///< integral of profile over [-r, r]
    std::vector<float> cdf_;    ///< gaussian: the tabulated CDF over [-r, r]
};

}  // namespace raysift
