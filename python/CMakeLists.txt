# The Python package raysift: the extension module raysift._raysift
# (raysift_module.cpp, pybind11) and the pure-Python files of raysift/,
# laid out in this build folder as an importable package
# (PYTHONPATH=<build>/python), tested there by ctest (python/tests, pytest)
# and installed into Debian's site folder by
# `cmake --install <build> --component python`.
# NO_EXTRAS: no link-time optimisation of the module (the hot loops are in the library, built as usual).
pybind11_add_module(_raysift MODULE NO_EXTRAS raysift_module.cpp)
target_link_libraries(_raysift PRIVATE raysift raysift_options)
set(RAYSIFT_PY_PACKAGE_DIR ${CMAKE_CURRENT_BINARY_DIR}/raysift)
set_target_properties(_raysift PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${RAYSIFT_PY_PACKAGE_DIR})

file(GLOB RAYSIFT_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/raysift/*.py)
set(RAYSIFT_PY_COPIES)
foreach(source ${RAYSIFT_PY_SOURCES})
  get_filename_component(name ${source} NAME)
  add_custom_command(OUTPUT ${RAYSIFT_PY_PACKAGE_DIR}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${source} ${RAYSIFT_PY_PACKAGE_DIR}/${name}
                     DEPENDS ${source})
  list(APPEND RAYSIFT_PY_COPIES ${RAYSIFT_PY_PACKAGE_DIR}/${name})
endforeach()
add_custom_target(raysift_python ALL DEPENDS _raysift ${RAYSIFT_PY_COPIES})

set(RAYSIFT_PYTHON_INSTALL_DIR
    "${CMAKE_INSTALL_PREFIX}/lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages" CACHE PATH
    "Where `cmake --install --component python` puts the raysift package (Debian's site folder under the prefix, on its python3's path)")
install(TARGETS _raysift LIBRARY DESTINATION ${RAYSIFT_PYTHON_INSTALL_DIR}/raysift COMPONENT python EXCLUDE_FROM_ALL)
install(FILES ${RAYSIFT_PY_SOURCES} DESTINATION ${RAYSIFT_PYTHON_INSTALL_DIR}/raysift COMPONENT python EXCLUDE_FROM_ALL)

if(RAYSIFT_BUILD_TESTS)
  add_test(NAME python.pytest
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(python.pytest PROPERTIES TIMEOUT 300 ENVIRONMENT
                       "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};RAYSIFT_SCENES_DIR=${RAYSIFT_SCENES_DIR};PYTHONDONTWRITEBYTECODE=1")
endif()
