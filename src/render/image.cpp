// Image pixels, the PNG writer (stb_image_write, whose implementation lives
// in the system's libstb), the OpenEXR writer and reader (OpenEXR 3's
// scanline files), and the filmic tone mapping of renders.
#include "raysift/render/image.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <stb_image_write.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>

#include "raysift/core/error.h"

namespace raysift {

namespace {

/// Linear [0,1] to an 8-bit display value with a 2.2 gamma (NaN reads as 0).
uint8_t encode(float linear) {
    float c = std::isnan(linear) ? 0.0f : std::clamp(linear, 0.0f, 1.0f);
    return static_cast<uint8_t>(std::lround(std::pow(c, 1.0f / 2.2f) * 255.0f));
}

/// The ACES filmic curve as fitted by Narkowicz (2015): maps [0, inf) to [0, 1).
float filmic(float x) {
    x = std::max(0.0f, x);
    return std::clamp(x * (2.51f * x + 0.03f) / (x * (2.43f * x + 0.59f) + 0.14f), 0.0f, 1.0f);
}

uint8_t encode_srgb(float linear) {
    const float c = std::isnan(linear) ? 0.0f : std::clamp(linear, 0.0f, 1.0f);
    const float s = c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
    return static_cast<uint8_t>(std::lround(s * 255.0f));
}

/// The three float channels of `image` as an OpenEXR frame buffer.
Imf::FrameBuffer rgb_frame_buffer(const FloatImage& image) {
    Imf::FrameBuffer fb;
    char* base = const_cast<char*>(reinterpret_cast<const char*>(image.pixels.data()));
    const size_t xs = sizeof(Vec3), ys = sizeof(Vec3) * size_t(image.width);
    fb.insert("R", Imf::Slice(Imf::FLOAT, base, xs, ys));
    fb.insert("G", Imf::Slice(Imf::FLOAT, base + sizeof(float), xs, ys));
    fb.insert("B", Imf::Slice(Imf::FLOAT, base + 2 * sizeof(float), xs, ys));
    return fb;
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

Image tone_map(const FloatImage& image, float exposure) {
    Image out(image.width, image.height);
    const float scale = std::exp2(exposure);
    for (size_t i = 0; i < image.pixels.size(); ++i) {
        const Vec3 c = image.pixels[i] * scale;
        out.rgb[3 * i] = encode_srgb(filmic(c.x));
        out.rgb[3 * i + 1] = encode_srgb(filmic(c.y));
        out.rgb[3 * i + 2] = encode_srgb(filmic(c.z));
    }
    return out;
}

void write_png(const std::string& path, const Image& image) {
    if (image.width <= 0 || image.height <= 0) throw InputError::at(path, "cannot write an empty image");
    errno = 0;
    if (!stbi_write_png(path.c_str(), image.width, image.height, 3, image.rgb.data(), image.width * 3)) {
        std::string why = errno ? std::strerror(errno) : "the PNG writer failed";
        throw InputError::at(path, "cannot write PNG: " + why);
    }
}

void write_exr(const std::string& path, const FloatImage& image) {
    if (image.width <= 0 || image.height <= 0) throw InputError::at(path, "cannot write an empty image");
    try {
        Imf::Header header(image.width, image.height);
        for (const char* c : {"R", "G", "B"}) header.channels().insert(c, Imf::Channel(Imf::FLOAT));
        Imf::OutputFile file(path.c_str(), header);
        file.setFrameBuffer(rgb_frame_buffer(image));
        file.writePixels(image.height);
    } catch (const std::exception& e) {
        throw InputError::at(path, std::string("cannot write OpenEXR: ") + e.what());
    }
}

FloatImage read_exr(const std::string& path) {
    try {
        Imf::InputFile file(path.c_str());
        const Imath::Box2i window = file.header().dataWindow();
        FloatImage image(window.max.x - window.min.x + 1, window.max.y - window.min.y + 1);
        Imf::FrameBuffer fb;
        // The slices address pixel (x, y) of the data window at base + x * xs + y * ys.
        char* base = reinterpret_cast<char*>(image.pixels.data()) -
                     (ptrdiff_t(window.min.x) + ptrdiff_t(window.min.y) * image.width) * ptrdiff_t(sizeof(Vec3));
        const size_t xs = sizeof(Vec3), ys = sizeof(Vec3) * size_t(image.width);
        fb.insert("R", Imf::Slice(Imf::FLOAT, base, xs, ys));
        fb.insert("G", Imf::Slice(Imf::FLOAT, base + sizeof(float), xs, ys));
        fb.insert("B", Imf::Slice(Imf::FLOAT, base + 2 * sizeof(float), xs, ys));
        file.setFrameBuffer(fb);
        file.readPixels(window.min.y, window.max.y);
        return image;
    } catch (const std::exception& e) {
        throw InputError::at(path, std::string("cannot read OpenEXR: ") + e.what());
    }
}

namespace {

/// ".png" or ".exr" (lower-cased) for a path of either; InputError naming the path otherwise.
std::string image_extension(const std::string& path) {
    std::string ext = std::filesystem::path(path).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    if (ext != ".exr" && ext != ".png")
        throw InputError::at(path, "unknown image type '" + ext + "' (expected .png or .exr)");
    return ext;
}

}  // namespace

void check_image_path(const std::string& path) {
    image_extension(path);
}

void write_image(const std::string& path, const FloatImage& image, float exposure) {
    if (image_extension(path) == ".exr") return write_exr(path, image);
    write_png(path, tone_map(image, exposure));
}

}  // namespace raysift
