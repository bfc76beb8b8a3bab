# MerlfitDependencies: finds the Debian 12 packages merlfit builds on and
# repairs their broken CMake exports in one place.
#
#   include(MerlfitDependencies)
#   target_link_libraries(x PRIVATE OpenImageIO::OpenImageIO PkgConfig::OCIO
#                         Eigen3::Eigen PkgConfig::XXHASH nlohmann_json::nlohmann_json)
#
# Fix-ups:
# - OpenImageIO::OpenImageIO lists /usr/include/opencv4, which does not exist on
#   a machine without OpenCV: missing include directories are stripped.
# - OpenColorIO's CMake config is broken on Debian 12: pkg-config is used.
# - xxHash ships only a pkg-config file.

find_package(PkgConfig REQUIRED)
find_package(OpenImageIO CONFIG REQUIRED)
find_package(Eigen3 3.3 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(OCIO REQUIRED IMPORTED_TARGET OpenColorIO)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)

include(${CMAKE_CURRENT_LIST_DIR}/MerlfitFixOIIO.cmake)

if(MERLFIT_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()
