# MerlfitPackage: what lets other projects use an installed merlfit, and the
# Debian package.
#
#   include(MerlfitPackage)   # after the merlfit, merltool and plugin targets
#
# - CMake package: find_package(merlfit) -> merlfit::merlfit, finding
#   OpenImageIO (the public dependency) through find_dependency; OCIO, Eigen
#   and xxHash are private to the shared library.
# - pkg-config: merlfit.pc, prefix computed from the file's own place.
# - CPack DEB: `cpack -G DEB` in the build tree; dependencies from
#   dpkg-shlibdeps plus the Python module's interpreter and numpy.

include(CMakePackageConfigHelpers)

install(EXPORT merlfitTargets NAMESPACE merlfit:: DESTINATION ${MERLFIT_INSTALL_CMAKEDIR})
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/merlfitConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/merlfitConfig.cmake
  INSTALL_DESTINATION ${MERLFIT_INSTALL_CMAKEDIR})
# 0.x: a different minor version is a different API.
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/merlfitConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES
  ${CMAKE_CURRENT_BINARY_DIR}/merlfitConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/merlfitConfigVersion.cmake
  ${CMAKE_CURRENT_LIST_DIR}/MerlfitFixOIIO.cmake
  DESTINATION ${MERLFIT_INSTALL_CMAKEDIR})

merlfit_relative_path(MERLFIT_PC_TO_PREFIX ${CMAKE_INSTALL_LIBDIR}/pkgconfig .)
configure_file(${CMAKE_CURRENT_LIST_DIR}/merlfit.pc.in ${CMAKE_CURRENT_BINARY_DIR}/merlfit.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/merlfit.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# The samples, buildable against the installed package (samples/CMakeLists.txt
# is also a project of its own).
install(FILES ${PROJECT_SOURCE_DIR}/samples/CMakeLists.txt ${PROJECT_SOURCE_DIR}/samples/api_example.cpp
  ${PROJECT_SOURCE_DIR}/samples/demo.sh ${PROJECT_SOURCE_DIR}/samples/rel_rmse.sh
  DESTINATION ${MERLFIT_INSTALL_DATADIR}/samples)

set(CPACK_PACKAGE_NAME merlfit)
set(CPACK_PACKAGE_VENDOR merlfit)
set(CPACK_PACKAGE_CONTACT "merlfit maintainers <merlfit@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
  "data-driven BRDF estimation from a sphere under a known HDR light probe")
set(CPACK_PACKAGE_DESCRIPTION "merltool (an oiiotool-style command-line tool), the merlfit C++ library
with its CMake and pkg-config files, the merl.imageio OpenImageIO plugin for
MERL BRDF files (OIIO_LIBRARY_PATH=/usr/lib/merlfit/plugins), the bundled
OpenColorIO config and the Python module.")
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# libmerlfit is found by $ORIGIN RUNPATH, which dpkg-shlibdeps is told here.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS_PRIVATE_DIRS ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBDIR})
# Dependencies dpkg-shlibdeps cannot see (the Python module's interpreter and numpy).
get_property(deb_depends GLOBAL PROPERTY MERLFIT_DEB_DEPENDS)
list(JOIN deb_depends ", " CPACK_DEBIAN_PACKAGE_DEPENDS)
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "openimageio-tools")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "libopenimageio-dev, pkg-config, cmake")
set(CPACK_GENERATOR DEB)
include(CPack)
