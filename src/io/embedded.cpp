// Lookup in the table of embedded data/ files (see embedded.h).
#include "embedded.h"

namespace raysift::embedded {

std::optional<std::string_view> find_file(std::string_view name) {
    for (const auto* f = kFiles; f->first != nullptr; ++f)
        if (name == f->first) return f->second;
    return std::nullopt;
}

}  // namespace raysift::embedded
