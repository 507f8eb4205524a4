# A project outside raysift that finds the installed package with find_package
# alone, compiled with its own flags (tests/consumer/run_consumers.sh).
cmake_minimum_required(VERSION 3.25)
project(raysift_cpp_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(raysift 0.1 REQUIRED)
add_executable(cpp_consumer main.cpp)
target_compile_options(cpp_consumer PRIVATE -O3 -march=native -ffp-contract=fast -Wall -Wextra -Werror -pedantic)
target_link_libraries(cpp_consumer PRIVATE raysift::raysift)
