// Runtime ISA dispatch (docs/isa.md): the kernel sets compiled into this
// build, which of them the CPU can run, and the choice among them.
#pragma once

#include <string>
#include <vector>

#include "raysift/accel/accel.h"

namespace raysift::isa {

/// The kernel sets of this build, least capable first: {"v2", "v3", "v4"}
/// when dispatching, otherwise the one level the library was compiled at.
const std::vector<std::string>& compiled_levels();
/// Whether this CPU (and its operating system) supports every feature of `level`.
bool cpu_supports(const std::string& level);
/// The level to run: `requested` (RAYSIFT_ISA's value) when not null or
/// empty, otherwise the most capable compiled level the CPU supports. Throws
/// InputError for a level not compiled or one the CPU lacks.
std::string choose_level(const char* requested);
/// Adds the kernel structures of `level`'s set (one of compiled_levels()) to registry.
void register_kernels(const std::string& level, std::vector<AccelInfo>& registry);

}  // namespace raysift::isa
