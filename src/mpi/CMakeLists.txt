# tillsim_mpi: collective snapshot I/O of a run decomposed over MPI processes
# (include/tillsim/mpi/snapshot_io.h, docs/parallel.md "Snapshots under MPI").
add_library(tillsim_mpi STATIC
  collective_error.cpp
  file_pieces.cpp
  grain_exchange.cpp
  id_block.cpp
  section_split.cpp
  snapshot_read.cpp
  snapshot_write.cpp
  write_table.cpp
)
target_include_directories(tillsim_mpi PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tillsim_mpi PUBLIC tillsim_model MPI::MPI_CXX)
