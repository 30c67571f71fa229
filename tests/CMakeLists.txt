# GoogleTest suites. Add a suite with tillsim_add_test(test_name): builds tests/test_name.cpp.

find_package(GTest CONFIG QUIET)
if(NOT GTest_FOUND)
  find_package(GTest QUIET)
endif()
if(NOT TARGET GTest::gtest_main)
  set(_tillsim_gtest_src "${PROJECT_SOURCE_DIR}/.third_party/googletest")
  if(EXISTS "${_tillsim_gtest_src}/CMakeLists.txt")
    # Machines without a GoogleTest package carry Debian's /usr/src/googletest here.
    set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
    set(CMAKE_POLICY_VERSION_MINIMUM 3.5)  # CMake 4.x: accept googletest's old minimum
    set(BUILD_GMOCK OFF CACHE BOOL "" FORCE)
    add_subdirectory("${_tillsim_gtest_src}" "${CMAKE_BINARY_DIR}/third_party/googletest" EXCLUDE_FROM_ALL SYSTEM)
  else()
    message(FATAL_ERROR "GoogleTest not found: install libgtest-dev (Debian) or set GTest_DIR, "
                        "or configure with -DTILLSIM_BUILD_TESTS=OFF")
  endif()
endif()

include(GoogleTest)

# Test systems are small: OpenMP threads cost more than they give, and under `ctest -j` on two
# cores they oversubscribe. Tests that need several threads set them themselves.
set(TILLSIM_TEST_OMP_THREADS "1" CACHE STRING "OMP_NUM_THREADS of each test process")

# tillsim_add_test(name [LABEL label] [GPU_CASES filter] [SOAK_CASES filter]): tests/name.cpp linked
# to the engine, cases registered with ctest. PRE_TEST discovery lists the cases when ctest runs, so
# building never runs a test binary. LABEL labels every case of the binary; GPU_CASES (a
# --gtest_filter pattern) picks the cases that run on the CUDA backend, which get the label
# "gpu-backend"; SOAK_CASES picks long cases, registered only with TILLSIM_SOAK_TESTS=ON and
# labelled "soak" (the test presets leave that label out).
# GPU labels: "gpu" for the binaries that test the CUDA backend only (they skip without a GPU),
# "gpu-backend" for the CUDA cases of the suites that run every backend. `ctest -L gpu` (a regular
# expression) runs both, `ctest -L '^gpu$'` the GPU-only binaries, `ctest -LE gpu` the CPU cases.
function(tillsim_add_test name)
  cmake_parse_arguments(arg "" "LABEL;GPU_CASES;SOAK_CASES" "" ${ARGN})
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE tillsim_core GTest::gtest_main)
  set(discover ${name} DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60)
  set(props ENVIRONMENT "OMP_NUM_THREADS=${TILLSIM_TEST_OMP_THREADS}")
  if(arg_GPU_CASES)  # the CUDA cases labelled, the others not
    gtest_discover_tests(${discover} TEST_FILTER "${arg_GPU_CASES}" PROPERTIES ${props} LABELS gpu-backend)
    gtest_discover_tests(${discover} TEST_FILTER "-${arg_GPU_CASES}" PROPERTIES ${props})
  elseif(arg_SOAK_CASES)
    if(TILLSIM_SOAK_TESTS)
      gtest_discover_tests(${discover} TEST_FILTER "${arg_SOAK_CASES}" PROPERTIES ${props} LABELS soak TIMEOUT 7200)
    endif()
    gtest_discover_tests(${discover} TEST_FILTER "-${arg_SOAK_CASES}" PROPERTIES ${props})
  else()
    if(arg_LABEL)
      list(APPEND props LABELS "${arg_LABEL}")
    endif()
    gtest_discover_tests(${discover} PROPERTIES ${props})
  endif()
endfunction()

# The CUDA-instantiated cases of the backend-parametrised suites (parameter "cuda" or "cuda:GATHER").
set(TILLSIM_CUDA_CASES "*/cuda:*/cuda_*")

tillsim_add_test(test_contact_law)
tillsim_add_test(test_contact_lanes)
tillsim_add_test(test_history_column)
tillsim_add_test(test_cell_grid)
tillsim_add_test(test_collision)
tillsim_add_test(test_resting_grain)
tillsim_add_test(test_top_wall)
tillsim_add_test(test_restart)
tillsim_add_test(test_backend_conformance GPU_CASES "${TILLSIM_CUDA_CASES}")
tillsim_add_test(test_format)
tillsim_add_test(test_atomic_file)
tillsim_add_test(test_grain_pairs)
tillsim_add_test(test_clock_rule)
tillsim_add_test(test_stop_criterion)
tillsim_add_test(test_fluid_dilation)
tillsim_add_test(test_snapshot_schedule)
tillsim_add_test(test_run_parts)
tillsim_add_test(test_run_log)
tillsim_add_test(test_run_safety)
tillsim_add_test(test_ensemble GPU_CASES "*/cuda")
tillsim_add_test(test_neighbour_walk)
tillsim_add_test(test_packing_column)
tillsim_add_test(test_exact_sum)
tillsim_add_test(test_bench)
tillsim_add_test(test_backend_options)
tillsim_add_test(test_verlet_list)

# Format versions: the version-2 section-table checksum, the committed version-1 file (tests/fixtures/)
# and the warning of `tillsim info` for a near-miss section name.
tillsim_add_test(test_format_versions)
target_compile_definitions(test_format_versions PRIVATE TILLSIM_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
                                                        TILLSIM_BIN="$<TARGET_FILE:tillsim>")
add_dependencies(test_format_versions tillsim)
# The reader's mutation corpus: `tillsim info` on many damaged variants of a valid file (a few
# seconds in CI; FormatMutationsSoak.* many more: -DTILLSIM_SOAK_TESTS=ON, then ctest -L soak).
tillsim_add_test(test_format_mutations SOAK_CASES "FormatMutationsSoak.*")
target_compile_definitions(test_format_mutations PRIVATE TILLSIM_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures"
                                                         TILLSIM_BIN="$<TARGET_FILE:tillsim>")
add_dependencies(test_format_mutations tillsim)

# format_roundtrip_tool IN OUT (read_state + write_state) for the C++ <-> Python round trip;
# python/tests/test_format.py finds it through TILLSIM_FORMAT_TOOL.
add_executable(format_roundtrip_tool format_roundtrip_tool.cpp)
target_link_libraries(format_roundtrip_tool PRIVATE tillsim_core)
tillsim_add_test(test_cuda_parity LABEL gpu)  # CPU-GPU parity of the grain step (skips without a GPU)
tillsim_add_test(test_cuda_fluid_parity LABEL gpu)  # CPU-GPU parity of the fluid stage (skips without a GPU)
tillsim_add_test(test_fluid GPU_CASES "${TILLSIM_CUDA_CASES}")
find_package(Eigen3 QUIET NO_MODULE)
if(TARGET Eigen3::Eigen)  # host-side reference solve of the fluid system
  target_link_libraries(test_fluid PRIVATE Eigen3::Eigen)
  target_compile_definitions(test_fluid PRIVATE TILLSIM_TEST_HAVE_EIGEN=1)
endif()

# VTK output (only where CMake found VTK): test_vtk reads every written file back with VTK's readers;
# vtk_bench_tool times one frame of 1e6 grains and prints compressed vs uncompressed sizes.
if(TILLSIM_HAVE_VTK)
  tillsim_add_test(test_vtk)
  target_link_libraries(test_vtk PRIVATE VTK::CommonCore VTK::CommonDataModel VTK::IOXML)
  add_executable(vtk_bench_tool vtk_bench_tool.cpp)
  target_link_libraries(vtk_bench_tool PRIVATE tillsim_core)
endif()

# Reliability: the validation table runs the program itself; the watchdog and memory limits; the
# fuzz regressions replayed by the ordinary build (tests/fuzz/).
tillsim_add_test(test_validation_table)
target_compile_definitions(test_validation_table PRIVATE TILLSIM_BIN="$<TARGET_FILE:tillsim>")
add_dependencies(test_validation_table tillsim)
tillsim_add_test(test_input_contract)  # the program's one-line errors for files, options and limits
target_compile_definitions(test_input_contract PRIVATE TILLSIM_BIN="$<TARGET_FILE:tillsim>")
add_dependencies(test_input_contract tillsim)
tillsim_add_test(test_watchdog GPU_CASES "Watchdog.EveryBackendFindsTheSameProblems")  # CPU and CUDA in one case
tillsim_add_test(test_fuzz_regressions)
# The decomposition over MPI ranks: the slab bookkeeping; the program under mpiexec on 2 and 3
# ranks against one rank, byte for byte (label mpi; --oversubscribe for two cores,
# --allow-run-as-root for CI, and ranks that yield the core while they wait, as on a shared
# machine they must: a busy-waiting rank there slows the run several times).
tillsim_add_test(test_slab_layout)
tillsim_add_test(test_mpi_launch)
target_compile_definitions(test_mpi_launch PRIVATE TILLSIM_BIN="$<TARGET_FILE:tillsim>")
add_dependencies(test_mpi_launch tillsim)
if(TILLSIM_HAVE_MPI)
  tillsim_add_test(test_mpi_decomposition LABEL mpi)
  string(JOIN " " _tillsim_mpi_pre ${MPIEXEC_PREFLAGS} --oversubscribe --allow-run-as-root --mca mpi_yield_when_idle 1)
  target_compile_definitions(test_mpi_decomposition PRIVATE TILLSIM_BIN="$<TARGET_FILE:tillsim>"
    TILLSIM_MPIEXEC="${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG}" TILLSIM_MPIEXEC_PREFLAGS="${_tillsim_mpi_pre}")
  add_dependencies(test_mpi_decomposition tillsim)
endif()
target_compile_definitions(test_fuzz_regressions PRIVATE TILLSIM_FUZZ_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fuzz")
if(TILLSIM_FUZZ)
  add_subdirectory(fuzz)
endif()

# Collective snapshot I/O under MPI (only with TILLSIM_HAVE_MPI): one binary, run by mpiexec on 1,
# 2 and 3 ranks (--allow-run-as-root: CI runs as root; --oversubscribe: more ranks than cores).
if(TILLSIM_HAVE_MPI)
  add_executable(test_mpi_snapshot mpi/test_mpi_snapshot.cpp)
  target_include_directories(test_mpi_snapshot PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src/mpi)
  target_link_libraries(test_mpi_snapshot PRIVATE tillsim_mpi GTest::gtest)
  foreach(np 1 2 3)
    add_test(NAME mpi_snapshot_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${MPIEXEC_PREFLAGS} --oversubscribe
                     --allow-run-as-root $<TARGET_FILE:test_mpi_snapshot> ${MPIEXEC_POSTFLAGS})
    set_tests_properties(mpi_snapshot_np${np} PROPERTIES LABELS mpi TIMEOUT 60 ENVIRONMENT "OMP_NUM_THREADS=1")
  endforeach()
  # The run's snapshot writer over the decomposed backend: rank 0 runs the tests, the others serve.
  add_executable(test_decomposed_snapshot mpi/test_decomposed_snapshot.cpp)
  target_include_directories(test_decomposed_snapshot PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(test_decomposed_snapshot PRIVATE tillsim_core GTest::gtest)
  foreach(np 2 3)
    add_test(NAME decomposed_snapshot_np${np}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${np} ${MPIEXEC_PREFLAGS} --oversubscribe
                     --allow-run-as-root --mca mpi_yield_when_idle 1 $<TARGET_FILE:test_decomposed_snapshot>
                     ${MPIEXEC_POSTFLAGS})
    set_tests_properties(decomposed_snapshot_np${np} PROPERTIES LABELS mpi TIMEOUT 60 ENVIRONMENT "OMP_NUM_THREADS=1")
  endforeach()
  # 2 x 2 bricks and 4 x 1 slabs: only the tests of the cells each rank holds and of its neighbours.
  add_test(NAME decomposed_snapshot_np4
           COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 4 ${MPIEXEC_PREFLAGS} --oversubscribe
                   --allow-run-as-root --mca mpi_yield_when_idle 1 $<TARGET_FILE:test_decomposed_snapshot>
                   --gtest_filter=*HoldsTheFluidCells*:*GoToTheNeighboursOnly* ${MPIEXEC_POSTFLAGS})
  set_tests_properties(decomposed_snapshot_np4 PROPERTIES LABELS mpi TIMEOUT 60 ENVIRONMENT "OMP_NUM_THREADS=1")
endif()
