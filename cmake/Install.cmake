# Installs the library as a CMake package (find_package(raysift) then
# target_link_libraries(app PRIVATE raysift::raysift)) and as a pkg-config
# module (pkg-config --cflags --libs raysift; --static for the static library).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

install(TARGETS raysift EXPORT raysiftTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
if(RAYSIFT_SHARED)
  set_target_properties(raysift_cli PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
endif()
install(TARGETS raysift_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/raysift DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT raysiftTargets NAMESPACE raysift:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)
configure_package_config_file(cmake/raysiftConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/raysiftConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)

# raysift.pc finds the prefix from its own folder, so it is right for any
# `cmake --install --prefix`. A static library needs what it was linked with:
# the modules and libraries the consumer links after it (pkg-config --static).
file(RELATIVE_PATH RAYSIFT_PC_TO_PREFIX "/prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/prefix")
string(REGEX REPLACE "/$" "" RAYSIFT_PC_TO_PREFIX "${RAYSIFT_PC_TO_PREFIX}")
set(RAYSIFT_PC_REQUIRES_PRIVATE "")
set(RAYSIFT_PC_LIBS_PRIVATE "")
if(NOT RAYSIFT_SHARED)
  set(RAYSIFT_PC_REQUIRES_PRIVATE "tbb zlib OpenEXR tinyobjloader stb")
  if(embree_FOUND)
    set(RAYSIFT_PC_LIBS_PRIVATE "-lembree3 ")
  endif()
  string(APPEND RAYSIFT_PC_LIBS_PRIVATE "-lstdc++ -lm")
endif()
set(RAYSIFT_PC_CFLAGS "")
if(embree_FOUND)
  set(RAYSIFT_PC_CFLAGS " -DRAYSIFT_HAVE_EMBREE=1")
endif()
configure_file(cmake/raysift.pc.in ${CMAKE_CURRENT_BINARY_DIR}/raysift.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/raysift.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
