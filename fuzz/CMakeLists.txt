# libFuzzer targets for every loader (docs/testing.md, "Fuzzing"): one
# executable per format over the loaders' in-memory entry points, built with
# coverage instrumentation, AddressSanitizer and UndefinedBehaviorSanitizer.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "RAYSIFT_BUILD_FUZZERS needs clang's libFuzzer (cmake --preset fuzz), "
                      "not ${CMAKE_CXX_COMPILER_ID}")
endif()

set(RAYSIFT_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)

# The loaders and what they need (not the structures), instrumented; and
# tinyobjloader compiled from its header rather than the prebuilt library.
file(GLOB RAYSIFT_FUZZ_IO_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/io/*.cpp)
add_library(raysift_io_fuzz STATIC ${RAYSIFT_FUZZ_IO_SOURCES} ${PROJECT_SOURCE_DIR}/src/geometry/scene.cpp
            ${PROJECT_SOURCE_DIR}/src/geometry/instances.cpp
            ${PROJECT_SOURCE_DIR}/src/core/parallel.cpp ${RAYSIFT_DATA_SOURCE} tinyobj_implementation.cpp)
set_source_files_properties(tinyobj_implementation.cpp PROPERTIES COMPILE_OPTIONS -w)
target_include_directories(raysift_io_fuzz PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/src PRIVATE
                           $<TARGET_PROPERTY:tinyobjloader::tinyobjloader,INTERFACE_INCLUDE_DIRECTORIES>)
target_compile_options(raysift_io_fuzz PRIVATE ${RAYSIFT_FUZZ_SANITIZERS} -fsanitize=fuzzer-no-link)
target_link_libraries(raysift_io_fuzz PUBLIC TBB::tbb ZLIB::ZLIB PRIVATE raysift_options)

add_custom_target(raysift_fuzzers)
foreach(format obj mtl ply gzip rays hits pbrt gltf)
  add_executable(fuzz_${format} fuzz_${format}.cpp)
  target_compile_options(fuzz_${format} PRIVATE ${RAYSIFT_FUZZ_SANITIZERS} -fsanitize=fuzzer)
  target_link_options(fuzz_${format} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_${format} PRIVATE raysift_io_fuzz raysift_options)
  add_dependencies(raysift_fuzzers fuzz_${format})
endforeach()
