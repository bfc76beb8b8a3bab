# Benchmarks and reports: every tests/bench/*.cpp is a program (not a test);
# they print figures and are run by hand (see the README).
file(GLOB MERLFIT_BENCHES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src IN LISTS MERLFIT_BENCHES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE merlfit::merlfit merlfit_test_support nlohmann_json::nlohmann_json Threads::Threads)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/lib/src) # private units
  target_compile_definitions(${name} PRIVATE MERLFIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()

# The error-against-time report in its quick mode doubles as a test: it fails
# when a stage fails or a measured error is not finite.
if(TARGET report_tradeoffs)
  add_test(NAME report.quick
    COMMAND report_tradeoffs --quick --out ${CMAKE_CURRENT_BINARY_DIR}/report_quick)
  set_tests_properties(report.quick PROPERTIES ENVIRONMENT "${MERLFIT_TEST_ENV}" LABELS report)
endif()
