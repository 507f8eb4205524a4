# Google Benchmark micro-kernels (ray/triangle, per-structure traversal on a
# fixed scene). Scene-level comparisons live in `raysift bench`.
find_package(benchmark REQUIRED)
file(GLOB RAYSIFT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(raysift_microbench ${RAYSIFT_BENCH_SOURCES})
target_link_libraries(raysift_microbench PRIVATE raysift_internal raysift_options benchmark::benchmark benchmark::benchmark_main)
