# Sanitizers and fuzzing, both off by default; the `asan` preset turns both on with clang.
#   TILLSIM_SANITIZE: AddressSanitizer + UndefinedBehaviorSanitizer on every tillsim target.
#   TILLSIM_FUZZ: the libFuzzer harness tests/fuzz/fuzz_format and its bounded ctest run (needs a
#                 compiler with -fsanitize=fuzzer, i.e. clang; refused with a message otherwise).
option(TILLSIM_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(TILLSIM_FUZZ "Build the libFuzzer harness of the file reader (clang)" OFF)
# Long test cases (label "soak", e.g. FormatMutationsSoak.*: tens of minutes) are registered only on
# request, so that a plain `ctest` stays short; run them with ctest -L soak.
option(TILLSIM_SOAK_TESTS "Register the soak test cases (ctest label soak)" OFF)
set(TILLSIM_FUZZ_SECONDS "45" CACHE STRING "Length of the bounded fuzz run of the test suite, s")

if(TILLSIM_SANITIZE)
  set(_san -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_compile_options(tillsim_options INTERFACE $<$<COMPILE_LANGUAGE:CXX>:${_san}>)
  target_link_options(tillsim_options INTERFACE $<$<LINK_LANGUAGE:CXX>:${_san}>)
  message(STATUS "tillsim: AddressSanitizer + UndefinedBehaviorSanitizer ON")
endif()

if(TILLSIM_FUZZ)
  include(CheckCXXSourceCompiles)
  set(CMAKE_REQUIRED_FLAGS "-fsanitize=fuzzer")
  set(CMAKE_REQUIRED_LINK_OPTIONS "-fsanitize=fuzzer")
  check_cxx_source_compiles(
    "#include <cstdint>\n#include <cstddef>\nextern \"C\" int LLVMFuzzerTestOneInput(const uint8_t*, size_t) { return 0; }"
    TILLSIM_HAVE_LIBFUZZER)
  unset(CMAKE_REQUIRED_FLAGS)
  unset(CMAKE_REQUIRED_LINK_OPTIONS)
  if(NOT TILLSIM_HAVE_LIBFUZZER)
    message(FATAL_ERROR "TILLSIM_FUZZ=ON needs a compiler with -fsanitize=fuzzer (clang and libclang-rt-14-dev "
                        "on Debian 12): configure with -DCMAKE_CXX_COMPILER=clang++, or use the asan preset")
  endif()
  # Coverage feedback from the library code the harness calls.
  target_compile_options(tillsim_options INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-fsanitize=fuzzer-no-link>)
  message(STATUS "tillsim: libFuzzer harness ON (${TILLSIM_FUZZ_SECONDS} s bounded run in ctest)")
endif()
