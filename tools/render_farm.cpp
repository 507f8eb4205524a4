// The figures of a render's frames and the whole-file frame writer (render_farm.h).
#include "render_farm.h"

#include <filesystem>
#include <system_error>

#include "raysift/core/error.h"

namespace raysift::cli {

void FrameFigures::add(const IntegratorResult& r) {
    for (size_t k = 0; k < kRayKinds; ++k) {
        kinds[k].rays += r.kinds[k].rays;
        kinds[k].trace_seconds += r.kinds[k].trace_seconds;
    }
    dropped += r.dropped;
}

std::string partial_path(const std::string& path) {
    const std::filesystem::path target(path);
    std::string name = ".";  // hidden: .frame-0001.partial.png
    name += target.stem().string();
    name += ".partial";
    name += target.extension().string();
    return (target.parent_path() / name).string();
}

void write_frame(const std::string& path, const FloatImage& image, float exposure) {
    const std::string partial = partial_path(path);
    write_image(partial, image, exposure);
    std::error_code ec;
    std::filesystem::rename(partial, path, ec);
    if (ec) throw InputError::at(path, "cannot move the finished image into place: " + ec.message());
}

}  // namespace raysift::cli
