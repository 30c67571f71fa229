// The tillsim program: run | info | vtk | schema | bench.
#include <CLI/CLI.hpp>
#include <signal.h>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <limits>
#include <new>

#include "backend_flags.h"
#include "mpi/decomposed.h"
#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"
#include "tillsim/limits.h"
#include "tillsim/run/ensemble.h"
#include "tillsim/run/input_list.h"
#include "tillsim/run/progress.h"
#include "tillsim/schema.h"
#include "tillsim/version.h"
#include "tillsim/vtk_writer.h"
#if __has_include("tillsim/bench.h")
#include "tillsim/bench.h"
#define TILLSIM_HAVE_BENCH 1
#endif

namespace {

using namespace tillsim;

// A number option that must be finite and above `lo` (or at least `lo` when !strict): CLI11 would
// take "nan", "inf" and negative values. The message names the option (CLI11 prefixes it).
CLI::Validator finite_number(double lo, bool strict, const std::string& unit) {
  const std::string want = std::string("a finite number ") + (strict ? "> " : ">= ") + CLI::detail::to_string(lo) +
                           (unit.empty() ? "" : " (" + unit + ")");
  return CLI::Validator(
      [=](std::string& v) -> std::string {
        char* end = nullptr;
        const double x = std::strtod(v.c_str(), &end);
        const bool ok = end != v.c_str() && *end == 0 && std::isfinite(x) && (strict ? x > lo : x >= lo);
        return ok ? std::string() : "'" + v + "' is not " + want;
      },
      want);
}

// The signal that asked the run to stop (0: none); the run reads it after every chunk of steps.
std::atomic<int> g_stop_signal{0};
extern "C" void on_stop_signal(int sig) { g_stop_signal.store(sig); }

// First thing in main, before anything that takes time: a SIGINT/SIGTERM at any moment of a
// run only asks it to stop, and it ends with a final snapshot and its status. They are also
// unblocked, so that one sent while the program was starting with them blocked (a launcher's
// mask is inherited) is delivered now. SIGXFSZ is ignored: past a file-size limit (ulimit -f) a
// write then fails (EFBIG) and the run ends with "failed: ..." instead of dying mid-write.
void catch_stop_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::signal(SIGXFSZ, SIG_IGN);
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  sigprocmask(SIG_UNBLOCK, &stop, nullptr);
}

// The subcommands other than `run` have no final snapshot to write: the default handlers again,
// and a signal caught while the command line was read acts now.
void release_stop_signals() {
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (const int sig = g_stop_signal.load()) std::raise(sig);
}

// The subcommands and the values their options fill. CLI11 keeps pointers to these members, so
// one Commands lives in main for the whole parse and run.
struct Commands {
  CLI::App* run = nullptr;
  BackendFlags run_flags;
  RunOptions run_options;  // of every input (each one's own input file)
  std::vector<std::string> run_files;
  std::string run_list;  // --inputs: a file naming more inputs
  CLI::Option* t_end_option = nullptr;
  double t_end = 0;  // s; used when --t-end was given

  CLI::App* info = nullptr;
  std::string info_file;

  CLI::App* vtk = nullptr;
  std::vector<std::string> vtk_files;
  VtkConvertOptions vtk_options;

  CLI::App* schema = nullptr;
  bool schema_json = false;

#if defined(TILLSIM_HAVE_BENCH)
  CLI::App* bench = nullptr;
  BackendFlags bench_flags;
  BenchOptions bench_options;
#endif
};

void add_run_command(CLI::App& app, Commands& c) {
  RunOptions& run = c.run_options;
  auto* cmd = app.add_subcommand(
      "run", "run a simulation from an input file or continue from a snapshot; several: an ensemble in one process");
  // (The file is checked by the reader: one line naming it, exit status 2.)
  cmd->add_option("files", c.run_files,
                  "input/NAME.bin, or output/NAME.outputNNNNN.bin to continue; several: an ensemble, run in turn "
                  "in this process, each with its own outputs")
      ->default_str("");
  cmd->add_option("--inputs", c.run_list,
                  "a text file naming more inputs, one per line ('#' comments; paths relative to the file)")
      ->check(CLI::ExistingFile)
      ->default_str("none");
  cmd->callback([&c] {
    if (c.run_files.empty() && c.run_list.empty())
      throw CLI::RequiredError("an input file (input/NAME.bin, several, or --inputs LIST)");
    check_backend_flags(c.run_flags, c.run_options.backend, c.run_options.backend_options);
  });
  cmd->add_option("--backend", run.backend, "cpu, cuda or auto (GPU when usable)")
      ->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  c.run_flags = add_backend_flags(*cmd, run.backend_options);
  cmd->add_option_function<std::string>(
         "--ranks-xy",
         [&run](const std::string& v) {
           try {
             run.backend_options.ranks_xy = parse_rank_grid(v);
           } catch (const InputError& e) {
             throw CLI::ValidationError(e.what());
           }
         },
         "under mpirun: the grid of MPI ranks over x and y, px x py = the rank count (e.g. 2x2; 4x1: slabs "
         "along x)")
      ->default_str("chosen for the least ghost surface")
      ->type_name("PXxPY");
  cmd->add_option("--output-dir", run.output_dir, "where the snapshots, status file, run log and lock go");
  c.t_end_option = cmd->add_option("--t-end", c.t_end, "new end time in s (continue a run beyond its old end)")
                       ->check(finite_number(0, false, "s"))
                       ->default_str("the file's");
  cmd->add_flag("--quiet", run.quiet, "no progress lines");
  cmd->add_flag("--force", run.force,
                "accept a time step above the stability bound, or a grain-pressure coupling above its limit");
  cmd->add_flag("--vtk", run.vtk, "also write VTK files for ParaView beside each snapshot (.vtu, .vtp, .pvd)");
  cmd->add_flag("--vtk-ascii", run.vtk_ascii, "VTK data as ASCII instead of compressed binary (debugging)");
  cmd->add_option("--log-every", run.log_every, "steps between rows of the run log OUTPUT_DIR/NAME.log.tsv (0: no log)")
      ->check(CLI::NonNegativeNumber)
      ->default_str("at most ~500 rows");
  cmd->add_option("--stop-wall-factor", run.stop_rest.wall_factor,
                  "the consolidation stop needs the wall's |v_z|/h below this times stop/rate over the window")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--stop-grain-factor", run.stop_rest.grain_factor,
                  "the consolidation stop needs the free grains' rms speed / h below this times stop/rate")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  auto* cont = cmd->add_flag_function(
      "--continue", [&run](std::int64_t) { run.existing = ExistingOutputs::kContinue; },
      "carry on the series of this name in --output-dir from its newest snapshot (from the input when "
      "there is none; a finished run says so and exits 0)");
  cmd->add_flag_function(
         "--overwrite", [&run](std::int64_t) { run.existing = ExistingOutputs::kOverwrite; },
         "first remove the snapshots (and status, run log, crash and VTK files) of an earlier run of this name "
         "in --output-dir that this run would overwrite or leave in its series")
      ->excludes(cont);
  cmd->add_option("--max-wall", run.max_wall_s,
                  "stop after this many wall-clock seconds with a snapshot to continue from (exit status 75)")
      ->check(finite_number(0, true, "s"))
      ->default_str("none");
  cmd->footer(
      "Several processes: mpirun -n 4 tillsim run NAME.bin --neighbour-list verlet (or srun --ntasks 4 ...) "
      "decomposes one run into a grid of bricks along x and y (--ranks-xy, else chosen), one per rank, with "
      "OpenMP threads (--threads) inside each; its files are byte for byte those of one rank with "
      "--neighbour-list verlet, which it needs. Not yet under several ranks: --backend cuda, ensembles. Each "
      "brick must be at least 2 r_max (1 + skin) wide (with the fluid: of whole cells). See docs/parallel.md.");
  c.run = cmd;
}

void add_info_command(CLI::App& app, Commands& c) {
  auto* cmd = app.add_subcommand("info", "print what a file holds and the derived numbers");
  cmd->add_option("file", c.info_file, "a tillsim .bin file")->required();
  c.info = cmd;
}

void add_vtk_command(CLI::App& app, Commands& c) {
  VtkConvertOptions& conv = c.vtk_options;
  auto* cmd = app.add_subcommand("vtk", "convert snapshots to VTK files for ParaView (.vtu, .vtp, .pvd)");
  cmd->add_option("files", c.vtk_files, "output/NAME.outputNNNNN.bin snapshots (any subset)")
      ->default_str("")
      ->required();
  cmd->add_option("--output-dir", conv.output_dir, "where the VTK files go")->default_str("beside each snapshot");
  cmd->add_option("--jobs", conv.jobs, "snapshots converted at once (0: all CPU cores)")->check(CLI::Range(0, 4096));
  cmd->add_flag("--vtk-ascii", conv.vtk.ascii, "ASCII data instead of compressed binary (debugging)");
  cmd->add_flag("--quiet", conv.quiet, "no line per file");
  c.vtk = cmd;
}

void add_schema_command(CLI::App& app, Commands& c) {
  auto* cmd = app.add_subcommand("schema", "print the per-grain fields and the file sections this build stores");
  cmd->add_flag("--json", c.schema_json, "as JSON (the only form)")->required();
  c.schema = cmd;
}

#if defined(TILLSIM_HAVE_BENCH)
void add_bench_command(CLI::App& app, Commands& c) {
  BenchOptions& bench = c.bench_options;
  auto* cmd = app.add_subcommand("bench", "time steps of a dense in-memory packing");
  cmd->add_option("--grains", bench.grains, "number of grains")->check(CLI::Range(uint64_t(1), uint64_t(1) << 32));
  cmd->add_option("--steps", bench.steps, "timed steps")->check(CLI::Range(int64_t(1), int64_t(1) << 40));
  cmd->add_option("--warmup", bench.warmup, "untimed steps first")->check(CLI::Range(int64_t(0), int64_t(1) << 40));
  cmd->add_option("--backend", bench.backend, "cpu, cuda or auto")->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  c.bench_flags = add_backend_flags(*cmd, bench.backend_options);
  cmd->add_flag("--fluid", bench.fluid, "add the pore-pressure grid (the seed's scaled fluid)");
  CLI::Option* fluid_settings[] = {
      cmd->add_option("--fluid-cell", bench.fluid_cell, "with --fluid: fluid cell edge in grain diameters")
          ->check(finite_number(0, true, "grain diameters")),
      cmd->add_option("--fluid-every", bench.fluid_every, "with --fluid: fluid step every N grain steps")
          ->check(CLI::Range(1, 1 << 20)),
      cmd->add_option("--fluid-solver", bench.fluid_solver, "with --fluid: chebyshev or jacobi")
          ->check(CLI::IsMember({"chebyshev", "jacobi"}))};
  cmd->callback([&c, fluid_settings] {
    check_backend_flags(c.bench_flags, c.bench_options.backend, c.bench_options.backend_options);
    for (const CLI::Option* f : fluid_settings)
      if (f->count() > 0 && !c.bench_options.fluid)
        throw CLI::ValidationError(orphan_flag_message(*f, "--fluid", "a setting of the bench's pore-pressure grid"));
  });
  cmd->add_option("--copies", bench.copies,
                  "also time this many copies of the packing as an ensemble (one process, advanced in turn)")
      ->check(CLI::Range(1, 4096));
  c.bench = cmd;
}
#endif

// The inputs of `tillsim run`: the files given, then those of the --inputs list.
std::vector<std::string> run_inputs(const Commands& c) {
  std::vector<std::string> in = c.run_files;
  if (!c.run_list.empty())
    for (std::string& p : read_input_list(c.run_list)) in.push_back(std::move(p));
  return in;
}

std::string subject(const Commands& c);

// `tillsim run` of several inputs: ensemble_exit_status, with a line naming the members stopped
// at the wall-clock limit and how to continue them.
int execute_ensemble(const RunOptions& run, const std::vector<std::string>& inputs) {
  std::vector<RunOptions> members;
  for (const std::string& in : inputs) {
    members.push_back(run);
    members.back().input = in;
    members.back().name_lines = true;
  }
  const std::vector<MemberResult> results = Ensemble(members).run();
  std::string walled;
  int finished = 0, failed = 0;
  for (const MemberResult& r : results) {
    failed += r.failed ? 1 : 0;
    const bool stopped = !r.failed && run_end_state(r.summary).rfind("stopped", 0) == 0;
    finished += !r.failed && !stopped ? 1 : 0;
    if (!r.failed && r.summary.stop_reason == "wall limit") walled += (walled.empty() ? "" : ", ") + r.name;
  }
  const int status = ensemble_exit_status(results);
  if (!walled.empty())
    std::cerr << "tillsim: stopped at the wall-clock limit (--max-wall): " << walled
              << "; continue with the same command and --continue\n";
  if (!run.quiet || status != 0)
    std::cerr << "tillsim: ensemble of " << results.size() << " runs: " << finished << " finished, "
              << results.size() - size_t(finished + failed) << " stopped, " << failed << " failed; exit status "
              << status << "\n";
  return status;
}

// `tillsim run`: 0 when the run reached its end or a stop rule (or had already), 128 + signal
// when a signal stopped it, kExitWallLimit at the --max-wall limit; several inputs:
// execute_ensemble.
int execute_run(Commands& c) {
  RunOptions& run = c.run_options;
  if (c.t_end_option->count() > 0) run.t_end = c.t_end;
  if (run.vtk_ascii) run.vtk = true;
  // A run ended by SIGINT/SIGTERM has written its final snapshot, but is not complete:
  // exit 128 + signal (the shell convention) so batch scripts do not take it for finished.
  run.stop_signal = &g_stop_signal;
  const std::vector<std::string> inputs = run_inputs(c);
  if (inputs.size() > 1 && run.backend_options.mpi_ranks > 1)
    throw InputError(subject(c) + ": an ensemble of " + std::to_string(inputs.size()) + " inputs does not run over " +
                     std::to_string(run.backend_options.mpi_ranks) +
                     " MPI ranks: give one input per mpirun, or run the ensemble without mpirun");
  if (inputs.size() > 1) return execute_ensemble(run, inputs);
  run.input = inputs.front();
  const RunSummary sum = run_simulation(run);
  if (sum.signal) return 128 + sum.signal;
  if (sum.stop_reason == "wall limit") {
    std::cerr << "tillsim: stopped at the wall-clock limit (--max-wall); continue with: tillsim run " << sum.last_file
              << "\n";
    return kExitWallLimit;
  }
  return 0;
}

// Runs the parsed subcommand; its exit status.
int execute(Commands& c) {
  if (c.run->parsed()) return execute_run(c);
  release_stop_signals();
  if (c.info->parsed()) {
    print_info(read_state(c.info_file), c.info_file, std::cout);
  } else if (c.vtk->parsed()) {
    convert_snapshots_to_vtk(c.vtk_files, c.vtk_options);
  } else if (c.schema->parsed()) {
    print_schema_json(std::cout);
  }
#if defined(TILLSIM_HAVE_BENCH)
  else if (c.bench->parsed()) {
    return run_bench(c.bench_options, std::cout);
  }
#endif
  return 0;
}

// The file(s) the parsed subcommand works on, for a message that has no other subject.
std::string subject(const Commands& c) {
  if (c.run->parsed()) {
    if (!c.run_options.input.empty()) return c.run_options.input;
    const size_t n = c.run_files.size();
    return n == 1 ? c.run_files.front() : c.run_list.empty() ? std::to_string(n) + " inputs" : c.run_list;
  }
  if (c.info->parsed()) return c.info_file;
  if (c.vtk->parsed() && !c.vtk_files.empty())
    return c.vtk_files.front() + (c.vtk_files.size() > 1 ? " (of " + std::to_string(c.vtk_files.size()) + ")" : "");
  return "tillsim";
}

// execute() with the errors turned into exit statuses: 2 for bad input, 3 for a failed run (a
// failed allocation or file system operation included: the machine, not a bug), 1 for anything
// else (a bug). Every message is one line.
int execute_reporting_errors(Commands& c) {
  try {
    return execute(c);
  } catch (const InputError& e) {
    std::cerr << "tillsim: error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const RunError& e) {
    std::cerr << "tillsim: run failed: " << e.what() << "\n";
    return kExitRunFailed;
  } catch (const std::bad_alloc&) {
    const HostMemory m = host_memory_available(0);
    std::cerr << "tillsim: run failed: " << subject(c) << ": out of memory (an allocation failed; "
              << m.bytes / (1u << 20) << " MiB left under " << (m.limit.empty() ? "no known limit" : m.limit)
              << "): use a smaller input or a machine with more memory\n";
    return kExitRunFailed;
  } catch (const std::filesystem::filesystem_error& e) {
    std::cerr << "tillsim: run failed: " << e.what() << "\n";
    return kExitRunFailed;
  } catch (const std::exception& e) {
    std::cerr << "tillsim: internal error: " << e.what() << "\n";
    return kExitInternal;
  }
}

// "tillsim 0.1.0 (GIT DESCRIBE); VTK output on, CUDA backend off": the part in brackets when the
// build knew it, and what the build can do.
std::string version_text() {
  const std::string git = TILLSIM_GIT_DESCRIBE;
#if defined(TILLSIM_HAVE_CUDA)
  const char* cuda = "on";
#else
  const char* cuda = "off";
#endif
  return std::string("tillsim ") + TILLSIM_VERSION + (git.empty() ? "" : " (" + git + ")") + "; VTK output " +
         (vtk_available() ? "on" : "off") + ", CUDA backend " + cuda;
}

// A command-line error as one line ("tillsim: error: --t-end: 'nan' is not a finite number >= 0
// (s); see tillsim run --help"), exit status 2; --help prints the help (0).
int report_parse_error(const CLI::App& app, const CLI::ParseError& e) {
  if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
  std::string msg = e.what();
  for (char& ch : msg)
    if (ch == '\n') ch = ' ';
  while (!msg.empty() && msg.back() == ' ') msg.pop_back();
  std::string help = "tillsim --help";
  for (const CLI::App* sub : app.get_subcommands())
    if (sub->parsed()) help = "tillsim " + sub->get_name() + " --help";
  std::cerr << "tillsim: error: " << msg << "; see " << help << "\n";
  return kExitBadInput;
}

}  // namespace

int main(int argc, char** argv) {
  catch_stop_signals();
  // Under mpirun or srun every rank parses the same command line; rank 0 runs the command, the
  // others serve the backend of a `tillsim run` (docs/parallel.md) and print nothing.
  MpiSession mpi(&argc, &argv);
  if (!mpi.refusal().empty()) {  // every process refuses; rank 0 says why
    if (mpi.rank() == 0) std::cerr << "tillsim: error: " << mpi.refusal() << "\n";
    return kExitBadInput;
  }
  CLI::App app{"tillsim: DEM of water-saturated glacial till with a Darcy pore-pressure solver"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // --help shows every option's default
  app.set_version_flag("--version", version_text());

  Commands commands;
  add_run_command(app, commands);
  add_info_command(app, commands);
  add_vtk_command(app, commands);
  add_schema_command(app, commands);
#if defined(TILLSIM_HAVE_BENCH)
  add_bench_command(app, commands);
#endif

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return mpi.rank() == 0 ? report_parse_error(app, e) : e.get_exit_code();
  }
  if (mpi.rank() != 0) return commands.run->parsed() ? serve_decomposed_backend() : 0;
  commands.run_options.backend_options.mpi_ranks = mpi.size();
  const int status = execute_reporting_errors(commands);
  if (commands.run->parsed()) mpi.release_workers();  // (the other commands ran on rank 0 alone)
  return status;
}
