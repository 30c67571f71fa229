// The snapshots of a decomposed run (docs/parallel.md), run under mpiexec on 2 and 3 ranks: rank 0
// runs the run's SnapshotWriter over its DecomposedBackend, the other ranks serve the backend.
// Every rank writes its own grains into the one file (MPI-IO): rank 0 gathers no grains for a
// snapshot, the file is write_state's of the downloaded state byte for byte, and a failed write is
// one line, after which every rank still serves the run. A run of a file has every rank read its
// own grains from it.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include "mpi/decomposed.h"
#include "test_support.h"
#include "tillsim/contact_load.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/run.h"
#include "tillsim/watchdog.h"

namespace tillsim {
namespace {

namespace fs = std::filesystem;

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// 8 x 4 x 4 grains pressed slightly together in a periodic x of 0.16 m (slabs of 0.08 m on 2
// ranks, 0.053 m on 3), the top layer DRIVEN, so that contacts and their histories span the slab
// faces.
State packing() {
  test::LatticePacking o;
  o.nx = 8, o.ny = 4, o.nz = 4;
  o.periodic_y = false;
  State s = test::lattice_packing(23, o);
  s.params.profile.vx[1] = Real(1.5);
  s.name = "written";
  return s;
}

class DecomposedSnapshot : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::fresh_dir("decomposed_snapshot");
    s_ = packing();
    backend_ = make_decomposed_backend(options());
    backend_->upload(s_);
    backend_->advance(40);
  }
  static BackendOptions options() {
    BackendOptions o;
    o.mpi_ranks = mpi_ranks;
    o.threads = 1;
    o.neighbour_list = BackendOptions::NeighbourList::Verlet;
    return o;
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  State s_;
  std::unique_ptr<Backend> backend_;

 public:
  static int mpi_ranks;
};
int DecomposedSnapshot::mpi_ranks = 1;

TEST_F(DecomposedSnapshot, EveryRankWritesItsGrainsAndRankZeroGathersNone) {
  RunOptions opt;
  opt.output_dir = dir_.string();
  const StatusFile status(opt.output_dir, s_.name, "cpu");
  SnapshotWriter writer(*backend_, status, opt, s_);
  State run_state = s_;
  run_state.time.file_index = 3;
  writer.write(run_state);
  EXPECT_EQ(decomposed_traffic(*backend_).gathers, 0);
  EXPECT_EQ(writer.last_file(), snapshot_path(opt.output_dir, s_.name, 3));
  EXPECT_EQ(run_state.time.file_index, 4);
  EXPECT_EQ(run_state.time.step, 40);  // the clock of the backend, as a download gives it

  State whole = s_;
  backend_->download(whole);
  whole.time.file_index = 4;
  const fs::path serial = dir_ / "serial.bin";
  write_state(whole, serial.string());
  const std::string a = bytes_of(writer.last_file()), b = bytes_of(serial);
  ASSERT_FALSE(a.empty());
  EXPECT_TRUE(a == b) << "the collective snapshot differs from write_state's";
  EXPECT_NE(bytes_of(status.path()).find(writer.last_file()), std::string::npos);
}

TEST_F(DecomposedSnapshot, AFailedWriteIsOneLineAndEveryRankServesOn) {
  RunOptions opt;
  opt.output_dir = (dir_ / "missing").string();
  const StatusFile status(dir_.string(), s_.name, "cpu");
  SnapshotWriter writer(*backend_, status, opt, s_);
  State run_state = s_;
  try {
    writer.write(run_state);
    ADD_FAILURE() << "the write into a missing folder succeeded";
  } catch (const RunError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    EXPECT_NE(m.find(snapshot_path(opt.output_dir, s_.name, 0)), std::string::npos) << m;
  }
  EXPECT_TRUE(writer.last_file().empty());
  backend_->advance(5);  // every rank left the failed write together
  EXPECT_EQ(backend_->status().step, 45);
}

// The same packing saturated: 6 x 3 x 5 fluid cells (slabs of 3 cells on 2 ranks, 2 on 3).
State saturated() {
  State s = packing();
  s.params.fluid.enabled = 1;
  s.params.fluid.nx = 6, s.params.fluid.ny = 3, s.params.fluid.nz = 5;
  s.params.fluid.grad_x = Real(2000);
  s.params.fluid.k_c = Real(3e-11);
  return s;
}

std::unique_ptr<Backend> one_rank(const State& s) {
  BackendOptions o;
  o.threads = 1;
  o.neighbour_list = BackendOptions::NeighbourList::Verlet;
  std::unique_ptr<Backend> b = make_backend("cpu", o);
  b->upload(s);
  return b;
}

// Each rank holds the fluid cells of its brick and one ghost column beyond each cut face (across
// the periodic x too, none beyond the y walls), every layer, not the whole grid: on 2 ranks slabs
// of 3 of the 6 columns (5 held), on 3 slabs of 2 (4 held), on 4 bricks of 3 columns by 1 and 2
// of the 3 rows (5 by 2 and 5 by 3 held).
TEST_F(DecomposedSnapshot, EachRankHoldsTheFluidCellsOfItsBrickAndItsGhostColumnsOnly) {
  BackendOptions o = options();
  const int px = mpi_ranks == 4 ? 2 : mpi_ranks, py = mpi_ranks / px;
  o.ranks_xy = RankGrid{px, py};
  backend_ = make_decomposed_backend(o);
  backend_->upload(saturated());
  const std::vector<RankFootprint> cells = decomposed_footprint(*backend_);
  ASSERT_EQ(int(cells.size()), mpi_ranks);
  const uint64_t nx = 6, ny = 3, nz = 5;
  for (int q = 0; q < mpi_ranks; ++q) {
    const int b = q / px;  // the brick's row: rows [b ny / py, (b + 1) ny / py)
    const uint64_t rows = (uint64_t(b) + 1) * ny / uint64_t(py) - uint64_t(b) * ny / uint64_t(py);
    const uint64_t held_rows = py == 1 ? ny : rows + 1;
    EXPECT_EQ(cells[size_t(q)].fluid_owned, nx / uint64_t(px) * rows * nz) << "rank " << q;
    EXPECT_EQ(cells[size_t(q)].fluid_held, (nx / uint64_t(px) + 2) * held_rows * nz) << "rank " << q;
  }
  backend_->advance(8);  // and it runs there: two fluid steps
  EXPECT_EQ(backend_->status().step, 8);
}

// The snapshot of the run's state with what the run adds with the fluid: eq. 6's contact load.
std::string serial_bytes(Backend& b, State whole, const fs::path& path, int64_t file_index) {
  b.download(whole);
  whole.fluid.grain_load = vertical_contact_load(whole);
  whole.time.file_index = file_index;
  write_state(whole, path.string());
  return bytes_of(path);
}

// The fluid's ghost columns go to the neighbours only: on slabs along the periodic x to the ranks
// on either side (the other one on 2 ranks; on 4 x 1 slabs two of the three others, not the
// rank across), and the run gives one rank's bytes.
TEST_F(DecomposedSnapshot, TheFluidGhostColumnsGoToTheNeighboursOnlyWithTheBytesOfOneRank) {
  BackendOptions o = options();
  o.ranks_xy = RankGrid{mpi_ranks, 1};
  backend_ = make_decomposed_backend(o);
  const State s = saturated();
  backend_->upload(s);
  for (const RankFootprint& c : decomposed_footprint(*backend_))
    EXPECT_EQ(c.fluid_neighbours, uint64_t(std::min(mpi_ranks - 1, 2)));
  const std::unique_ptr<Backend> one = one_rank(s);
  backend_->advance(24);
  one->advance(24);
  EXPECT_EQ(serial_bytes(*backend_, s, dir_ / "many.bin", 0), serial_bytes(*one, s, dir_ / "one.bin", 0));
}

// With the fluid too every rank writes its grains, their fluid forces and contact loads, and the
// grid's cells (each column from its rank): rank 0 gathers nothing, and the file is the serial
// one of the downloaded state with its contact loads.
TEST_F(DecomposedSnapshot, ASaturatedSnapshotIsWrittenByEveryRankWithTheFluidRows) {
  s_ = saturated();
  backend_ = make_decomposed_backend(options());
  backend_->upload(s_);
  backend_->advance(40);
  RunOptions opt;
  opt.output_dir = dir_.string();
  const StatusFile status(opt.output_dir, s_.name, "cpu");
  SnapshotWriter writer(*backend_, status, opt, s_);
  State run_state = s_;
  writer.write(run_state);
  EXPECT_EQ(decomposed_traffic(*backend_).gathers, 0);
  const State written = read_state(writer.last_file());
  ASSERT_EQ(written.fluid.grain_load.size(), written.grains.size());
  EXPECT_GT(*std::max_element(written.fluid.grain_load.begin(), written.fluid.grain_load.end()), Real(0));
  EXPECT_TRUE(bytes_of(writer.last_file()) == serial_bytes(*backend_, s_, dir_ / "serial.bin", 1))
      << "the collective snapshot differs from write_state's";
}

// An upload at step > 0 written before any step (no list, no ghosts yet) writes the state's own
// fluid forces, here values no step would give, and the loads from every partner.
TEST_F(DecomposedSnapshot, ASaturatedUploadWrittenBeforeAnyStepKeepsItsFluidForces) {
  s_ = saturated();
  backend_ = make_decomposed_backend(options());
  backend_->upload(s_);
  backend_->advance(40);
  State mid = s_;
  backend_->download(mid);
  for (size_t i = 0; i < mid.grains.size(); ++i) mid.fluid.grain_fx[i] = Real(i) + Real(0.25);
  backend_ = make_decomposed_backend(options());
  backend_->upload(mid);
  RunOptions opt;
  opt.output_dir = dir_.string();
  const StatusFile status(opt.output_dir, s_.name, "cpu");
  SnapshotWriter writer(*backend_, status, opt, mid);
  State run_state = mid;
  writer.write(run_state);
  const State written = read_state(writer.last_file());
  EXPECT_EQ(written.fluid.grain_fx, mid.fluid.grain_fx);
  EXPECT_EQ(written.fluid.grain_load, vertical_contact_load(mid));
  EXPECT_TRUE(bytes_of(writer.last_file()) == serial_bytes(*backend_, mid, dir_ / "serial.bin", 1));
}

// A run of a file (here a snapshot taken after 40 steps, so that contacts carry history) has
// every rank read its own grains: rank 0 spreads none, and the run's snapshots are the bytes of
// the upload from rank 0's state.
TEST_F(DecomposedSnapshot, ARunFromAFileHasEveryRankReadItsOwnGrains) {
  State mid = s_;
  backend_->download(mid);
  backend_.reset();
  mid.time.t_end = mid.time.t + 30 * mid.params.dt;
  mid.time.file_dt = 10 * mid.params.dt;
  mid.time.file_index = 1;
  const fs::path input = dir_ / "mid.bin";
  write_state(mid, input.string());
  ASSERT_GT(mid.history.partner.size(), mid.grains.size());

  RunOptions opt;
  opt.input = input.string();
  opt.output_dir = (dir_ / "from_file").string();
  opt.backend = "cpu";
  opt.backend_options = options();
  opt.quiet = true;
  std::string last;
  {
    tillsim::Run run(opt);
    const RunSummary sum = run.execute();
    EXPECT_EQ(decomposed_traffic(run.backend()).spreads, 0);
    last = sum.last_file;
  }
  // The same steps from rank 0's state.
  const std::unique_ptr<Backend> spread = make_decomposed_backend(options());
  State uploaded = read_state(input.string());
  spread->upload(uploaded);
  EXPECT_EQ(decomposed_traffic(*spread).spreads, 1);
  spread->advance(read_state(last).time.step - mid.time.step);
  State end = uploaded;
  spread->download(end);
  end.time.file_index = read_state(last).time.file_index;
  const fs::path reference = dir_ / "reference.bin";
  write_state(end, reference.string());
  EXPECT_TRUE(bytes_of(last) == bytes_of(reference)) << last << " differs from the run uploaded from rank 0";
}

// A run of several chunks (the watchdog after each, a run-log row at each, the stop criterion's
// rest test of the grains at the last) gathers no grain to rank 0: every figure is reduced over
// the ranks. Without --vtk only the snapshots touch the grains, and every rank writes its own.
TEST_F(DecomposedSnapshot, ARunOfSeveralChunksGathersNoGrainsToRankZero) {
  State s = s_;  // after 40 steps: contacts with history, and an input the run takes as it is
  backend_->download(s);
  s.time.t_end = 800 * s.params.dt;  // chunks ending at steps 200, 400, 600, 800
  s.time.file_dt = s.time.t_end;
  s.time.file_index = 1;
  s.stop.enabled = 1;
  s.stop.rate = Real(1e9);  // "at rest" at once: the grains' rest test runs at the first check past the hold
  s.stop.hold_time = 300 * s.params.dt;
  const fs::path input = dir_ / "chunks.bin";
  write_state(s, input.string());
  RunOptions opt;
  opt.input = input.string();
  opt.output_dir = (dir_ / "chunks").string();
  opt.backend = "cpu";
  opt.backend_options = options();
  opt.quiet = true;
  opt.log_every = 200;
  opt.stop_rest.grain_factor = 1e9;
  tillsim::Run run(opt);
  const RunSummary sum = run.execute();
  EXPECT_EQ(sum.stop_reason, "strain rate");
  EXPECT_EQ(sum.steps, 600 - 40);
  EXPECT_EQ(decomposed_traffic(run.backend()).gathers, 0);
  // One rank's run (the others wait meanwhile) writes the same rows, but for the wall clock.
  opt.output_dir = (dir_ / "chunks1").string();
  opt.backend_options.mpi_ranks = 1;
  EXPECT_EQ(tillsim::Run(opt).execute().steps, sum.steps);
  const auto rows = [](const fs::path& dir) {
    std::istringstream in(bytes_of(dir / "written.log.tsv"));
    std::string all;
    for (std::string line; std::getline(in, line);) all += line.substr(0, line.rfind('\t')) + "\n";
    return all;
  };
  const std::string many = rows(dir_ / "chunks");
  EXPECT_EQ(std::count(many.begin(), many.end(), '\n'), 1 + 4);  // the header, steps 40, 200, 400, 600
  EXPECT_EQ(many, rows(dir_ / "chunks1"));
}

// The watchdog scans each rank's grains and reduces their findings: the report (problem, grain,
// partner, values) and its message are those of one rank's CPU backend with the Verlet list.
void expect_one_ranks_report(Backend& many, Backend& one, const WatchdogLimits& lim, const SimParams& p) {
  const WatchdogReport a = many.check(p, lim), b = one.check(p, lim);
  EXPECT_FALSE(b.ok());
  EXPECT_EQ(a.code, b.code);
  EXPECT_EQ(a.grain, b.grain);
  EXPECT_EQ(a.partner, b.partner);
  EXPECT_EQ(a.value, b.value);
  EXPECT_EQ(a.step, b.step);
  EXPECT_EQ(watchdog_message(a, p), watchdog_message(b, p));
  EXPECT_EQ(decomposed_traffic(many).gathers, 0);
}

TEST_F(DecomposedSnapshot, TheWatchdogReportsTheOverlapOneRankReports) {
  const std::unique_ptr<Backend> one = one_rank(s_);
  one->advance(40);
  WatchdogLimits lim;
  lim.overlap_fraction = 0;  // the worst pair of the packing: two grains with one ratio, the first by (cell, id)
  expect_one_ranks_report(*backend_, *one, lim, s_.params);
  EXPECT_EQ(one->check(s_.params, lim).code, kWatchOverlap);
}

TEST_F(DecomposedSnapshot, TheWatchdogReportsAGrainOfAnotherRankAsOneRankDoes) {
  State s = s_;
  backend_->download(s);
  // The grain of the highest x, which the last rank owns, too fast, and grain 0 spinning: the
  // lower code (too fast) wins over the lower id.
  const auto by_x = [&](size_t a, size_t b) { return s.grains.x[a] < s.grains.x[b]; };
  std::vector<size_t> ids(s.grains.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = i;
  const size_t far = *std::max_element(ids.begin(), ids.end(), by_x);
  ASSERT_GT(far, 0u);
  s.grains.vz[far] = Real(-40);
  s.grains.wy[0] = Real(1e6);
  backend_->upload(s);
  const std::unique_ptr<Backend> one = one_rank(s);
  expect_one_ranks_report(*backend_, *one, WatchdogLimits{}, s.params);
  EXPECT_EQ(one->check(s.params, WatchdogLimits{}).grain, uint32_t(far));
  EXPECT_EQ(one->check(s.params, WatchdogLimits{}).code, kWatchTooFast);
  backend_->advance(2);  // and after steps, with the list
  one->advance(2);
  expect_one_ranks_report(*backend_, *one, WatchdogLimits{}, s.params);
}

}  // namespace
}  // namespace tillsim

int main(int argc, char** argv) {
  tillsim::MpiSession mpi(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  if (mpi.rank() != 0) return tillsim::serve_decomposed_backend();
  tillsim::DecomposedSnapshot::mpi_ranks = mpi.size();
  const int rc = RUN_ALL_TESTS();
  mpi.release_workers();
  return rc;
}
