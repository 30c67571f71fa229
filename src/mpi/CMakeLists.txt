# tillsim_mpi: one run over several MPI ranks (docs/parallel.md). The slab geometry and the
# launcher's variables always; with
# MPI the decomposed backend and the collective snapshot I/O (include/tillsim/mpi/snapshot_io.h),
# the only files that include <mpi.h>.
add_library(tillsim_mpi STATIC slab_layout.cpp launch.cpp fluid_window.cpp)
target_include_directories(tillsim_mpi PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tillsim_mpi PUBLIC tillsim_cpu)
if(TILLSIM_HAVE_MPI)
  target_sources(tillsim_mpi PRIVATE
    comm.cpp
    rank_reductions.cpp
    slab_engine.cpp
    slab_reductions.cpp
    slab_fluid.cpp
    decomposed_backend.cpp
    collective_error.cpp
    file_pieces.cpp
    grain_exchange.cpp
    id_block.cpp
    section_split.cpp
    shared_state.cpp
    snapshot_read.cpp
    snapshot_write.cpp
    write_table.cpp
  )
  target_link_libraries(tillsim_mpi PUBLIC MPI::MPI_CXX)
  target_compile_definitions(tillsim_mpi PUBLIC TILLSIM_HAVE_MPI=1)
else()
  target_sources(tillsim_mpi PRIVATE decomposed_unavailable.cpp)
endif()
