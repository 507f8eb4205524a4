// Images: 8-bit RGB pixels with their PNG writer (stb), linear float RGB
// with the OpenEXR writer and reader, and the tone mapping between them.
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

/// Linear radiance per pixel, row-major from the top-left.
struct FloatImage {
    int width = 0, height = 0;
    std::vector<Vec3> pixels;

    FloatImage() = default;
    FloatImage(int w, int h) : width(w), height(h), pixels(size_t(w) * size_t(h)) {}
    Vec3& at(int x, int y) { return pixels[size_t(y) * size_t(width) + size_t(x)]; }
    const Vec3& at(int x, int y) const { return pixels[size_t(y) * size_t(width) + size_t(x)]; }
};

/// Display pixels of linear radiance: scaled by 2^exposure, tone-mapped by
/// the ACES filmic curve (Narkowicz's fit, 2015) and encoded with the sRGB
/// transfer function (IEC 61966-2-1). NaN reads as 0.
Image tone_map(const FloatImage& image, float exposure = 0.0f);

/// Writes a PNG; throws InputError naming the path when it cannot.
void write_png(const std::string& path, const Image& image);
/// Writes linear RGB as a 32-bit float OpenEXR file; throws InputError naming the path when it cannot.
void write_exr(const std::string& path, const FloatImage& image);
/// Reads the R, G and B channels of an OpenEXR file; throws InputError naming the path when it cannot.
FloatImage read_exr(const std::string& path);
/// By the path's extension: .exr (linear) or .png (tone-mapped, sRGB);
/// any other extension throws InputError naming the path.
void write_image(const std::string& path, const FloatImage& image, float exposure = 0.0f);
/// Throws the InputError write_image would for the path's extension (before a long render).
void check_image_path(const std::string& path);

}  // namespace raysift
