// The tillsim program: run | info | vtk | schema | bench.
#include <CLI/CLI.hpp>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <limits>
#include <new>

#include "backend_flags.h"
#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"
#include "tillsim/limits.h"
#include "tillsim/schema.h"
#include "tillsim/vtk_writer.h"
#if __has_include("tillsim/bench.h")
#include "tillsim/bench.h"
#define TILLSIM_HAVE_BENCH 1
#endif

namespace {

using namespace tillsim;

// Exit statuses (README "Exit status"): bad input (file, option, command line), a run that cannot
// go on (including not enough memory), a bug.
constexpr int kExitBadInput = 2;
constexpr int kExitRunFailed = 3;
constexpr int kExitInternal = 1;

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

// The subcommands and the values their options fill. CLI11 keeps pointers to these members, so
// one Commands lives in main for the whole parse and run.
struct Commands {
  CLI::App* run = nullptr;
  RunOptions run_options;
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
  BenchOptions bench_options;
#endif
};

void add_run_command(CLI::App& app, Commands& c) {
  RunOptions& run = c.run_options;
  auto* cmd = app.add_subcommand("run", "run a simulation from an input file or continue from a snapshot");
  // (The file is checked by the reader: one line naming it, exit status 2.)
  cmd->add_option("file", run.input, "input/NAME.bin, or output/NAME.outputNNNNN.bin to continue")->required();
  cmd->add_option("--backend", run.backend, "cpu, cuda or auto (GPU when usable)")
      ->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  add_backend_flags(*cmd, run.backend_options);
  cmd->add_option("--output-dir", run.output_dir, "where snapshots and the status file go");
  c.t_end_option = cmd->add_option("--t-end", c.t_end, "new end time in s (continue a run beyond its old end)")
                       ->check(finite_number(0, false, "s"))
                       ->default_str("the file's");
  cmd->add_flag("--quiet", run.quiet, "no progress lines");
  cmd->add_flag("--force", run.force, "accept a time step above the stability bound");
  cmd->add_flag("--vtk", run.vtk, "also write VTK files for ParaView beside each snapshot (.vtu, .vtp, .pvd)");
  cmd->add_flag("--vtk-ascii", run.vtk_ascii, "VTK data as ASCII instead of compressed binary (debugging)");
  cmd->add_option("--max-wall", run.max_wall_s,
                  "stop after this many wall-clock seconds with a snapshot to continue from (exit status 75)")
      ->check(finite_number(0, true, "s"))
      ->default_str("none");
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
  cmd->add_option("files", c.vtk_files, "output/NAME.outputNNNNN.bin snapshots (any subset)")->required();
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
  add_backend_flags(*cmd, bench.backend_options);
  cmd->add_flag("--fluid", bench.fluid, "add the pore-pressure grid (the seed's scaled fluid)");
  cmd->add_option("--fluid-cell", bench.fluid_cell, "fluid cell edge in grain diameters")
      ->check(finite_number(0, true, "grain diameters"));
  cmd->add_option("--fluid-every", bench.fluid_every, "fluid step every N grain steps")->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--fluid-solver", bench.fluid_solver, "chebyshev or jacobi")
      ->check(CLI::IsMember({"chebyshev", "jacobi"}));
  c.bench = cmd;
}
#endif

// `tillsim run`: 0 when the run reached its end or a stop rule, 128 + signal when a signal
// stopped it, kExitWallLimit at the --max-wall limit.
int execute_run(Commands& c) {
  RunOptions& run = c.run_options;
  if (c.t_end_option->count() > 0) run.t_end = c.t_end;
  if (run.vtk_ascii) run.vtk = true;
  // A run ended by SIGINT/SIGTERM has written its final snapshot, but is not complete:
  // exit 128 + signal (the shell convention) so batch scripts do not take it for finished.
  run.stop_signal = &g_stop_signal;
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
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
  if (c.run->parsed()) return c.run_options.input;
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
  CLI::App app{"tillsim: DEM of water-saturated glacial till with a Darcy pore-pressure solver"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // --help shows every option's default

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
    return report_parse_error(app, e);
  }
  return execute_reporting_errors(commands);
}
