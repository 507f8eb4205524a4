// .rays and .hits files, exactly as shared/spec/ray-files.md (version 1):
// little-endian, a 16-byte header (magic, version, count) then packed
// 32-byte Ray or 16-byte Hit records. Bad files throw InputError.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "raysift/core/ray.h"

namespace raysift {

std::vector<Ray> read_rays(const std::string& path);
void write_rays(const std::string& path, std::span<const Ray> rays);
std::vector<Hit> read_hits(const std::string& path);
void write_hits(const std::string& path, std::span<const Hit> hits);

}  // namespace raysift
