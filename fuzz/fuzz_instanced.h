// What the instanced scene fuzz targets share: the loaders read files (a
// glTF's buffers and a pbrt file's includes are found beside it), so each
// input is written to a file of the process's own scratch folder and loaded
// through load_instanced_scene, which validates the instance graph.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_support.h"
#include "raysift/io/instanced.h"

namespace raysift::fuzz {

/// Writes the input to <scratch>/name (the scratch folder made once per process) and returns its path.
inline std::string write_input(const uint8_t* data, size_t size, const std::string& name) {
    static const std::string folder = [] {
        char pattern[] = "/tmp/raysift-fuzz-XXXXXX";
        if (!mkdtemp(pattern)) fail("cannot make a scratch folder", pattern);
        return std::string(pattern);
    }();
    const std::string path = folder + "/" + name;
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f || std::fwrite(data, 1, size, f) != size || std::fclose(f) != 0) fail("cannot write the input", path);
    return path;
}

/// A loaded instanced scene: its graph validated by the loader, and every
/// geometry's indices in range and vertices finite.
inline void check_instanced_scene(const InstancedScene& scene) {
    for (const Scene& g : scene.geometries) {
        for (const auto& triangle : g.indices)
            for (uint32_t index : triangle)
                if (index >= g.positions.size()) fail("a vertex index out of range", std::to_string(index));
        for (const Vec3& p : g.positions)
            if (!is_finite(p)) fail("a non-finite vertex", "");
    }
}

/// The fuzz target's body for a file format named by `name`'s extension.
inline int load_instanced_input(const uint8_t* data, size_t size, const std::string& name) {
    const std::string path = write_input(data, size, name);
    expect_result_or_input_error(path, [&] { check_instanced_scene(load_instanced_scene(path)); });
    return 0;
}

}  // namespace raysift::fuzz
