# MerlfitFixOIIO: strips include directories that do not exist from the
# OpenImageIO targets (Debian 12 lists /usr/include/opencv4 even without
# OpenCV, and CMake refuses such a target). Used after find_package(OpenImageIO)
# by the build and by the installed merlfitConfig.cmake.
#
#   find_package(OpenImageIO CONFIG REQUIRED)
#   include(MerlfitFixOIIO)

function(_merlfit_strip_missing_includes target)
  get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT dirs)
    return()
  endif()
  set(kept "")
  foreach(d IN LISTS dirs)
    if(d MATCHES "^\\$<" OR EXISTS "${d}")
      list(APPEND kept "${d}")
    endif()
  endforeach()
  set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
endfunction()

foreach(t OpenImageIO::OpenImageIO OpenImageIO::OpenImageIO_Util)
  if(TARGET ${t})
    _merlfit_strip_missing_includes(${t})
  endif()
endforeach()
