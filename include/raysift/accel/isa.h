// The instruction set level whose kernels this process runs (docs/isa.md).
#pragma once

#include <string>

namespace raysift {

/// "v2", "v3" or "v4" (the x86-64 levels) in a dispatching build: the most
/// capable level this CPU supports, or the one the environment variable
/// RAYSIFT_ISA names; "v2" in a build without dispatch, "native" in a
/// -march=native one. Throws InputError when RAYSIFT_ISA is not a level
/// this build compiled or names one the CPU lacks.
std::string kernel_isa();

}  // namespace raysift
