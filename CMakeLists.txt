cmake_minimum_required(VERSION 3.18)
project(merlfit VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# x86-64-v3 (AVX2, FMA) by default: -march=native enables AVX-512 on these CPUs,
# which is slower here and not portable to the CI machine.
option(MERLFIT_NATIVE "Compile with -march=native" OFF)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  if(MERLFIT_NATIVE)
    add_compile_options(-march=native)
  else()
    add_compile_options(-march=x86-64-v3)
  endif()
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

option(MERLFIT_BUILD_TESTS "Build the tests" ON)

# AddressSanitizer + UndefinedBehaviorSanitizer, stopping at the first UBSan
# report (README "What bad input gets" has the commands).
option(MERLFIT_SANITIZE "Build with ASan and UBSan (halt on the first error)" OFF)
# libFuzzer targets of tests/fuzz: need clang; on by default with clang.
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  set(_merlfit_fuzz_default ON)
else()
  set(_merlfit_fuzz_default OFF)
endif()
option(MERLFIT_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only; implies MERLFIT_SANITIZE)"
       ${_merlfit_fuzz_default})
if(MERLFIT_FUZZ AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "MERLFIT_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++-14")
endif()
if(MERLFIT_SANITIZE OR MERLFIT_FUZZ)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MERLFIT_FUZZ)
  # Coverage for the fuzzer in every object; the fuzz targets link libFuzzer.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(MerlfitDependencies)
# Installed layout (GNUInstallDirs), mirrored in the build tree, and the
# $ORIGIN-relative RUNPATHs that keep a prefix working after it is moved.
include(MerlfitInstallLayout)

# The bundled OCIO config, used by the tests; the library itself finds its copy
# relative to its own file (share/merlfit/ocio_configs beside lib/).
set(MERLFIT_OCIO_CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/ocio_configs/merlfit.ocio)

add_subdirectory(lib)
add_subdirectory(plugin)
include(MerlfitPackage)
if(MERLFIT_BUILD_TESTS)
  enable_testing()
  # Environment of every test: the bundled config, the built plugin, quiet OIIO.
  set(MERLFIT_TEST_ENV
    "OCIO=${MERLFIT_OCIO_CONFIG}"
    "OIIO_LIBRARY_PATH=$<TARGET_FILE_DIR:merl.imageio>"
    "OPENIMAGEIO_DEBUG=0"
    "MERLFIT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    "MERLTOOL=$<TARGET_FILE:merltool>"
    "MERLFIT_CACHE=${CMAKE_BINARY_DIR}/test_cache")
  if(MERLFIT_SANITIZE OR MERLFIT_FUZZ)
    include(MerlfitSanitize) # LD_PRELOAD wrappers of Debian's tools
  endif()
  add_subdirectory(tests)
  add_subdirectory(samples)
endif()

