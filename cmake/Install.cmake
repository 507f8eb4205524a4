# Installs the library as a CMake package: find_package(raysift) then
# target_link_libraries(app PRIVATE raysift::raysift).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

install(TARGETS raysift EXPORT raysiftTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS raysift_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/raysift DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT raysiftTargets NAMESPACE raysift:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)
configure_package_config_file(cmake/raysiftConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/raysiftConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/raysiftConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/raysift)
