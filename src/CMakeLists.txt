add_library(tillsim_core STATIC
  backend_common.cpp
  bench.cpp
  driver.cpp
  fluid.cpp
  format.cpp
  validate.cpp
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

add_executable(tillsim main.cpp)
target_link_libraries(tillsim PRIVATE tillsim_core CLI11::CLI11)
set_target_properties(tillsim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
