// The registry: every structure raysift ships, in display order. A new
// structure adds its register_* call here.
#include "raysift/accel/accel.h"
#include "raysift/accel/brute_force.h"
#include "raysift/accel/embree.h"

namespace raysift {

const std::vector<AccelInfo>& accel_registry() {
    static const std::vector<AccelInfo> registry = [] {
        std::vector<AccelInfo> r;
        register_brute_force(r);
#ifdef RAYSIFT_HAVE_EMBREE
        register_embree(r);
#endif
        return r;
    }();
    return registry;
}

}  // namespace raysift
