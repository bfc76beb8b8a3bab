# The Python module `merlfit` (pybind11, Debian's python3): a door over the
# library like the OIIO plugin. Installed into MERLFIT_INSTALL_PYTHONDIR with
# an $ORIGIN RUNPATH to the library.
# Debian's interpreter (the one python3-numpy and python3-pybind11 belong to),
# not whichever python3 comes first on PATH.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG)
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "merlfit: no Python module (needs python3-dev and pybind11-dev)")
  return()
endif()

file(GLOB MERLFIT_PYTHON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
pybind11_add_module(merlfit_python MODULE ${MERLFIT_PYTHON_SOURCES})
set_target_properties(merlfit_python PROPERTIES OUTPUT_NAME merlfit)
target_link_libraries(merlfit_python PRIVATE merlfit::merlfit)
merlfit_install_rpath(merlfit_python ${MERLFIT_INSTALL_PYTHONDIR})
install(TARGETS merlfit_python LIBRARY DESTINATION ${MERLFIT_INSTALL_PYTHONDIR})
# The module is built for one Python minor version (its ABI tag says which).
math(EXPR next_minor "${Python3_VERSION_MINOR} + 1")
set_property(GLOBAL APPEND PROPERTY MERLFIT_DEB_DEPENDS
  "python3 (>= ${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR})"
  "python3 (<< ${Python3_VERSION_MAJOR}.${next_minor})" python3-numpy)
