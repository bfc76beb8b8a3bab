# Two layers, as in OpenImageIO: unit tests (one GoogleTest program per library
# concern, registered as one ctest each so OIIO loads once per program) and
# end-to-end scripts that run merltool as a user would.
# MERLFIT_TEST_ENV (top-level CMakeLists) points the programs at the bundled
# config and the built plugin.

# tests/support: what the unit tests and benchmarks share (the reference
# renderer, the figures they compare by, seeded noise).
add_library(merlfit_test_support STATIC support/stats.cpp support/reference_render.cpp)
target_include_directories(merlfit_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support
                           ${PROJECT_SOURCE_DIR}/lib/src)
target_link_libraries(merlfit_test_support PUBLIC merlfit::merlfit)

file(GLOB MERLFIT_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/test_*.cpp)
foreach(src IN LISTS MERLFIT_UNIT_TESTS)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  # Unit tests may test the library's private units (lib/src/*.h) too.
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/unit
                             ${PROJECT_SOURCE_DIR}/lib/src)
  target_link_libraries(${name} PRIVATE merlfit::merlfit merlfit_test_support GTest::gtest GTest::gtest_main
                        nlohmann_json::nlohmann_json Threads::Threads)
  target_compile_definitions(${name} PRIVATE MERLFIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME unit.${name} COMMAND ${name})
  set_tests_properties(unit.${name} PROPERTIES ENVIRONMENT "${MERLFIT_TEST_ENV}")
endforeach()

# End-to-end: each tests/e2e/*.sh runs in its own scratch directory.
file(GLOB MERLFIT_E2E_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/e2e/*.sh)
list(FILTER MERLFIT_E2E_TESTS EXCLUDE REGEX "/(lib|run_case)\\.sh$")
foreach(script IN LISTS MERLFIT_E2E_TESTS)
  get_filename_component(name ${script} NAME_WE)
  set(work ${CMAKE_CURRENT_BINARY_DIR}/e2e_work/${name})
  add_test(NAME e2e.${name}
    COMMAND ${CMAKE_COMMAND} -E env ${MERLFIT_TEST_ENV} "WORK=${work}"
            bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e/run_case.sh ${script})
  set_tests_properties(e2e.${name} PROPERTIES LABELS e2e)
endforeach()

add_subdirectory(bench)

# Install: a scratch prefix and the Debian package, each used with the build
# tree out of every path (tests/install/*.sh).
set(MERLFIT_INSTALL_CASES installed_prefix debian_package)
if(TARGET merlfit_python)
  list(APPEND MERLFIT_INSTALL_CASES python_module)
endif()
foreach(case IN LISTS MERLFIT_INSTALL_CASES)
  add_test(NAME install.${case}
    COMMAND ${CMAKE_COMMAND} -E env "MERLFIT_BUILD_DIR=${CMAKE_BINARY_DIR}"
            "MERLFIT_SOURCE_DIR=${PROJECT_SOURCE_DIR}" "MERLFIT_PYTHON=$<TARGET_EXISTS:merlfit_python>"
            ${MERLFIT_SANITIZE_ENV}
            bash ${CMAKE_CURRENT_SOURCE_DIR}/install/${case}.sh)
  set_tests_properties(install.${case} PROPERTIES LABELS install)
endforeach()

# The Slurm farm case skips (77) where the daemons cannot start.
set_tests_properties(e2e.slurm_farm PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
if(MERLFIT_FUZZ)
  add_subdirectory(fuzz)
endif()
