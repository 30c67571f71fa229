// Collective snapshot I/O (include/tillsim/mpi/snapshot_io.h), run under mpiexec on 1, 2 and 3
// ranks: the collective file is the serial writer's byte for byte whoever owns which grains, the
// blocks read back are the state's rows, a file written by some rank count reads on another, and
// every failure is the same one line on every rank.
#include <gtest/gtest.h>
#include <mpi.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "collective_error.h"
#include "section_split.h"
#include "state_compare.h"
#include "test_support.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/mpi/snapshot_io.h"
#include "tillsim/validate.h"

namespace tillsim::mpi {
namespace {

using test::expect_states_equal;
using test::kAllParts;

int world_rank() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}
int world_size() {
  int p = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &p);
  return p;
}

// A valid state of 11 grains (uneven blocks on 2 and 3 ranks) on a lattice in a periodic box with
// both walls (the top one with its own friction), contact histories of 0..5 entries (grain and
// wall partners), a velocity profile and the fluid with every cell and per-grain array.
State test_state() {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  State s;
  s.name = "mpi_snapshot";
  s.seed = 42;
  SimParams& p = s.params;
  p.domain.origin = {0, 0, 0};
  p.domain.length = {1, 1, 1};
  p.domain.periodic_x = p.domain.periodic_y = 1;
  p.material.E = 1e7, p.material.mu = 0.5, p.material.rho_s = 2600, p.material.gamma_n = 0.01;
  p.dt = 1e-5;
  p.bottom_wall = 1;
  p.top.mode = int32_t(TopWallMode::kStress);
  p.top.z = 0.95, p.top.vz = -1e-3, p.top.mass = 2, p.top.force = 3.5, p.top.sigma0 = 100;
  p.top.own_mu = 1, p.top.mu = 0.25;
  p.profile.n = 2;
  p.profile.y[0] = 0.2, p.profile.vx[0] = 0, p.profile.y[1] = 0.8, p.profile.vx[1] = 0.01;
  s.time.t = 7e-5, s.time.step = 7, s.time.t_end = 1, s.time.file_dt = 0.1, s.time.file_index = 1;
  s.stop.enabled = 1, s.stop.rate = 1e-3, s.stop.hold_time = 0.1;

  const size_t n = 11;
  s.grains.resize(n);
  GrainArrays& g = s.grains;
  for (size_t i = 0; i < n; ++i) {
    g.x[i] = Real(0.1 + 0.2 * double(i % 5)), g.y[i] = Real(0.1 + 0.2 * double((i / 5) % 5));
    g.z[i] = Real(0.1 + 0.2 * double(i / 25) + 0.3 * double(i % 2));
    g.radius[i] = Real(0.04 + 0.005 * (u(rng) + 1));
    for (auto* a :
         {&g.vx, &g.vy, &g.vz, &g.wx, &g.wy, &g.wz, &g.ax, &g.ay, &g.az, &g.fx, &g.fy, &g.fz, &g.tx, &g.ty, &g.tz})
      (*a)[i] = Real(u(rng));
    g.flags[i] = i % 4 == 0 ? kFlagFixed : kFlagFree;
    g.n_contacts[i] = uint32_t(i % 3);
  }
  ContactHistory& h = s.history;
  h.clear_for(n);
  for (size_t i = 0; i < n; ++i) {
    const size_t entries = (i * 7 + 2) % 6;  // 2, 3, 4, 5, 0, 1, ...
    for (size_t k = 0; k < entries; ++k) {
      h.partner.push_back(k == 0 && i % 2 ? kWallPartnerBase + uint32_t(i % 4 / 2) : uint32_t((i + k + 1) % n));
      h.dx.push_back(Real(1e-6 * u(rng))), h.dy.push_back(Real(1e-6 * u(rng))), h.dz.push_back(Real(1e-6 * u(rng)));
    }
    h.offset[i + 1] = h.partner.size();
  }
  FluidParams& f = p.fluid;
  f.enabled = 1, f.nx = 3, f.ny = 3, f.nz = 4;
  const size_t cells = 36;
  FluidState& fs = s.fluid;
  for (auto* a : {&fs.p, &fs.dphi_dt, &fs.vx, &fs.vy, &fs.vz}) {
    a->resize(cells);
    for (Real& v : *a) v = Real(u(rng));
  }
  fs.phi.assign(cells, Real(0.4)), fs.k.assign(cells, Real(1e-12));
  for (auto* a : {&fs.grain_fx, &fs.grain_fy, &fs.grain_fz, &fs.grain_load}) {
    a->resize(n);
    for (Real& v : *a) v = Real(u(rng));
  }
  fs.unconverged = 2;
  return s;
}

// The rows `ids` of the global state g, in that order, with everything else of g: what a rank
// that owns those grains holds.
State owned_part(const State& g, const std::vector<uint64_t>& ids) {
  State s = g;
  GrainArrays all = g.grains;
  s.grains.resize(ids.size());
  s.history.clear_for(ids.size());
  for (auto* a : {&s.fluid.grain_fx, &s.fluid.grain_fy, &s.fluid.grain_fz, &s.fluid.grain_load}) a->clear();
  for (size_t i = 0; i < ids.size(); ++i) {
    const size_t j = size_t(ids[i]);
    for_each_grain_field_pair(s.grains, all, [&](const GrainFieldInfo&, auto& mine, auto& from) { mine[i] = from[j]; });
    for (uint64_t k = g.history.offset[j]; k < g.history.offset[j + 1]; ++k) {
      s.history.partner.push_back(g.history.partner[k]);
      s.history.dx.push_back(g.history.dx[k]), s.history.dy.push_back(g.history.dy[k]);
      s.history.dz.push_back(g.history.dz[k]);
    }
    s.history.offset[i + 1] = s.history.partner.size();
    if (!g.fluid.grain_fx.empty()) {
      s.fluid.grain_fx.push_back(g.fluid.grain_fx[j]), s.fluid.grain_fy.push_back(g.fluid.grain_fy[j]);
      s.fluid.grain_fz.push_back(g.fluid.grain_fz[j]);
    }
    if (!g.fluid.grain_load.empty()) s.fluid.grain_load.push_back(g.fluid.grain_load[j]);
  }
  return s;
}

// A scrambled ownership of n grains over p ranks: grain id -> rank, each rank's ids in a
// shuffled order. With skip_rank0, rank 0 owns none (when there are other ranks).
std::vector<uint64_t> scrambled_ids(uint64_t n, int rank, int p, bool skip_rank0) {
  std::vector<uint64_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937_64(11));
  std::vector<uint64_t> mine;
  const int owners = skip_rank0 && p > 1 ? p - 1 : p, base = p - owners;
  for (size_t k = 0; k < order.size(); ++k)
    if (base + int((order[k] * 5 + 3) % uint64_t(owners)) == rank) mine.push_back(order[k]);
  return mine;
}

std::vector<char> file_bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A folder every rank sees: rank 0's, named by its pid.
std::string shared_dir(const std::string& tag) {
  long pid = long(::getpid());
  MPI_Bcast(&pid, 1, MPI_LONG, 0, MPI_COMM_WORLD);
  const auto d = std::filesystem::temp_directory_path() / ("tillsim_mpi_" + tag + "_" + std::to_string(pid));
  if (world_rank() == 0) test::scratch_dir(d);
  MPI_Barrier(MPI_COMM_WORLD);
  return d.string();
}

// The serial writer's file of the test state, written by rank 0.
std::string serial_file(const std::string& dir, const State& g) {
  const std::string path = dir + "/serial.bin";
  if (world_rank() == 0) write_state(g, path);
  MPI_Barrier(MPI_COMM_WORLD);
  return path;
}

// Every rank's message equal to rank 0's (false when one rank has none).
bool same_on_every_rank(const std::string& message) {
  uint64_t n = message.size();
  MPI_Bcast(&n, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD);
  std::string root(size_t(n), '\0');
  if (world_rank() == 0) root = message;
  MPI_Bcast(root.data(), int(n), MPI_CHAR, 0, MPI_COMM_WORLD);
  int same = root == message && !message.empty(), all = 0;
  MPI_Allreduce(&same, &all, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  return all == 1;
}

template <class E, class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

// The rows [first, first + count) of g as read_snapshot_block gives them.
State block_of(const State& g, uint64_t first, uint64_t count) {
  std::vector<uint64_t> ids(count);
  std::iota(ids.begin(), ids.end(), first);
  return owned_part(g, ids);
}

TEST(IdBlocks, CoverTheIdsInOrderAndTheLastIsNeverEmpty) {
  for (uint64_t n : {0ull, 1ull, 2ull, 11ull, 4000000000ull})
    for (int p : {1, 2, 3, 7}) {
      uint64_t next = 0;
      for (int r = 0; r < p; ++r) {
        const IdBlock b = id_block(n, r, p);
        EXPECT_EQ(b.first, next) << n << " grains, rank " << r << " of " << p;
        next = b.first + b.count;
      }
      EXPECT_EQ(next, n);
      if (n > 0) {
        EXPECT_GT(id_block(n, p - 1, p).count, 0u);
      }
    }
}

// The sections whose length grows with the grains and contacts are exactly the split ones (a new
// per-grain section that section_split.cpp does not name would be written by rank 0 alone).
TEST(SectionSplitTable, EverySectionThatGrowsWithTheGrainsIsSplit) {
  const State one = state_with_every_section();
  State two = one;
  two.grains.resize(2);
  two.history.offset = {0, 1, 3};
  two.history.partner = {kWallPartnerBase, 0, kWallPartnerBase + 1};
  two.history.dx = two.history.dy = two.history.dz = {Real(0), Real(0), Real(0)};
  for (auto* a : {&two.fluid.grain_fx, &two.fluid.grain_fy, &two.fluid.grain_fz, &two.fluid.grain_load})
    a->assign(2, Real(0));
  const std::vector<Section> a = state_to_sections(one), b = state_to_sections(two);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k) {
    const SectionSplit split = split_of(a[k].name);
    const bool grows = a[k].shape[0] != b[k].shape[0];
    EXPECT_EQ(grows, split != SectionSplit::kShared) << a[k].name;
    if (split == SectionSplit::kContactRows) {
      EXPECT_EQ(b[k].shape[0], 3u) << a[k].name;
    }
    if (split == SectionSplit::kOffsetRows) {
      EXPECT_EQ(b[k].shape[0], 3u) << a[k].name;
    }
    if (split == SectionSplit::kGrainRows) {
      EXPECT_EQ(b[k].shape[0], 2u) << a[k].name;
    }
  }
}

TEST(MpiSnapshot, CollectiveFileIsTheSerialWritersByteForByte) {
  const State g = test_state();
  ASSERT_NO_THROW(validate_state(g, "test state"));
  const std::string dir = shared_dir("bytes");
  const std::vector<char> serial = file_bytes_of(serial_file(dir, g));
  for (bool skip_rank0 : {false, true}) {
    const std::vector<uint64_t> ids = scrambled_ids(g.grains.size(), world_rank(), world_size(), skip_rank0);
    if (skip_rank0 && world_size() > 1) {
      EXPECT_EQ(ids.empty(), world_rank() == 0);
    }
    const std::string path = dir + "/collective.bin";
    write_snapshot_collective(MPI_COMM_WORLD, path, owned_part(g, ids), ids, g.grains.size());
    EXPECT_TRUE(file_bytes_of(path) == serial) << "rank 0 owns no grains: " << skip_rank0;
    EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
    MPI_Barrier(MPI_COMM_WORLD);
  }
}

TEST(MpiSnapshot, FewerGrainsThanRanksAndNoFluidGrainArrays) {
  State g = test_state();
  g.grains.resize(1);
  g.history.clear_for(1);
  g.fluid.grain_fx.clear(), g.fluid.grain_fy.clear(), g.fluid.grain_fz.clear();
  g.fluid.grain_load.assign(1, Real(0.5));
  const std::string dir = shared_dir("one");
  const std::vector<char> serial = file_bytes_of(serial_file(dir, g));
  const std::vector<uint64_t> ids =
      world_rank() == world_size() / 2 ? std::vector<uint64_t>{0} : std::vector<uint64_t>{};
  write_snapshot_collective(MPI_COMM_WORLD, dir + "/c.bin", owned_part(g, ids), ids, 1);
  EXPECT_TRUE(file_bytes_of(dir + "/c.bin") == serial);
  const SnapshotBlock b = read_snapshot_block(MPI_COMM_WORLD, dir + "/c.bin");
  const IdBlock want = id_block(1, world_rank(), world_size());
  EXPECT_EQ(b.first, want.first);
  expect_states_equal(b.state, block_of(g, want.first, want.count), "one grain", kAllParts);
}

TEST(MpiSnapshot, BlocksReadBackFieldByField) {
  const State g = test_state();
  const std::string dir = shared_dir("blocks");
  const SnapshotBlock b = read_snapshot_block(MPI_COMM_WORLD, serial_file(dir, g));
  const IdBlock want = id_block(g.grains.size(), world_rank(), world_size());
  EXPECT_EQ(b.n_total, g.grains.size());
  EXPECT_EQ(b.first, want.first);
  ASSERT_EQ(b.state.grains.size(), want.count);
  expect_states_equal(b.state, block_of(g, want.first, want.count), "block", kAllParts);
  EXPECT_EQ(b.ids().front(), want.first);
}

// A restart on another rank count: written by the first two ranks (one on a single rank), read
// by every rank and by rank 0 alone, and written back from the blocks: the serial file each time.
TEST(MpiSnapshot, FileWrittenByTwoRanksReadsOnAnyCount) {
  const State g = test_state();
  const std::string dir = shared_dir("restart");
  const std::vector<char> serial = file_bytes_of(serial_file(dir, g));
  const std::string two = dir + "/two.bin";
  MPI_Comm writers;
  MPI_Comm_split(MPI_COMM_WORLD, world_rank() < 2 ? 0 : MPI_UNDEFINED, world_rank(), &writers);
  if (writers != MPI_COMM_NULL) {
    int r = 0, p = 1;
    MPI_Comm_rank(writers, &r);
    MPI_Comm_size(writers, &p);
    const std::vector<uint64_t> ids = scrambled_ids(g.grains.size(), r, p, false);
    write_snapshot_collective(writers, two, owned_part(g, ids), ids, g.grains.size());
    MPI_Comm_free(&writers);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  EXPECT_TRUE(file_bytes_of(two) == serial);

  const SnapshotBlock b = read_snapshot_block(MPI_COMM_WORLD, two);
  const IdBlock want = id_block(g.grains.size(), world_rank(), world_size());
  expect_states_equal(b.state, block_of(g, want.first, want.count), "read on every rank", kAllParts);
  const std::string again = dir + "/again.bin";
  write_snapshot_collective(MPI_COMM_WORLD, again, b.state, b.ids(), b.n_total);
  EXPECT_TRUE(file_bytes_of(again) == serial);

  if (world_rank() == 0) {
    const SnapshotBlock all = read_snapshot_block(MPI_COMM_SELF, two);
    expect_states_equal(all.state, g, "read on one rank", kAllParts);
  }
  MPI_Barrier(MPI_COMM_WORLD);
}

// A flipped payload bit and a value the validator refuses: every rank throws read_state's message.
TEST(MpiSnapshot, DamagedFileIsRefusedByEveryRankWithTheSameMessage) {
  const State g = test_state();
  const std::string dir = shared_dir("damaged");
  const std::string good = serial_file(dir, g), flipped = dir + "/flipped.bin", invalid = dir + "/invalid.bin";
  if (world_rank() == 0) {
    std::vector<char> b = file_bytes_of(good);
    b[b.size() - 9] ^= 0x10;  // in the last section's payload (fluid/grain_load)
    std::ofstream(flipped, std::ios::binary).write(b.data(), std::streamsize(b.size()));
    State bad = g;
    bad.grains.radius[9] = Real(-0.01);
    write_state(bad, invalid);
  }
  MPI_Barrier(MPI_COMM_WORLD);
  for (const std::string& path : {flipped, invalid}) {
    const std::string got = message_of<InputError>([&] { read_snapshot_block(MPI_COMM_WORLD, path); });
    const std::string serial = message_of<InputError>([&] { read_state(path); });
    EXPECT_EQ(got, serial);
    EXPECT_NE(got.find(path + ": section '"), std::string::npos) << got;
    EXPECT_EQ(got.find('\n'), std::string::npos) << got;
    EXPECT_TRUE(same_on_every_rank(got)) << got;
  }
}

TEST(MpiSnapshot, WriteFailureIsOneLineOnEveryRankAndLeavesNoFile) {
  const State g = test_state();
  const std::string dir = shared_dir("nofolder");
  const std::string path = dir + "/missing/snap.bin";
  const std::vector<uint64_t> ids = scrambled_ids(g.grains.size(), world_rank(), world_size(), false);
  const std::string got = message_of<RunError>(
      [&] { write_snapshot_collective(MPI_COMM_WORLD, path, owned_part(g, ids), ids, g.grains.size()); });
  EXPECT_EQ(got.rfind(path + ": cannot write: ", 0), 0u) << got;
  EXPECT_EQ(got.find('\n'), std::string::npos) << got;
  EXPECT_TRUE(same_on_every_rank(got)) << got;
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

// A file-size limit below the snapshot (as a full disk would stop it) on every rank: MPI_File_set_size
// fails with a code whose text says nothing (Open MPI: MPI_ERR_OTHER), and the one line every rank
// throws carries the system's reason, strerror(EFBIG), as a run on one process says it.
TEST(MpiSnapshot, AWriteStoppedByAFileSizeLimitSaysWhyOnEveryRank) {
  const State g = test_state();
  const std::string dir = shared_dir("fsize");
  const std::string path = dir + "/snap.bin";
  const std::vector<uint64_t> ids = scrambled_ids(g.grains.size(), world_rank(), world_size(), false);
  rlimit before{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &before), 0);
  rlimit low = before;
  low.rlim_cur = 512;  // bytes; the file is several KiB
  // A write past the limit fails with EFBIG instead of raising SIGXFSZ, as in the program.
  const auto old_handler = std::signal(SIGXFSZ, SIG_IGN);
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &low), 0);
  const std::string got = message_of<RunError>(
      [&] { write_snapshot_collective(MPI_COMM_WORLD, path, owned_part(g, ids), ids, g.grains.size()); });
  setrlimit(RLIMIT_FSIZE, &before);
  std::signal(SIGXFSZ, old_handler);
  EXPECT_EQ(got.rfind(path + ": cannot write: ", 0), 0u) << got;
  EXPECT_NE(got.find(std::strerror(EFBIG)), std::string::npos) << got;
  EXPECT_EQ(got.find('\n'), std::string::npos) << got;
  EXPECT_TRUE(same_on_every_rank(got)) << got;
  MPI_Barrier(MPI_COMM_WORLD);
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

// Every rank throws the lowest failing rank's error, unless it says nothing specific (an MPI code
// like MPI_ERR_OTHER) and a later rank's does: then the lowest specific one.
TEST(CollectiveError, TheLowestRanksSpecificReasonWinsOverAGenericOne) {
  const int rank = world_rank(), size = world_size();
  auto outcome = [&](bool fails, Detail detail) {
    return message_of<RunError>([&] {
      throw_if_any_rank_failed(
          MPI_COMM_WORLD, fails ? std::make_exception_ptr(RunError("rank " + std::to_string(rank))) : nullptr, detail);
    });
  };
  const std::string last = "rank " + std::to_string(size - 1);
  EXPECT_EQ(outcome(true, rank == size - 1 ? Detail::kSpecific : Detail::kGeneric), last);
  EXPECT_EQ(outcome(true, Detail::kGeneric), "rank 0");
  EXPECT_EQ(outcome(true, Detail::kSpecific), "rank 0");
  EXPECT_EQ(outcome(rank == size - 1, Detail::kGeneric), last);
  EXPECT_EQ(outcome(rank == size - 1 || rank == 0, rank == 0 ? Detail::kGeneric : Detail::kSpecific), last);
  EXPECT_EQ(outcome(false, Detail::kSpecific), "");
}

// Grains owned twice or by nobody, and ranks whose shared state differs: refused on every rank.
TEST(MpiSnapshot, InconsistentRanksAreRefusedOnEveryRank) {
  const State g = test_state();
  const std::string dir = shared_dir("inconsistent");
  const std::string path = dir + "/snap.bin";
  std::vector<uint64_t> ids = scrambled_ids(g.grains.size(), world_rank(), world_size(), false);
  std::vector<uint64_t> twice = ids;
  if (world_rank() == world_size() - 1) twice.push_back(ids.empty() ? 0 : (ids.front() + 1) % g.grains.size());
  std::string got = message_of<RunError>(
      [&] { write_snapshot_collective(MPI_COMM_WORLD, path, owned_part(g, twice), twice, g.grains.size()); });
  if (world_size() > 1) {
    EXPECT_NE(got.find("is owned twice"), std::string::npos) << got;
  }
  EXPECT_TRUE(world_size() == 1 ? !got.empty() : same_on_every_rank(got)) << got;

  std::vector<uint64_t> fewer = ids;
  if (world_rank() == 0 && !fewer.empty()) fewer.pop_back();
  got = message_of<RunError>(
      [&] { write_snapshot_collective(MPI_COMM_WORLD, path, owned_part(g, fewer), fewer, g.grains.size()); });
  EXPECT_NE(got.find("is owned by no rank"), std::string::npos) << got;
  EXPECT_TRUE(same_on_every_rank(got)) << got;

  State differs = owned_part(g, ids);
  if (world_rank() == world_size() - 1) differs.params.top.force += 1;
  got = message_of<RunError>([&] { write_snapshot_collective(MPI_COMM_WORLD, path, differs, ids, g.grains.size()); });
  if (world_size() > 1) {
    EXPECT_NE(got.find("section 'walls/top/force' differs between rank 0 and another rank"), std::string::npos) << got;
    EXPECT_TRUE(same_on_every_rank(got)) << got;
    EXPECT_FALSE(std::filesystem::exists(path));
  }
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
}

// On ranks other than 0 only the failures are printed, each line prefixed by the rank.
class FailurePrinter : public ::testing::EmptyTestEventListener {
 public:
  explicit FailurePrinter(int rank) : rank_(rank) {}
  void OnTestPartResult(const ::testing::TestPartResult& r) override {
    if (r.failed())
      std::fprintf(stderr, "[rank %d] %s:%d: failure\n%s\n", rank_, r.file_name() ? r.file_name() : "?",
                   r.line_number(), r.summary());
  }

 private:
  int rank_;
};

}  // namespace
}  // namespace tillsim::mpi

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  const int rank = tillsim::mpi::world_rank();
  if (rank != 0) {
    auto& listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
    listeners.Append(new tillsim::mpi::FailurePrinter(rank));
  }
  const int rc = RUN_ALL_TESTS();
  int worst = 0;
  MPI_Allreduce(&rc, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return worst;
}
