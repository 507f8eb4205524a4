#include "raysift/accel/embree.h"
namespace raysift {
void register_embree(std::vector<AccelInfo>&) {}
}  // namespace raysift
