# libFuzzer targets (MERLFIT_FUZZ=ON, clang). ctest runs each for a few
# seconds on its seed corpus (corpus/<target>; new inputs go to the build
# tree, the repository's seeds are only read). For hours (README "What bad
# input gets"):
#   build-fuzz/tests/fuzz/fuzz_merl -max_total_time=14400 build-fuzz/fuzz_corpus/merl tests/fuzz/corpus/merl
set(MERLFIT_FUZZ_SECONDS 5 CACHE STRING "Seconds each fuzz target runs under ctest")
# The merltool parsers are fuzzed from their sources (the tool is not a library).
set(merltool_dir ${PROJECT_SOURCE_DIR}/plugin/merltool)
set(fuzz_args_sources ${merltool_dir}/args.cpp)
set(fuzz_batch_list_sources ${merltool_dir}/args.cpp ${merltool_dir}/batch_list.cpp)
foreach(target merl cache image args batch_list gather)
  add_executable(fuzz_${target} fuzz_${target}.cpp ${fuzz_${target}_sources})
  target_link_libraries(fuzz_${target} PRIVATE merlfit::merlfit)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_include_directories(fuzz_${target} PRIVATE ${PROJECT_SOURCE_DIR}/lib/src ${merltool_dir})
  set(work ${CMAKE_BINARY_DIR}/fuzz_corpus/${target})
  add_test(NAME fuzz.${target}
    COMMAND ${CMAKE_COMMAND} -E env ${MERLFIT_TEST_ENV} "TMPDIR=${CMAKE_CURRENT_BINARY_DIR}"
            sh -c "mkdir -p '${work}' && exec \"$0\" -max_total_time=${MERLFIT_FUZZ_SECONDS} -timeout=10 -print_final_stats=1 '${work}' '${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target}'"
            $<TARGET_FILE:fuzz_${target}>)
  set_tests_properties(fuzz.${target} PROPERTIES LABELS fuzz)
endforeach()
