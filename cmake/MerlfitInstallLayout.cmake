# MerlfitInstallLayout: where each part of merlfit goes under the install prefix
# (GNUInstallDirs), and the RUNPATHs that keep a prefix working after a move.
#
#   include(MerlfitInstallLayout)
#   merlfit_relative_path(rel ${CMAKE_INSTALL_BINDIR} ${CMAKE_INSTALL_LIBDIR})  # "../lib"
#   merlfit_install_rpath(merltool ${CMAKE_INSTALL_BINDIR})  # RUNPATH $ORIGIN/../lib
#
# Every folder is relative to the prefix, so `cmake --install BUILD --prefix P`
# and a copy of P elsewhere both work: binaries find the library through
# $ORIGIN and the library finds its data relative to its own file. The build
# tree mirrors the same lib/ -> share/merlfit relation for the library.

include(GNUInstallDirs)

set(MERLFIT_INSTALL_DATADIR ${CMAKE_INSTALL_DATADIR}/merlfit)
set(MERLFIT_INSTALL_CMAKEDIR ${CMAKE_INSTALL_LIBDIR}/cmake/merlfit)
set(MERLFIT_INSTALL_PLUGINDIR ${CMAKE_INSTALL_LIBDIR}/merlfit/plugins CACHE STRING
    "Folder of merl.imageio.so under the prefix (name it in OIIO_LIBRARY_PATH)")
# Debian's python3 searches <prefix>/lib/python3/dist-packages.
set(MERLFIT_INSTALL_PYTHONDIR lib/python3/dist-packages CACHE STRING
    "Folder of the Python module under the prefix (put it on PYTHONPATH)")

foreach(dir CMAKE_INSTALL_BINDIR CMAKE_INSTALL_LIBDIR CMAKE_INSTALL_INCLUDEDIR
            CMAKE_INSTALL_DATADIR MERLFIT_INSTALL_PLUGINDIR MERLFIT_INSTALL_PYTHONDIR)
  if(IS_ABSOLUTE "${${dir}}")
    message(FATAL_ERROR "${dir}=${${dir}}: merlfit installs relocatably, folders must be relative to the prefix")
  endif()
endforeach()

# Path from prefix-relative folder `from` to prefix-relative folder `to`.
function(merlfit_relative_path out from to)
  file(RELATIVE_PATH rel "/prefix/${from}" "/prefix/${to}")
  string(REGEX REPLACE "/$" "" rel "${rel}")
  if(rel STREQUAL "")
    set(rel ".")
  endif()
  set(${out} "${rel}" PARENT_SCOPE)
endfunction()

# Installed `target`, living in prefix-relative folder `dir`, finds libmerlfit
# through $ORIGIN.
function(merlfit_install_rpath target dir)
  merlfit_relative_path(rel "${dir}" "${CMAKE_INSTALL_LIBDIR}")
  set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/${rel}")
endfunction()
