// The registry: every structure raysift ships, in display order. The
// references (brute force, embree) come first, then the structures of the
// kernel set chosen for this CPU (accel/isa/dispatch.h): a new structure
// adds its register_* call to src/accel/isa/kernels_entry.cpp. A
// registration says what it can do (AccelCapabilities) and which
// configurations are worth selecting (AccelInfo::add_variant), and the
// registry puts the default one first.
#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "raysift/accel/embree.h"
#include "raysift/accel/isa.h"
#include "accel/isa/dispatch.h"

namespace raysift {

namespace {

/// The default configuration, first among the entry's variants.
void add_default_variant(AccelInfo& info) {
    info.variants.insert(info.variants.begin(), AccelVariant{"default", AccelConfig{}, info.capabilities});
}

}  // namespace

const std::vector<AccelInfo>& accel_registry() {
    static const std::vector<AccelInfo> registry = [] {
        std::vector<AccelInfo> r;
        register_brute_force(r);
#ifdef RAYSIFT_HAVE_EMBREE
        register_embree(r);
#endif
        isa::register_kernels(kernel_isa(), r);
        for (AccelInfo& info : r) add_default_variant(info);
        return r;
    }();
    return registry;
}

}  // namespace raysift
