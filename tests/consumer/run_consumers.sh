#!/bin/sh
# Installs a raysift build into a fresh prefix, then builds and runs the two
# consumers against that prefix alone: cpp/ with find_package (CMAKE_PREFIX_PATH)
# and c/consumer.c compiled as C99 with nothing but pkg-config's flags
# (PKG_CONFIG_PATH; --static when the library is static). The ctest
# raysift_consumer_test runs it (tests/CMakeLists.txt).
# usage: run_consumers.sh BUILD_DIR WORK_DIR CMAKE CXX CC SHARED(ON|OFF)
set -eu
build=$1 work=$2 cmake=$3 cxx=$4 cc=$5 shared=$6
here=$(cd "$(dirname "$0")" && pwd)
prefix=$work/prefix

rm -rf "$work"
mkdir -p "$work"
"$cmake" --install "$build" --prefix "$prefix" > "$work/install.log"
"$prefix/bin/raysift" list > /dev/null  # the installed command line runs (a shared library: through its rpath)

echo "== C++ consumer: find_package(raysift) from $prefix"
"$cmake" -S "$here/cpp" -B "$work/cpp" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER="$cxx" \
  -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_FIND_USE_PACKAGE_REGISTRY=OFF > "$work/cpp-configure.log"
"$cmake" --build "$work/cpp" > "$work/cpp-build.log" || { cat "$work/cpp-build.log"; exit 1; }
"$work/cpp/cpp_consumer"

echo "== C consumer: pkg-config raysift from $prefix"
pc_dir=$(dirname "$(find "$prefix" -name raysift.pc | head -n 1)")
static=--static
[ "$shared" = ON ] && static=
flags=$(PKG_CONFIG_PATH="$pc_dir" pkg-config $static --cflags --libs raysift)
echo "pkg-config $static --cflags --libs raysift: $flags"
# shellcheck disable=SC2086 # the flags are words
"$cc" -std=c99 -O2 -Wall -Wextra -Werror -pedantic "$here/c/consumer.c" -o "$work/c_consumer" $flags -lm
LD_LIBRARY_PATH="$(dirname "$(find "$prefix" -name 'libraysift.*' | head -n 1)")" "$work/c_consumer"
