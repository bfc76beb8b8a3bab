# Runnable examples. In the merlfit tree ctest compiles and runs them; on their
# own (an installed share/merlfit/samples) they are a project built against the
# installed package:
#   cmake -S P/share/merlfit/samples -B build -DCMAKE_PREFIX_PATH=P && cmake --build build
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  cmake_minimum_required(VERSION 3.18)
  project(merlfit_samples LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  find_package(merlfit REQUIRED)
endif()

file(GLOB MERLFIT_SAMPLES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src IN LISTS MERLFIT_SAMPLES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE merlfit::merlfit)
  if(MERLFIT_TEST_ENV)
    add_test(NAME sample.${name} COMMAND ${name})
    set_tests_properties(sample.${name} PROPERTIES ENVIRONMENT "${MERLFIT_TEST_ENV}")
  endif()
endforeach()
