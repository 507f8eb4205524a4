cmake_minimum_required(VERSION 3.25)
project(raysift VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RAYSIFT_NATIVE "Compile for the building machine's ISA (-march=native), one kernel set, no dispatch" OFF)
option(RAYSIFT_DISPATCH "Compile the kernels at x86-64-v2, v3 and v4 and choose at run time (off: v2 only; ignored when RAYSIFT_NATIVE)" ON)
option(RAYSIFT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(RAYSIFT_WITH_EMBREE "Build the embree reference backend when Embree 3 is found" ON)
option(RAYSIFT_WITH_MPI "Build raysift render's MPI renderer when MPI is found" ON)
option(RAYSIFT_BUILD_TESTS "Build the GoogleTest suite" ON)
option(RAYSIFT_BUILD_BENCH "Build the Google Benchmark micro-kernels" ON)
option(RAYSIFT_SHARED "Build libraysift as a shared library (SOVERSION MAJOR.MINOR) instead of a static one" OFF)
option(RAYSIFT_WITH_PYTHON "Build the Python package (python/) when pybind11 and Python 3's development files are found" ON)
option(RAYSIFT_BUILD_FUZZERS "Build the libFuzzer targets of the loaders (clang only; the fuzz preset)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(TBB REQUIRED)
find_package(tinyobjloader REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(OpenEXR 3 REQUIRED)
if(RAYSIFT_WITH_EMBREE)
  find_package(embree 3 QUIET)
endif()
if(RAYSIFT_WITH_MPI)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API, called from C++
  find_package(MPI COMPONENTS CXX QUIET)
endif()

# raysift_flags: what every translation unit is compiled with, whatever its ISA;
# raysift_options adds the baseline ISA, raysift_march (the kernel sets of
# cmake/IsaKernels.cmake add their own).
add_library(raysift_flags INTERFACE)
target_compile_options(raysift_flags INTERFACE -Wall -Wextra -Wno-unused-parameter)
# No fused multiply-add contraction: the watertight triangle test relies on a*b - c*d being exactly
# antisymmetric under swapping its operands (GCC contracts by default even in ISO mode), and SIMD
# transcriptions of it must round the same way.
target_compile_options(raysift_flags INTERFACE -ffp-contract=off)
if(NOT RAYSIFT_NATIVE)
  # The lane kernel's 8- and 16-lane vectors exist in every build (as pairs of SSE registers at v2);
  # GCC warns that passing them would change the ABI, which no inlined kernel does.
  target_compile_options(raysift_flags INTERFACE -Wno-psabi)
endif()
if(RAYSIFT_SANITIZE)
  target_compile_options(raysift_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                                 -fno-sanitize-recover=undefined)
  target_link_options(raysift_flags INTERFACE -fsanitize=address,undefined)
endif()
add_library(raysift_march INTERFACE)
if(RAYSIFT_NATIVE)
  target_compile_options(raysift_march INTERFACE -march=native)
else()
  target_compile_options(raysift_march INTERFACE -march=x86-64-v2)
endif()
add_library(raysift_options INTERFACE)
target_link_libraries(raysift_options INTERFACE raysift_flags raysift_march)

# The library: every .cpp under src/ (one folder per structure), the embree
# backend only when Embree is found.
file(GLOB_RECURSE RAYSIFT_SOURCES CONFIGURE_DEPENDS src/*.cpp)
list(FILTER RAYSIFT_SOURCES EXCLUDE REGEX "src/accel/embree/")
if(embree_FOUND)
  file(GLOB RAYSIFT_EMBREE_SOURCES CONFIGURE_DEPENDS src/accel/embree/*.cpp)
  list(APPEND RAYSIFT_SOURCES ${RAYSIFT_EMBREE_SOURCES})
  message(STATUS "raysift: embree reference backend enabled (Embree ${embree_VERSION})")
else()
  message(STATUS "raysift: Embree 3 not found, the embree backend is left out")
endif()

include(cmake/EmbedData.cmake)
raysift_embed_data(RAYSIFT_DATA_SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/data)

# The private dependencies of the library's sources, kernel sets included.
set(RAYSIFT_PRIVATE_DEPS tinyobjloader::tinyobjloader ZLIB::ZLIB PkgConfig::STB OpenEXR::OpenEXR
                         nlohmann_json::nlohmann_json TBB::tbb)
include(cmake/IsaKernels.cmake)
raysift_kernel_sets(RAYSIFT_KERNEL_OBJECTS)

if(RAYSIFT_SHARED)
  add_library(raysift SHARED ${RAYSIFT_SOURCES} ${RAYSIFT_DATA_SOURCE} ${RAYSIFT_KERNEL_OBJECTS})
  # 0.x: every minor version may change the ABI. It exports the C and C++ APIs only (cmake/libraysift.map).
  set_target_properties(raysift PROPERTIES VERSION ${PROJECT_VERSION}
                        SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
  target_link_options(raysift PRIVATE -Wl,--no-undefined -Wl,--exclude-libs,ALL
                      -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cmake/libraysift.map)
  set_target_properties(raysift PROPERTIES LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmake/libraysift.map)
else()
  add_library(raysift STATIC ${RAYSIFT_SOURCES} ${RAYSIFT_DATA_SOURCE} ${RAYSIFT_KERNEL_OBJECTS})
endif()
add_library(raysift::raysift ALIAS raysift)
target_include_directories(raysift PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                          $<INSTALL_INTERFACE:include>
                                   PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(raysift PUBLIC TBB::tbb PRIVATE $<BUILD_INTERFACE:raysift_options> ${RAYSIFT_PRIVATE_DEPS})
# Only the dispatch needs to know the levels: toggling RAYSIFT_DISPATCH recompiles it alone.
set(RAYSIFT_ISA_DEFINITIONS "RAYSIFT_BASE_ISA=\"${RAYSIFT_BASE_ISA}\"")
if(RAYSIFT_KERNEL_OBJECTS)
  list(APPEND RAYSIFT_ISA_DEFINITIONS RAYSIFT_DISPATCH=1)
endif()
set_source_files_properties(src/accel/isa/dispatch.cpp PROPERTIES COMPILE_DEFINITIONS "${RAYSIFT_ISA_DEFINITIONS}")
if(embree_FOUND)
  target_link_libraries(raysift PRIVATE embree)
  target_compile_definitions(raysift PUBLIC RAYSIFT_HAVE_EMBREE=1)
endif()
set_target_properties(raysift PROPERTIES POSITION_INDEPENDENT_CODE ON)
# The C API's version (include/raysift/raysift.h) is checked against the project's.
set_property(SOURCE src/capi/capi.cpp APPEND PROPERTY COMPILE_DEFINITIONS
             RAYSIFT_PROJECT_VERSION="${PROJECT_VERSION}" RAYSIFT_PROJECT_VERSION_MAJOR=${PROJECT_VERSION_MAJOR}
             RAYSIFT_PROJECT_VERSION_MINOR=${PROJECT_VERSION_MINOR} RAYSIFT_PROJECT_VERSION_PATCH=${PROJECT_VERSION_PATCH})

# The kernel headers (src/) for the project's own command line, tests,
# benchmarks and fuzzers; a consumer of the installed package sees include/ only.
add_library(raysift_internal INTERFACE)
target_include_directories(raysift_internal INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(raysift_internal INTERFACE raysift)

# The command line; its MPI renderer (tools/*_mpi.cpp) only when MPI is found.
file(GLOB RAYSIFT_TOOL_SOURCES CONFIGURE_DEPENDS tools/*.cpp)
list(FILTER RAYSIFT_TOOL_SOURCES EXCLUDE REGEX "_mpi\\.cpp$")
if(MPI_CXX_FOUND)
  file(GLOB RAYSIFT_MPI_SOURCES CONFIGURE_DEPENDS tools/*_mpi.cpp)
  list(APPEND RAYSIFT_TOOL_SOURCES ${RAYSIFT_MPI_SOURCES})
  message(STATUS "raysift: MPI renderer enabled (MPI ${MPI_CXX_VERSION}, ${MPIEXEC_EXECUTABLE})")
else()
  message(STATUS "raysift: no MPI renderer (RAYSIFT_WITH_MPI is off or MPI was not found): raysift render runs in one process")
endif()
add_executable(raysift_cli ${RAYSIFT_TOOL_SOURCES})
set_target_properties(raysift_cli PROPERTIES OUTPUT_NAME raysift)
target_link_libraries(raysift_cli PRIVATE raysift_internal raysift_options CLI11::CLI11 nlohmann_json::nlohmann_json)
if(MPI_CXX_FOUND)
  target_link_libraries(raysift_cli PRIVATE MPI::MPI_CXX)
  target_compile_definitions(raysift_cli PRIVATE RAYSIFT_HAVE_MPI=1)
endif()

set(RAYSIFT_SCENES_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared/scenes" CACHE PATH
    "Folder of the shared benchmark scenes (optional; tests skip when absent)")

if(RAYSIFT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RAYSIFT_WITH_PYTHON)
  # Debian's interpreter, whatever python3 comes first on PATH.
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
  if(Python3_FOUND)
    find_package(pybind11 CONFIG QUIET)
  endif()
  if(pybind11_FOUND)
    message(STATUS "raysift: Python package enabled (${Python3_EXECUTABLE}, pybind11 ${pybind11_VERSION})")
    add_subdirectory(python)
  else()
    message(STATUS "raysift: pybind11 or Python 3's development files not found, the Python package is left out")
  endif()
endif()
if(RAYSIFT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(RAYSIFT_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

include(cmake/Install.cmake)
