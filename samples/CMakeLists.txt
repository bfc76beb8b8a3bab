# Runnable examples, compiled and run by ctest.
file(GLOB MERLFIT_SAMPLES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src IN LISTS MERLFIT_SAMPLES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE merlfit::merlfit)
  add_test(NAME sample.${name} COMMAND ${name})
  set_tests_properties(sample.${name} PROPERTIES ENVIRONMENT "${MERLFIT_TEST_ENV}")
endforeach()
