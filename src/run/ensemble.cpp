#include "tillsim/run/ensemble.h"

#include <filesystem>
#include <iostream>
#include <map>
#include <new>
#include <utility>

#include "tillsim/error.h"
#include "tillsim/limits.h"
#include "tillsim/run.h"
#if defined(TILLSIM_HAVE_CUDA)
#include "cuda_backend.h"
#endif

namespace tillsim {

namespace {

// The folder a member writes into, so that "out" and "./out" are one folder.
std::string folder_key(const std::string& dir) {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::weakly_canonical(dir, ec);
  return ec ? dir : p.string();
}

// The members checked together before anything is allocated (each alone is checked as it
// uploads): those on the CPU backend against the host's memory, those on the CUDA backend against
// what is free on their device (cudaMemGetInfo), one device at a time.
void check_members_memory(const std::vector<RunOptions>& opts, const std::vector<std::unique_ptr<Run>>& runs) {
  std::vector<MemoryNeed> cpu;
  std::map<int, std::vector<MemoryNeed>> cuda;  // by device
  uint64_t limit = 0;
  for (size_t i = 0; i < runs.size(); ++i) {
    if (is_finished_run(runs[i]->state())) continue;  // (a finished member never uploads)
    const BackendOptions& o = opts[i].backend_options;
    const std::string kind = runs[i]->backend().name();
    if (kind == "cpu") {
      cpu.push_back(MemoryNeed{opts[i].input, cpu_state_bytes(runs[i]->state(), o)});
      limit = o.memory_limit_bytes;
    }
#if defined(TILLSIM_HAVE_CUDA)
    if (kind == "cuda") cuda[o.device].push_back(MemoryNeed{opts[i].input, cuda_state_bytes(runs[i]->state(), o)});
#endif
  }
  check_cpu_memory_total(cpu, host_memory_available(limit));
#if defined(TILLSIM_HAVE_CUDA)
  for (const auto& [device, members] : cuda)
    if (members.size() > 1) check_cuda_memory_total(members, cuda_free_bytes(device), device);
#endif
}

}  // namespace

struct Ensemble::Member {
  std::unique_ptr<Run> run;  // released once the member has ended
  MemberResult result;
  int64_t chunk = 0;  // steps planned for this round
};

Ensemble::Ensemble(const std::vector<RunOptions>& members) {
  if (members.empty()) throw InputError("tillsim run: an ensemble needs at least one input");
  // Every input read and checked first: a bad one is named before any lock is taken.
  std::vector<State> inputs;
  std::map<std::pair<std::string, std::string>, std::string> owner;  // (folder, name) -> input
  for (const RunOptions& opt : members) {
    inputs.push_back(load_run_input(opt));
    const std::string& name = inputs.back().name;
    const auto [it, fresh] = owner.emplace(std::make_pair(folder_key(opt.output_dir), name), opt.input);
    if (!fresh)
      throw InputError(opt.input + ": meta/name is '" + name + "', as in " + it->second + ": two runs of one name in " +
                       opt.output_dir +
                       " would write the same files; give one of them another meta/name or run it apart");
  }
  std::vector<std::unique_ptr<Run>> runs;
  for (size_t i = 0; i < members.size(); ++i) runs.push_back(std::make_unique<Run>(members[i], std::move(inputs[i])));
  check_members_memory(members, runs);  // before any member writes or allocates
  members_.resize(members.size());
  for (size_t i = 0; i < members.size(); ++i) {
    members_[i].run = std::move(runs[i]);
    members_[i].result.name = members_[i].run->name();
    members_[i].result.input = members[i].input;
  }
}

Ensemble::~Ensemble() = default;

template <class F>
void Ensemble::guarded(Member& m, F&& f) {
  const auto fail = [&m](const std::string& why, bool internal) {
    m.result.failed = true;
    m.result.internal = internal;
    m.result.failure = why;
    std::cerr << "tillsim: " << (internal ? "internal error: " : "run failed: ") << m.result.name << ": " << why
              << "\n";
  };
  try {
    f(*m.run);
    if (m.run->running()) return;
    m.result.summary = m.run->summary();
  } catch (const RunError& e) {
    fail(e.what(), false);
  } catch (const InputError& e) {
    fail(e.what(), false);
  } catch (const std::bad_alloc&) {
    fail(m.result.input + ": out of memory (an allocation failed): run fewer members in one process", false);
  } catch (const std::filesystem::filesystem_error& e) {
    fail(e.what(), false);
  } catch (const std::exception& e) {
    fail(e.what(), true);
  }
  m.run.reset();  // ended: its backend's memory and its lock go now
}

std::vector<MemberResult> Ensemble::run() {
  for (Member& m : members_) guarded(m, [](Run& r) { r.start(); });
  while (advance_round()) {}
  std::vector<MemberResult> out;
  for (Member& m : members_) out.push_back(m.result);
  return out;
}

bool Ensemble::advance_round() {
  for (Member& m : members_)
    if (m.run) guarded(m, [&m](Run& r) { m.chunk = r.begin_chunk(); });
  advance_backends();
  bool any = false;
  for (Member& m : members_)
    if (m.run) {
      guarded(m, [](Run& r) { r.end_chunk(); });
      any = any || m.run != nullptr;
    }
  return any;
}

void Ensemble::advance_backends() {
  for (Member& m : members_)
    if (m.run) guarded(m, [&m](Run& r) { r.advance_backend(m.chunk); });
}

int ensemble_exit_status(const std::vector<MemberResult>& results) {
  bool failed = false, wall_limit = false;
  int signal = 0;
  for (const MemberResult& r : results) {
    if (r.internal) return kExitInternal;
    failed = failed || r.failed;
    if (r.failed) continue;
    if (r.summary.signal && !signal) signal = r.summary.signal;
    wall_limit = wall_limit || r.summary.stop_reason == "wall limit";
  }
  if (failed) return kExitRunFailed;
  if (signal) return 128 + signal;
  if (wall_limit) return kExitWallLimit;
  return 0;
}

}  // namespace tillsim
