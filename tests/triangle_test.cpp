#include <gtest/gtest.h>

#include "raysift/geometry/triangle.h"

using namespace raysift;

TEST(Triangle, CentreHit) {
    Ray r{{0.25f, 0.25f, -1}, 0, {0, 0, 1}, 10};
    TriangleHit h;
    ASSERT_TRUE(intersect_triangle(WatertightRay(r), Triangle{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, 0, 10, h));
    EXPECT_FLOAT_EQ(h.t, 1.0f);
    EXPECT_FLOAT_EQ(h.u, 0.25f);
    EXPECT_FLOAT_EQ(h.v, 0.25f);
}
