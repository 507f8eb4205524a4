# A project outside raysift that finds the installed package with find_package
# alone and compiles its program and every installed header with its own,
# strict flags (tests/consumer/run_consumers.sh).
cmake_minimum_required(VERSION 3.25)
project(raysift_cpp_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(raysift 0.1 REQUIRED)
# Every installed header, included by main.cpp, so compiled with the program's flags.
get_target_property(raysift_include raysift::raysift INTERFACE_INCLUDE_DIRECTORIES)
file(GLOB_RECURSE raysift_headers RELATIVE ${raysift_include} ${raysift_include}/raysift/*.h)
list(TRANSFORM raysift_headers REPLACE "(.+)" "#include \"\\1\"\n")
string(JOIN "" raysift_includes ${raysift_headers})
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/all_headers.h "// Generated: every installed raysift header.\n${raysift_includes}")
add_executable(cpp_consumer main.cpp)
target_include_directories(cpp_consumer PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_compile_options(cpp_consumer PRIVATE -O3 -march=native -ffp-contract=fast -Wall -Wextra -Werror -pedantic)
target_link_libraries(cpp_consumer PRIVATE raysift::raysift)
