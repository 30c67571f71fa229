# The CUDA backend: kernels and their launchers. Nothing outside this folder needs nvcc.
add_library(tillsim_cuda STATIC
  cuda_backend.cu     # the Backend class: buffers, stage order, upload/download, errors
  grain_kernels.cu    # integration, contact gather, top wall (thin kernels over physics/)
  gather_lanes.cu     # multi-lane contact gather (8/16/32 lanes per grain) for small systems
  sort_kernels.cu     # (cell, id) radix sort, reorder of grains and history, cell bounds
  reduce.cu           # wall force sum, max contact count (CUB)
  block_scan.cu       # one-block exclusive scan and zeroing that a device flag can skip
  verlet_stage.cu     # the Verlet list: rebuild (flag-skipped kernels), gather over the list, wall sum
  fluid_kernels.cu    # pore-pressure kernels: porosity gather, source, Jacobi sweep + residual, gradient, force
  fluid_stage.cu      # the fluid stage: device arrays, sweep batches, convergence accounting, upload/download
  watchdog.cu         # the watchdog's device scan
)
target_include_directories(tillsim_cuda PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Below it: the model (host staging in GrainStorage, the cell grid, messages) and the CPU backend
# (the reference watchdog scan names the grain when the device scan finds a problem).
target_link_libraries(tillsim_cuda PUBLIC tillsim_cpu CUDA::cudart)
set_target_properties(tillsim_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF POSITION_INDEPENDENT_CODE ON)
target_compile_options(tillsim_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -Xcompiler=-Wall>)
