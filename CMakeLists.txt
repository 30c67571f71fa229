cmake_minimum_required(VERSION 3.25)
project(tillsim VERSION 0.1.0 LANGUAGES CXX)

# The CUDA backend is built on request (the gpu preset, or AUTO/ON here), and a CUDA build is checked
# on its card by the GPU suites (`ctest -L gpu`: CPU-GPU parity, the CUDA cases of every suite).
set(TILLSIM_CUDA "OFF" CACHE STRING "Build the CUDA backend: OFF (default), ON (the gpu preset) or AUTO (when nvcc is found)")
set_property(CACHE TILLSIM_CUDA PROPERTY STRINGS OFF ON AUTO)
set(TILLSIM_PRECISION "double" CACHE STRING "Floating-point precision of the engine: double or float")
set_property(CACHE TILLSIM_PRECISION PROPERTY STRINGS double float)
option(TILLSIM_BUILD_TESTS "Build the test suite" ON)
option(TILLSIM_WERROR "Treat compiler warnings as errors" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# --- CUDA: a first-class language, enabled when nvcc is found -----------------------------------
set(TILLSIM_HAVE_CUDA OFF)
if(NOT TILLSIM_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      # Turing (7.5) to Hopper (9.0); override with -DCMAKE_CUDA_ARCHITECTURES=native.
      set(CMAKE_CUDA_ARCHITECTURES "75;80;86;89;90")
    endif()
    enable_language(CUDA)
    set(CMAKE_CUDA_STANDARD 17)
    set(CMAKE_CUDA_STANDARD_REQUIRED ON)
    find_package(CUDAToolkit REQUIRED)
    set(TILLSIM_HAVE_CUDA ON)
  elseif(TILLSIM_CUDA STREQUAL "ON")
    message(FATAL_ERROR "TILLSIM_CUDA=ON but no CUDA compiler was found (set CMAKE_CUDA_COMPILER or PATH)")
  endif()
endif()
message(STATUS "tillsim: CUDA backend ${TILLSIM_HAVE_CUDA}, precision ${TILLSIM_PRECISION}")

find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(ZLIB REQUIRED)
# MPI (optional): one simulation decomposed over several processes (docs/parallel.md). Debian's
# libopenmpi-dev; AUTO builds it when found.
set(TILLSIM_MPI "AUTO" CACHE STRING "Build the MPI domain decomposition: AUTO (when MPI is found), ON or OFF")
set_property(CACHE TILLSIM_MPI PROPERTY STRINGS AUTO ON OFF)
set(TILLSIM_HAVE_MPI OFF)
if(NOT TILLSIM_MPI STREQUAL "OFF")
  find_package(MPI COMPONENTS CXX QUIET)
  if(MPI_CXX_FOUND)
    set(TILLSIM_HAVE_MPI ON)
  elseif(TILLSIM_MPI STREQUAL "ON")
    message(FATAL_ERROR "TILLSIM_MPI=ON but no MPI was found: apt-get install libopenmpi-dev openmpi-bin")
  endif()
endif()
message(STATUS "tillsim: MPI decomposition ${TILLSIM_HAVE_MPI}")
# VTK output (optional): Debian's libvtk9-dev. Without it the program builds and `tillsim vtk` /
# `run --vtk` say how to get it. Only the modules the writers need (a bare find_package(VTK) fails
# on Debian 12 on unrelated modules).
find_package(VTK 9 COMPONENTS CommonCore CommonDataModel IOXML QUIET)
set(TILLSIM_HAVE_VTK OFF)
if(VTK_FOUND)
  set(TILLSIM_HAVE_VTK ON)
endif()
if(TILLSIM_HAVE_VTK)
  message(STATUS "tillsim: VTK output ON")
else()
  message(STATUS "tillsim: VTK output OFF (VTK 9 not found or disabled): `tillsim vtk` and `run --vtk` will say "
                 "so; apt-get install libvtk9-dev and reconfigure to have them")
endif()
# CLI11 (header-only): Debian's libcli11-dev; machines without it may carry the headers in
# .third_party/CLI11/include (ignored by git).
find_package(CLI11 CONFIG QUIET)
if(NOT TARGET CLI11::CLI11)
  if(EXISTS ${PROJECT_SOURCE_DIR}/.third_party/CLI11/include/CLI/CLI.hpp)
    add_library(CLI11::CLI11 INTERFACE IMPORTED)
    target_include_directories(CLI11::CLI11 INTERFACE ${PROJECT_SOURCE_DIR}/.third_party/CLI11/include)
  else()
    message(FATAL_ERROR "CLI11 not found: apt-get install libcli11-dev")
  endif()
endif()

# Compile options shared by every tillsim target.
add_library(tillsim_options INTERFACE)
target_include_directories(tillsim_options INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
if(TILLSIM_PRECISION STREQUAL "float")
  target_compile_definitions(tillsim_options INTERFACE TILLSIM_SINGLE_PRECISION=1)
elseif(NOT TILLSIM_PRECISION STREQUAL "double")
  message(FATAL_ERROR "TILLSIM_PRECISION must be double or float, not '${TILLSIM_PRECISION}'")
endif()
# No floating-point contraction: a fused multiply-add rounds `a*b + c*d` differently from
# `c*d + a*b`, which would break the exact antisymmetry of a contact's two history copies and
# CPU-GPU agreement (docs/physics.md).
# -fno-math-errno (sqrt is the instruction alone: no call to set errno for a negative argument,
# which nothing reads) and -fno-trapping-math (no floating-point trap is ever enabled, so an
# operation whose result is then not selected may run anyway) let loops of square roots and
# selects run in vector registers: the same IEEE operations, no value changes.
target_compile_options(tillsim_options INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=off -fno-math-errno -fno-trapping-math>
  $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow>
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<BOOL:${TILLSIM_WERROR}>>:-Werror>)

include(cmake/version.cmake)      # tillsim --version
include(cmake/reliability.cmake)  # TILLSIM_SANITIZE, TILLSIM_FUZZ (the asan preset)

add_subdirectory(src)  # the libraries, bottom to top (cuda/ is added from there, between its layers)

if(TILLSIM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  add_subdirectory(python)
endif()
