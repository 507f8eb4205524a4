// The files of data/, embedded into the library by cmake/EmbedData.cmake so
// that the builtin scenes need no file at run time. Private to src/io.
#pragma once

#include <optional>
#include <string_view>
#include <utility>

namespace raysift::embedded {

/// {name relative to data/, bytes}, ending with {nullptr, {}} (generated).
extern const std::pair<const char*, std::string_view> kFiles[];

/// The bytes of data/NAME, or nothing when no such file was embedded.
std::optional<std::string_view> find_file(std::string_view name);

}  // namespace raysift::embedded
