# One GoogleTest binary for the whole suite; each test file is one concern.
find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB RAYSIFT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(raysift_tests ${RAYSIFT_TEST_SOURCES})
target_link_libraries(raysift_tests PRIVATE raysift_internal raysift_options GTest::gtest GTest::gtest_main
                      nlohmann_json::nlohmann_json ZLIB::ZLIB)
target_compile_definitions(raysift_tests PRIVATE
  RAYSIFT_SCENES_DIR="${RAYSIFT_SCENES_DIR}"
  RAYSIFT_CLI_PATH="$<TARGET_FILE:raysift_cli>"
  RAYSIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(raysift_tests raysift_cli)
gtest_discover_tests(raysift_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
if(MPI_CXX_FOUND)
  # The MPI renderer's tests launch the command line under mpirun.
  target_compile_definitions(raysift_tests PRIVATE RAYSIFT_MPIEXEC="${MPIEXEC_EXECUTABLE}")
endif()
