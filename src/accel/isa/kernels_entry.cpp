// The entry of one kernel set (docs/isa.md): registers the structures
// compiled in this translation unit's set, in display order. The library's
// own copy defines raysift_register_kernels_base; the sets compiled again
// per x86-64 level (cmake/IsaKernels.cmake, RAYSIFT_KERNEL_ISA=v3, v4)
// define raysift_register_kernels_<level>, their only global symbol.
#include "accel/bounding_volumes/volume_bvh.h"
#include "accel/bsp/bsp.h"
#include "accel/bvh/bvh.h"
#include "accel/directional/directional.h"
#include "accel/grid/grids.h"
#include "accel/instance/two_level.h"
#include "accel/kdtree/kdtree.h"
#include "accel/motion_bvh/motion_bvh.h"
#include "accel/octree/octree.h"
#include "raysift/accel/accel.h"

#ifndef RAYSIFT_KERNEL_ISA
#define RAYSIFT_KERNEL_ISA base
#endif
#define RAYSIFT_ENTRY_NAME(level) RAYSIFT_ENTRY_PASTE(raysift_register_kernels_, level)
#define RAYSIFT_ENTRY_PASTE(prefix, level) prefix##level

extern "C" void RAYSIFT_ENTRY_NAME(RAYSIFT_KERNEL_ISA)(std::vector<raysift::AccelInfo>* registry) {
    using namespace raysift;
    std::vector<AccelInfo>& r = *registry;
    register_grids(r);
    octree::register_octree(r);
    register_bvh(r);
    register_kdtree(r);
    register_bsp(r);
    register_bounding_volumes(r);
    motion::register_motion_bvh(r);
    register_directional(r);
    instance::install_traversal();  // the two-level structure is not registered, but traced at this level too
}
