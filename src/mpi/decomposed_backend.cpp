// Rank 0's DecomposedBackend and the other ranks' serving loop: each Backend call on rank 0 is a
// command broadcast to all ranks, then the same SlabEngine call on every rank.
#include <mpi.h>

#include <cstdlib>
#include <iostream>
#include <new>
#include <sstream>
#include <type_traits>

#include "cpu_backend.h"
#include "mpi/comm.h"
#include "mpi/decomposed.h"
#include "mpi/launch.h"
#include "mpi/slab_engine.h"
#include "tillsim/driver.h"

#if defined(_OPENMP)
#include <omp.h>
#endif

namespace tillsim {

namespace {

enum class Op : int32_t {
  Quit = 0,
  Upload,
  Download,
  Advance,
  SetParams,
  Release,
  WriteSnapshot,
  UploadFile,
  GrainSums,
  Check
};

struct Command {
  int32_t op = 0;
  int64_t arg = 0;
};

static_assert(std::is_trivially_copyable_v<BackendOptions>, "BackendOptions is broadcast as bytes");

void send(Op op, int64_t arg = 0) {
  Command c{int32_t(op), arg};
  mpi::broadcast(MPI_COMM_WORLD, c);
}

class DecomposedBackend final : public Backend {
 public:
  explicit DecomposedBackend(const BackendOptions& o) : options_(o) {}
  ~DecomposedBackend() override { send(Op::Release); }
  std::string name() const override { return "cpu"; }
  bool supports_fluid() const override { return true; }
  std::string description() const override {
    const OmpThreadScope scope(options_.threads);
    int threads = 1;
#if defined(_OPENMP)
    threads = omp_get_max_threads();
#endif
    std::ostringstream m;
    m << options_.mpi_ranks << " MPI ranks ("
      << "bricks of " << grid_text() << ") of " << threads << " OpenMP thread" << (threads == 1 ? "" : "s")
      << ", Verlet list with a skin of " << options_.skin << " of the largest diameter";
    return m.str();
  }
  // px x py: the engine's after an upload, the one asked for before, else not yet chosen.
  std::string grid_text() const {
    if (engine_) return to_string(engine_->rank_grid());
    return options_.ranks_xy.given() ? to_string(options_.ranks_xy) : "px x py along x and y";
  }
  void upload(const State& s) override {
    send(Op::Upload);
    new_engine();
    engine_->upload(&s);
  }
  // Every rank reads its own block of the file; rank 0 sends no grains.
  void upload_from_file(const State& s, const std::string& path) override {
    send(Op::UploadFile);
    new_engine();
    engine_->upload_from_file(&s, path);
  }
  void download(State& s) override {
    send(Op::Download);
    engine_->gather(&s);
  }
  // Every rank writes its own grains into the one file; rank 0 gathers none of them.
  void write_snapshot(State& s, const std::string& path) override {
    send(Op::WriteSnapshot);
    const BackendStatus st = engine_->status();  // what download() would bring
    s.params.top = st.top;
    s.time.t = st.t;
    s.time.step = st.step;
    engine_->write_snapshot(&s, path);
  }
  void advance(int64_t steps) override {
    send(Op::Advance, steps);
    engine_->advance(steps);
  }
  BackendStatus status() override { return engine_ ? engine_->status() : BackendStatus{}; }
  // Each rank sums or scans its own grains; rank 0 gathers none of them.
  GrainSums grain_sums(State& /*s*/) override {
    send(Op::GrainSums);
    return engine_->grain_sums();
  }
  WatchdogReport check(const SimParams& /*p*/, const WatchdogLimits& lim) override {
    send(Op::Check);
    return engine_->check(lim);
  }
  DecomposedTraffic traffic() const {
    return engine_ ? DecomposedTraffic{engine_->gathers(), engine_->spreads()} : DecomposedTraffic{0, 0};
  }
  std::vector<RankFootprint> cells() const { return engine_ ? engine_->footprint() : std::vector<RankFootprint>{}; }
  void set_params(const SimParams& p) override {
    send(Op::SetParams);
    engine_->set_params(p);
  }

 private:
  // The options to every rank, and an engine on each for the upload that follows.
  void new_engine() {
    BackendOptions o = options_;
    mpi::broadcast(MPI_COMM_WORLD, o);
    engine_ = std::make_unique<SlabEngine>(MPI_COMM_WORLD, options_);
  }

  BackendOptions options_;
  std::unique_ptr<SlabEngine> engine_;
};

}  // namespace

MpiSession::MpiSession(int* argc, char*** argv) {
  // A process started alone stays out of MPI: initialising a singleton costs most of a second,
  // and it is one rank anyway. One of several copies that srun started without PMI refuses.
  const Launch l = launch_from_environment();
  if (!l.by_launcher) {
    refusal_ = refusal_without_pmi(l, true);
    if (!refusal_.empty()) rank_ = l.rank;
    return;
  }
  active_ = true;
  int provided = 0;
  // OpenMP threads run the loops; only the main thread calls MPI.
  MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided);
  rank_ = mpi::rank_of(MPI_COMM_WORLD);
  size_ = mpi::size_of(MPI_COMM_WORLD);
}

MpiSession::~MpiSession() {
  if (active_) MPI_Finalize();
}

void MpiSession::release_workers() {
  if (released_ || rank_ != 0 || size_ == 1) return;
  released_ = true;
  send(Op::Quit);
}

std::unique_ptr<Backend> make_decomposed_backend(const BackendOptions& o) {
  return std::make_unique<DecomposedBackend>(o);
}

DecomposedTraffic decomposed_traffic(const Backend& b) {
  const auto* d = dynamic_cast<const DecomposedBackend*>(&b);
  return d ? d->traffic() : DecomposedTraffic{};
}

std::vector<RankFootprint> decomposed_footprint(const Backend& b) {
  const auto* d = dynamic_cast<const DecomposedBackend*>(&b);
  return d ? d->cells() : std::vector<RankFootprint>{};
}

int serve_decomposed_backend() {
  std::unique_ptr<SlabEngine> engine;
  for (;;) {
    Command c;
    mpi::broadcast(MPI_COMM_WORLD, c);
    try {
      switch (Op(c.op)) {
        case Op::Quit:
          return 0;
        case Op::Upload:
        case Op::UploadFile: {
          BackendOptions o;
          mpi::broadcast(MPI_COMM_WORLD, o);
          engine = std::make_unique<SlabEngine>(MPI_COMM_WORLD, o);
          if (Op(c.op) == Op::Upload)
            engine->upload(nullptr);
          else
            engine->upload_from_file(nullptr, std::string());
          break;
        }
        case Op::Download:
          engine->gather(nullptr);
          break;
        case Op::Advance:
          engine->advance(c.arg);
          break;
        case Op::WriteSnapshot:
          engine->write_snapshot(nullptr, std::string());
          break;
        case Op::SetParams:
          engine->set_params(SimParams{});
          break;
        case Op::GrainSums:
          engine->grain_sums();
          break;
        case Op::Check:
          engine->check(WatchdogLimits{});
          break;
        case Op::Release:
          engine.reset();
          break;
      }
    } catch (const InputError&) {  // every rank met it (agree_on_error): rank 0 reports it
    } catch (const RunError&) {
    } catch (const std::bad_alloc&) {
    } catch (const std::exception& e) {  // met here alone: nobody else can report it
      std::cerr << "tillsim: internal error on MPI rank " << mpi::rank_of(MPI_COMM_WORLD) << ": " << e.what() << "\n";
      MPI_Abort(MPI_COMM_WORLD, kExitInternal);
    }
  }
}

}  // namespace tillsim
