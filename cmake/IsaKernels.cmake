# Runtime ISA dispatch of the kernels (docs/isa.md). The library is compiled
# at x86-64-v2; the kernel part (every structure folder under src/accel/ but
# the ones named in RAYSIFT_COMMON_ACCEL_DIRS, plus the entry file
# src/accel/isa/kernels_entry.cpp) is compiled once more per higher level.
# Each such set is partially linked into one object and every symbol but its
# entry, raysift_register_kernels_<level>, made local, so that none of its
# functions, inline functions, template instantiations or vtables can stand
# in for the baseline's. The COMDAT groups are removed too, or the linker
# would fold each set's copies into one across the sets. The sets are
# compiled with -fno-gnu-unique: a static local of an inline function or an
# inline variable would otherwise be an STB_GNU_UNIQUE symbol, which objcopy
# cannot make local.
#
# raysift_kernel_sets(out_var) sets RAYSIFT_BASE_ISA (the level of the
# library's own copy: v2, or native) and puts the sets' objects in out_var
# (empty without dispatch).

# Folders under src/accel/ that belong to the common part: the reference
# backend, the dispatch itself, and the instanced scenes' two-level structure
# (not a registered structure: it is built directly), whose traversal alone
# (RAYSIFT_KERNEL_EXTRA_SOURCES) is compiled per level and installed by the
# level's entry.
set(RAYSIFT_COMMON_ACCEL_DIRS embree isa instance)
set(RAYSIFT_KERNEL_EXTRA_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/accel/instance/traversal.cpp)
set(RAYSIFT_KERNEL_ENTRY ${CMAKE_CURRENT_SOURCE_DIR}/src/accel/isa/kernels_entry.cpp)

function(raysift_kernel_sources out_var)
  file(GLOB entries LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/accel/*)
  set(sources ${RAYSIFT_KERNEL_ENTRY} ${RAYSIFT_KERNEL_EXTRA_SOURCES})
  foreach(entry IN LISTS entries)
    get_filename_component(name ${entry} NAME)
    if(IS_DIRECTORY ${entry} AND NOT name IN_LIST RAYSIFT_COMMON_ACCEL_DIRS)
      file(GLOB_RECURSE folder_sources CONFIGURE_DEPENDS ${entry}/*.cpp)
      list(APPEND sources ${folder_sources})
    endif()
  endforeach()
  set(${out_var} ${sources} PARENT_SCOPE)
endfunction()

# One set: the kernel sources at `march`, partially linked into ${level}.o.
function(raysift_kernel_set level march sources out_var)
  set(target raysift_kernels_${level})
  add_library(${target} OBJECT ${sources})
  target_compile_options(${target} PRIVATE -march=${march} -fno-gnu-unique)
  target_compile_definitions(${target} PRIVATE RAYSIFT_KERNEL_ISA=${level})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${target} PRIVATE raysift_flags ${RAYSIFT_PRIVATE_DEPS})
  if(embree_FOUND)
    target_compile_definitions(${target} PRIVATE RAYSIFT_HAVE_EMBREE=1)
  endif()
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  set(object ${CMAKE_CURRENT_BINARY_DIR}/raysift_kernels_${level}.o)
  add_custom_command(
    OUTPUT ${object}
    COMMAND ${CMAKE_LINKER} -r $<TARGET_OBJECTS:${target}> -o ${object}
    COMMAND ${CMAKE_OBJCOPY} --remove-section=.group --keep-global-symbol=raysift_register_kernels_${level} ${object}
    DEPENDS ${target} $<TARGET_OBJECTS:${target}>
    COMMAND_EXPAND_LISTS
    COMMENT "Partially linking the ${level} kernel set")
  set_source_files_properties(${object} PROPERTIES EXTERNAL_OBJECT TRUE GENERATED TRUE)
  set(${out_var} ${object} PARENT_SCOPE)
endfunction()

function(raysift_kernel_sets out_var)
  set(objects "")
  if(RAYSIFT_NATIVE)
    set(RAYSIFT_BASE_ISA native PARENT_SCOPE)
  else()
    set(RAYSIFT_BASE_ISA v2 PARENT_SCOPE)
    if(RAYSIFT_DISPATCH)
      raysift_kernel_sources(sources)
      raysift_kernel_set(v3 x86-64-v3 "${sources}" v3_object)
      raysift_kernel_set(v4 x86-64-v4 "${sources}" v4_object)
      set(objects ${v3_object} ${v4_object})
      message(STATUS "raysift: kernels compiled at x86-64-v2, v3 and v4, chosen at run time (RAYSIFT_ISA overrides)")
    else()
      message(STATUS "raysift: kernels compiled at x86-64-v2 only (RAYSIFT_DISPATCH is off)")
    endif()
  endif()
  set(${out_var} ${objects} PARENT_SCOPE)
endfunction()
