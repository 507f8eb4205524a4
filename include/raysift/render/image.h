// Image: 8-bit RGB pixels, row-major from the top-left, and its PNG writer (stb).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "raysift/core/vec.h"

namespace raysift {

struct Image {
    int width = 0, height = 0;
    std::vector<uint8_t> rgb;  ///< 3 bytes per pixel

    Image() = default;
    Image(int w, int h) : width(w), height(h), rgb(size_t(w) * size_t(h) * 3, 0) {}
    /// Sets a pixel from linear [0,1] colour (clamped, gamma 2.2).
    void set(int x, int y, const Vec3& colour);
    void set_srgb(int x, int y, uint8_t r, uint8_t g, uint8_t b);
};

/// Writes a PNG; throws InputError naming the path when it cannot.
void write_png(const std::string& path, const Image& image);

}  // namespace raysift
