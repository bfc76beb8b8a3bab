# Test environment of a sanitized build (MERLFIT_SANITIZE or MERLFIT_FUZZ).
# Debian's oiiotool, iinfo, idiff and python3 are not built with ASan: to load
# the sanitized plugin or Python module they must load the ASan runtime first
# (LD_PRELOAD), or ASan stops them ("runtime does not come first"). Wrappers of
# those names, first on the tests' PATH, do that (libstdc++ too: preloaded
# into python3, which lacks it, ASan finds no __cxa_throw and stops at the
# first C++ exception).
# Usage: include(MerlfitSanitize) once MERLFIT_TEST_ENV is set; appends to it
# and sets MERLFIT_SANITIZE_ENV (the part the install cases need too).
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-runtime-dir
                  OUTPUT_VARIABLE _rt_dir OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(MERLFIT_ASAN_RUNTIME ${_rt_dir}/libclang_rt.asan-${CMAKE_SYSTEM_PROCESSOR}.so)
else()
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so
                  OUTPUT_VARIABLE MERLFIT_ASAN_RUNTIME OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
if(NOT EXISTS "${MERLFIT_ASAN_RUNTIME}")
  message(FATAL_ERROR "MERLFIT_SANITIZE: no ASan runtime found (${MERLFIT_ASAN_RUNTIME})")
endif()

set(_wrap_dir ${CMAKE_BINARY_DIR}/asan-preload)
foreach(tool oiiotool iinfo idiff python3)
  find_program(_real_${tool} ${tool} PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT _real_${tool})
    continue()
  endif()
  # Leaks are not checked there: they would be the Debian tool's; our code's
  # are checked in our own programs (merltool, the tests, the fuzz targets).
  file(WRITE ${_wrap_dir}.tmp/${tool}
    "#!/bin/sh\n"
    "# ${tool} with the ASan runtime loaded first (MerlfitSanitize.cmake).\n"
    "LD_PRELOAD=\"${MERLFIT_ASAN_RUNTIME}:libstdc++.so.6\${LD_PRELOAD:+:\$LD_PRELOAD}\" \\\n"
    "ASAN_OPTIONS=\"\${ASAN_OPTIONS:+\$ASAN_OPTIONS:}detect_leaks=0\" \\\n"
    "  exec ${_real_${tool}} \"\$@\"\n")
  file(COPY ${_wrap_dir}.tmp/${tool} DESTINATION ${_wrap_dir}
       FILE_PERMISSIONS OWNER_READ OWNER_WRITE OWNER_EXECUTE GROUP_READ GROUP_EXECUTE
                        WORLD_READ WORLD_EXECUTE)
endforeach()

# Halt with a stack at the first report. MERLFIT_SANITIZED (what to preload)
# lets a case skip what ASan cannot run (an address-space limit below its
# shadow memory) and run a program built without ASan against the library.
set(MERLFIT_SANITIZE_ENV
  "MERLFIT_WRAP_PATH=${_wrap_dir}"
  "MERLFIT_SANITIZED=${MERLFIT_ASAN_RUNTIME}:libstdc++.so.6"
  "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
list(APPEND MERLFIT_TEST_ENV ${MERLFIT_SANITIZE_ENV} "PATH=${_wrap_dir}:$ENV{PATH}")
