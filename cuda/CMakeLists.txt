# The CUDA backend: kernels and their launchers. Nothing outside this folder needs nvcc.
add_library(tillsim_cuda STATIC cuda_backend.cu)
target_include_directories(tillsim_cuda PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tillsim_cuda PUBLIC tillsim_options CUDA::cudart)
set_target_properties(tillsim_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF POSITION_INDEPENDENT_CODE ON)
target_compile_options(tillsim_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -Xcompiler=-Wall>)
