# One GoogleTest binary for the whole suite; each test file is one concern.
find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB RAYSIFT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(raysift_tests ${RAYSIFT_TEST_SOURCES})
target_link_libraries(raysift_tests PRIVATE raysift_internal raysift_options GTest::gtest GTest::gtest_main
                      nlohmann_json::nlohmann_json ZLIB::ZLIB PkgConfig::STB)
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

# The installed package, consumed with find_package alone and with pkg-config
# alone (tests/consumer/). Left out of sanitizer builds: the consumers would
# need the sanitizer's flags too.
if(NOT RAYSIFT_SANITIZE)
  include(CheckLanguage)
  check_language(C)
  if(CMAKE_C_COMPILER)
    add_test(NAME raysift_consumer_test
             COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run_consumers.sh ${PROJECT_BINARY_DIR}
                     ${CMAKE_CURRENT_BINARY_DIR}/consumer ${CMAKE_COMMAND} ${CMAKE_CXX_COMPILER} ${CMAKE_C_COMPILER}
                     ${RAYSIFT_SHARED})
    set_tests_properties(raysift_consumer_test PROPERTIES TIMEOUT 120)
  else()
    message(STATUS "raysift: no C compiler, raysift_consumer_test is left out")
  endif()
endif()

if(RAYSIFT_KERNEL_OBJECTS)
  # A dispatching build: the gtest entries above run at the most capable level
  # this CPU has; these run the conformance and adversarial suites at the
  # others, at half the rays (RAYSIFT_TEST_SCALE), in shards that ctest runs
  # in parallel.
  target_compile_definitions(raysift_tests PRIVATE RAYSIFT_TEST_DISPATCH=1)
  set(RAYSIFT_ISA_SHARDS 6)
  math(EXPR last_shard "${RAYSIFT_ISA_SHARDS} - 1")
  foreach(level v2 v3)
    foreach(shard RANGE ${last_shard})
      set(name isa_${level}_conformance_and_adversarial_${shard})
      add_test(NAME ${name}
               COMMAND raysift_tests "--gtest_filter=Registry/Conformance.*:Registry/Adversarial.*:Isa.DefaultIs*")
      set_tests_properties(${name} PROPERTIES TIMEOUT 600 ENVIRONMENT
                           "RAYSIFT_ISA=${level};RAYSIFT_TEST_SCALE=0.5;GTEST_TOTAL_SHARDS=${RAYSIFT_ISA_SHARDS};GTEST_SHARD_INDEX=${shard}")
    endforeach()
  endforeach()
endif()
