// Image pixels and the PNG writer (stb_image_write, whose implementation
// lives in the system's libstb).
#include "raysift/render/image.h"

#include <stb_image_write.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "raysift/core/error.h"

namespace raysift {

namespace {

/// Linear [0,1] to an 8-bit display value with a 2.2 gamma (NaN reads as 0).
uint8_t encode(float linear) {
    float c = std::isnan(linear) ? 0.0f : std::clamp(linear, 0.0f, 1.0f);
    return static_cast<uint8_t>(std::lround(std::pow(c, 1.0f / 2.2f) * 255.0f));
}

}  // namespace

void Image::set(int x, int y, const Vec3& colour) {
    set_srgb(x, y, encode(colour.x), encode(colour.y), encode(colour.z));
}

void Image::set_srgb(int x, int y, uint8_t r, uint8_t g, uint8_t b) {
    if (x < 0 || y < 0 || x >= width || y >= height) return;  // drawing may run off the edge (text, bars)
    uint8_t* p = &rgb[(size_t(y) * size_t(width) + size_t(x)) * 3];
    p[0] = r;
    p[1] = g;
    p[2] = b;
}

void write_png(const std::string& path, const Image& image) {
    if (image.width <= 0 || image.height <= 0) throw InputError::at(path, "cannot write an empty image");
    errno = 0;
    if (!stbi_write_png(path.c_str(), image.width, image.height, 3, image.rgb.data(), image.width * 3)) {
        std::string why = errno ? std::strerror(errno) : "the PNG writer failed";
        throw InputError::at(path, "cannot write PNG: " + why);
    }
}

}  // namespace raysift
