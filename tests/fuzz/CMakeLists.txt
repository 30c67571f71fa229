# libFuzzer harness (TILLSIM_FUZZ, clang): fuzz_format and a bounded run registered with ctest.
add_executable(fuzz_format fuzz_format.cpp)
target_link_libraries(fuzz_format PRIVATE tillsim_core)
target_compile_options(fuzz_format PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_format PRIVATE -fsanitize=fuzzer)
add_test(NAME fuzz_format_bounded
         COMMAND ${CMAKE_COMMAND} -DFUZZER=$<TARGET_FILE:fuzz_format> -DCORPUS=${CMAKE_CURRENT_SOURCE_DIR}/corpus
                 -DWORK=${CMAKE_CURRENT_BINARY_DIR}/run -DSECONDS=${TILLSIM_FUZZ_SECONDS}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.cmake)
set_tests_properties(fuzz_format_bounded PROPERTIES TIMEOUT 300 ENVIRONMENT "OMP_NUM_THREADS=1")
