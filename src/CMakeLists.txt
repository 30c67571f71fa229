add_library(tillsim_core STATIC
  backend_common.cpp
  backend_options.cpp
  bench.cpp
  driver.cpp
  stop_criterion.cpp
  contact_load.cpp
  fluid.cpp
  format.cpp
  validate.cpp
  watchdog.cpp
  limits.cpp
  info.cpp
  timestep.cpp
  cpu_backend.cpp
  grain_storage.cpp
  state.cpp
)
target_include_directories(tillsim_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tillsim_core PUBLIC tillsim_options OpenMP::OpenMP_CXX ZLIB::ZLIB)
if(TILLSIM_HAVE_CUDA)
  target_link_libraries(tillsim_core PUBLIC tillsim_cuda)
  target_compile_definitions(tillsim_core PUBLIC TILLSIM_HAVE_CUDA=1)
endif()

# VTK output: the VTK library is used only by vtk_writer.cpp (a host file, never seen by nvcc).
target_sources(tillsim_core PRIVATE pvd_series.cpp vtk_series.cpp vtk_convert.cpp vtk_fluid.cpp)
if(TILLSIM_HAVE_VTK)
  target_sources(tillsim_core PRIVATE vtk_writer.cpp)
  target_link_libraries(tillsim_core PRIVATE VTK::CommonCore VTK::CommonDataModel VTK::IOCore VTK::IOXML)
  vtk_module_autoinit(TARGETS tillsim_core MODULES VTK::CommonCore VTK::CommonDataModel VTK::IOXML)
else()
  target_sources(tillsim_core PRIVATE vtk_unavailable.cpp)
endif()

add_executable(tillsim main.cpp backend_flags.cpp)
target_link_libraries(tillsim PRIVATE tillsim_core CLI11::CLI11)
set_target_properties(tillsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
