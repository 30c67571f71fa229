# The host libraries, bottom to top. Each layer links only the layers below it:
#
#   tillsim           the program (main.cpp): command line, signal handlers
#   tillsim_run       run driver, info, bench, VTK output
#   tillsim_backends  make_backend(): the CPU backend, or CUDA when compiled in and usable
#   tillsim_cuda      the CUDA backend (cuda/, only with TILLSIM_CUDA)
#   tillsim_mpi       the decomposed CPU backend over MPI ranks (src/mpi/)
#   tillsim_cpu       the CPU backend, the reference watchdog scan
#   tillsim_mpi       collective snapshot I/O under MPI (mpi/, only with TILLSIM_HAVE_MPI)
#   tillsim_model     state, file format, validation, time step, fluid helpers, host grain staging
#
# The physics (include/tillsim/physics/) is header-only and shared by every layer.

add_library(tillsim_model STATIC
  atomic_file.cpp
  section_table.cpp
  state.cpp
  format.cpp
  section_names.cpp
  validate.cpp
  timestep.cpp
  stop_criterion.cpp
  limits.cpp
  fluid.cpp
  contact_load.cpp
  cell_grid.cpp
  grain_pairs.cpp
  packing_column.cpp
  exact_sum.cpp
  grain_sums.cpp
  grain_storage.cpp
  schema.cpp
  backend_options.cpp
)
target_include_directories(tillsim_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tillsim_model PUBLIC tillsim_options ZLIB::ZLIB)

add_library(tillsim_cpu STATIC
  cpu_backend.cpp
  cpu_stages.cpp
  watchdog.cpp
  backend_files.cpp
  backend_sums.cpp
)
target_link_libraries(tillsim_cpu PUBLIC tillsim_model OpenMP::OpenMP_CXX)

if(TILLSIM_HAVE_CUDA)
  add_subdirectory(${PROJECT_SOURCE_DIR}/cuda ${PROJECT_BINARY_DIR}/cuda)
endif()

add_subdirectory(mpi)  # tillsim_mpi: the decomposition over MPI ranks, collective snapshot I/O

add_library(tillsim_backends STATIC backend_factory.cpp)
target_link_libraries(tillsim_backends PUBLIC tillsim_cpu tillsim_mpi)
if(TILLSIM_HAVE_CUDA)
  target_link_libraries(tillsim_backends PUBLIC tillsim_cuda)
  target_compile_definitions(tillsim_backends PUBLIC TILLSIM_HAVE_CUDA=1)
endif()

add_library(tillsim_run STATIC
  driver.cpp
  run/ensemble.cpp
  run/input_list.cpp
  run/output_lock.cpp
  run/output_schedule.cpp
  run/progress.cpp
  run/run.cpp
  run/run_log.cpp
  run/run_outputs.cpp
  run/run_setup.cpp
  run/snapshot_writer.cpp
  run/status_file.cpp
  run/stop_rules.cpp
  run/watchdog_guard.cpp
  info.cpp
  output_dir.cpp
  bench.cpp
  pvd_series.cpp
  vtk_series.cpp
  vtk_convert.cpp
  vtk_fluid.cpp
)
target_link_libraries(tillsim_run PUBLIC tillsim_backends)
# VTK is used only by vtk_writer.cpp and pvd_xml.cpp (host files, never seen by nvcc).
if(TILLSIM_HAVE_VTK)
  target_sources(tillsim_run PRIVATE vtk_writer.cpp pvd_xml.cpp)
  target_link_libraries(tillsim_run PRIVATE VTK::CommonCore VTK::CommonDataModel VTK::IOCore VTK::IOXML)
  vtk_module_autoinit(TARGETS tillsim_run MODULES VTK::CommonCore VTK::CommonDataModel VTK::IOXML)
else()
  target_sources(tillsim_run PRIVATE vtk_unavailable.cpp)
endif()

# Everything below the program, for the tests and tools.
add_library(tillsim_core INTERFACE)
target_link_libraries(tillsim_core INTERFACE tillsim_run)

add_executable(tillsim main.cpp backend_flags.cpp)
target_link_libraries(tillsim PRIVATE tillsim_run CLI11::CLI11)
target_include_directories(tillsim PRIVATE ${PROJECT_BINARY_DIR}/generated)  # tillsim/version.h
set_target_properties(tillsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
