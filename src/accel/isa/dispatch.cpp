// Runtime ISA dispatch (docs/isa.md): which x86-64 level's kernel set runs,
// from the CPU's features (as the levels of the x86-64 psABI define them)
// or the RAYSIFT_ISA override, and the call into that set's entry.
#include "accel/isa/dispatch.h"

#include <cpuid.h>

#include <cstdlib>

#include "raysift/accel/isa.h"
#include "raysift/core/error.h"

extern "C" void raysift_register_kernels_base(std::vector<raysift::AccelInfo>* registry);
#ifdef RAYSIFT_DISPATCH
extern "C" void raysift_register_kernels_v3(std::vector<raysift::AccelInfo>* registry);
extern "C" void raysift_register_kernels_v4(std::vector<raysift::AccelInfo>* registry);
#endif

namespace raysift::isa {

namespace {

/// Bit `bit` of CPUID leaf `leaf` (subleaf 0), register ebx, ecx or edx
/// (1, 2, 3): for the level features that __builtin_cpu_supports does not
/// name on every compiler (clang 14 knows neither f16c, lzcnt, movbe nor xsave).
bool cpuid_bit(unsigned leaf, int reg, unsigned bit) {
    unsigned r[4] = {};
    if (!__get_cpuid_count(leaf, 0, &r[0], &r[1], &r[2], &r[3])) return false;
    return (r[reg] >> bit) & 1u;
}
constexpr int kEcx = 2;

std::string level_list() {
    std::string list;
    for (const std::string& level : compiled_levels()) list += (list.empty() ? "" : "|") + level;
    return list;
}

}  // namespace

const std::vector<std::string>& compiled_levels() {
#ifdef RAYSIFT_DISPATCH
    static const std::vector<std::string> levels{"v2", "v3", "v4"};
#else
    static const std::vector<std::string> levels{RAYSIFT_BASE_ISA};
#endif
    return levels;
}

bool cpu_supports(const std::string& level) {
    // libgcc reports AVX and AVX-512 features only where the operating system
    // saves their registers (XGETBV), as the levels require.
    __builtin_cpu_init();
    if (level == "native") return true;  // the machine it was built on
    const bool v2 = __builtin_cpu_supports("sse3") && __builtin_cpu_supports("ssse3") &&
                    __builtin_cpu_supports("sse4.1") && __builtin_cpu_supports("sse4.2") &&
                    __builtin_cpu_supports("popcnt");
    if (level == "v2") return v2;
    const bool v3 = v2 && __builtin_cpu_supports("avx") && __builtin_cpu_supports("avx2") &&
                    __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2") &&
                    __builtin_cpu_supports("fma") && cpuid_bit(1, kEcx, 29) /* F16C */ &&
                    cpuid_bit(0x80000001u, kEcx, 5) /* LZCNT */ && cpuid_bit(1, kEcx, 22) /* MOVBE */ &&
                    cpuid_bit(1, kEcx, 26) /* XSAVE */;
    if (level == "v3") return v3;
    const bool v4 = v3 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                    __builtin_cpu_supports("avx512cd") && __builtin_cpu_supports("avx512dq") &&
                    __builtin_cpu_supports("avx512vl");
    if (level == "v4") return v4;
    return false;
}

std::string choose_level(const char* requested) {
    const std::vector<std::string>& levels = compiled_levels();
    if (!requested || !*requested) {
        for (auto it = levels.rbegin(); it != levels.rend(); ++it)
            if (cpu_supports(*it)) return *it;
        return levels.front();  // below x86-64-v2 nothing runs; the baseline's code would fault anyway
    }
    const std::string level = requested;
    bool compiled = false;
    for (const std::string& l : levels) compiled = compiled || l == level;
    if (!compiled)
        throw InputError("RAYSIFT_ISA=" + level + " is not a kernel level of this build (expected " + level_list() + ")");
    if (!cpu_supports(level)) throw InputError("RAYSIFT_ISA=" + level + " names a level this CPU does not support");
    return level;
}

void register_kernels(const std::string& level, std::vector<AccelInfo>& registry) {
#ifdef RAYSIFT_DISPATCH
    if (level == "v3") return raysift_register_kernels_v3(&registry);
    if (level == "v4") return raysift_register_kernels_v4(&registry);
#endif
    raysift_register_kernels_base(&registry);
}

}  // namespace raysift::isa

namespace raysift {

std::string kernel_isa() {
    // Chosen once; a bad RAYSIFT_ISA throws again on every call.
    static const std::string level = isa::choose_level(std::getenv("RAYSIFT_ISA"));
    return level;
}

}  // namespace raysift
