# One .cpp per concern under src/, mirroring include/merlfit/.
file(GLOB MERLFIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(merlfit SHARED ${MERLFIT_SOURCES})
add_library(merlfit::merlfit ALIAS merlfit)
target_include_directories(merlfit PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_definitions(merlfit PRIVATE
  MERLFIT_VERSION="${PROJECT_VERSION}"
  MERLFIT_DEFAULT_OCIO_CONFIG="${MERLFIT_OCIO_CONFIG}")
target_link_libraries(merlfit
  PUBLIC OpenImageIO::OpenImageIO
  PRIVATE PkgConfig::OCIO Eigen3::Eigen PkgConfig::XXHASH Threads::Threads)
