# One .cpp per concern under src/ (private headers beside them); the public
# headers of include/merlfit/ group the concerns by what a user touches.
file(GLOB MERLFIT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(merlfit SHARED ${MERLFIT_SOURCES})
add_library(merlfit::merlfit ALIAS merlfit)
# 0.x: every minor version may change the ABI, so the SONAME carries both.
set(MERLFIT_SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
set_target_properties(merlfit PROPERTIES
  VERSION ${PROJECT_VERSION}
  SOVERSION ${MERLFIT_SOVERSION}
  # The build tree mirrors the install layout, so the library finds its data
  # (share/merlfit beside lib/) the same way in both.
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBDIR})
target_include_directories(merlfit PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
merlfit_relative_path(MERLFIT_DATA_FROM_LIB ${CMAKE_INSTALL_LIBDIR} ${MERLFIT_INSTALL_DATADIR})
target_compile_definitions(merlfit PRIVATE
  MERLFIT_VERSION="${PROJECT_VERSION}"
  MERLFIT_DATA_FROM_LIB="${MERLFIT_DATA_FROM_LIB}")
target_link_libraries(merlfit
  PUBLIC OpenImageIO::OpenImageIO
  PRIVATE PkgConfig::OCIO Eigen3::Eigen PkgConfig::XXHASH Threads::Threads ${CMAKE_DL_LIBS})

# The bundled config where the built library looks for it.
foreach(f merlfit.ocio README.md)
  configure_file(${PROJECT_SOURCE_DIR}/ocio_configs/${f}
    ${CMAKE_BINARY_DIR}/${MERLFIT_INSTALL_DATADIR}/ocio_configs/${f} COPYONLY)
endforeach()

install(TARGETS merlfit EXPORT merlfitTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/merlfit DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES ${PROJECT_SOURCE_DIR}/ocio_configs/merlfit.ocio ${PROJECT_SOURCE_DIR}/ocio_configs/README.md
  DESTINATION ${MERLFIT_INSTALL_DATADIR}/ocio_configs)
