// The tillsim program: run | info | vtk | schema | bench.
#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <iostream>

#include "backend_flags.h"
#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"
#include "tillsim/schema.h"
#include "tillsim/vtk_writer.h"
#if __has_include("tillsim/bench.h")
#include "tillsim/bench.h"
#define TILLSIM_HAVE_BENCH 1
#endif

namespace {

// The signal that asked the run to stop (0: none); the run reads it after every chunk of steps.
std::atomic<int> g_stop_signal{0};
extern "C" void on_stop_signal(int sig) { g_stop_signal.store(sig); }

}  // namespace

int main(int argc, char** argv) {
  using namespace tillsim;
  CLI::App app{"tillsim: DEM of water-saturated glacial till with a Darcy pore-pressure solver"};
  app.require_subcommand(1);
  app.option_defaults()->always_capture_default();  // --help shows every option's default

  RunOptions run;
  double t_end = -1;
  auto* cmd_run = app.add_subcommand("run", "run a simulation from an input file or continue from a snapshot");
  cmd_run->add_option("file", run.input, "input/NAME.bin, or output/NAME.outputNNNNN.bin to continue")
      ->required()
      ->check(CLI::ExistingFile);
  cmd_run->add_option("--backend", run.backend, "cpu, cuda or auto (GPU when usable)")
      ->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  add_backend_flags(*cmd_run, run.backend_options);
  cmd_run->add_option("--output-dir", run.output_dir, "where snapshots and the status file go");
  cmd_run->add_option("--t-end", t_end, "new end time in s (continue a run beyond its old end)")
      ->default_str("the file's");
  cmd_run->add_flag("--quiet", run.quiet, "no progress lines");
  cmd_run->add_flag("--force", run.force, "accept a time step above the stability bound");
  cmd_run->add_flag("--vtk", run.vtk, "also write VTK files for ParaView beside each snapshot (.vtu, .vtp, .pvd)");
  cmd_run->add_flag("--vtk-ascii", run.vtk_ascii, "VTK data as ASCII instead of compressed binary (debugging)");
  cmd_run
      ->add_option("--max-wall", run.max_wall_s,
                   "stop after this many wall-clock seconds with a snapshot to continue from (exit status 75)")
      ->check(CLI::PositiveNumber)
      ->default_str("none");

  std::string info_file;
  auto* cmd_info = app.add_subcommand("info", "print what a file holds and the derived numbers");
  cmd_info->add_option("file", info_file, "a tillsim .bin file")->required()->check(CLI::ExistingFile);

  std::vector<std::string> vtk_files;
  VtkConvertOptions vtk_conv;
  auto* cmd_vtk = app.add_subcommand("vtk", "convert snapshots to VTK files for ParaView (.vtu, .vtp, .pvd)");
  cmd_vtk->add_option("files", vtk_files, "output/NAME.outputNNNNN.bin snapshots (any subset)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd_vtk->add_option("--output-dir", vtk_conv.output_dir, "where the VTK files go")
      ->default_str("beside each snapshot");
  cmd_vtk->add_option("--jobs", vtk_conv.jobs, "snapshots converted at once (0: all CPU cores)")
      ->check(CLI::NonNegativeNumber);
  cmd_vtk->add_flag("--vtk-ascii", vtk_conv.vtk.ascii, "ASCII data instead of compressed binary (debugging)");
  cmd_vtk->add_flag("--quiet", vtk_conv.quiet, "no line per file");

  bool schema_json = false;
  auto* cmd_schema = app.add_subcommand("schema", "print the per-grain fields and the file sections this build stores");
  cmd_schema->add_flag("--json", schema_json, "as JSON (the only form)")->required();

#if defined(TILLSIM_HAVE_BENCH)
  BenchOptions bench;
  auto* cmd_bench = app.add_subcommand("bench", "time steps of a dense in-memory packing");
  cmd_bench->add_option("--grains", bench.grains, "number of grains");
  cmd_bench->add_option("--steps", bench.steps, "timed steps");
  cmd_bench->add_option("--warmup", bench.warmup, "untimed steps first");
  cmd_bench->add_option("--backend", bench.backend, "cpu, cuda or auto")->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  add_backend_flags(*cmd_bench, bench.backend_options);
  cmd_bench->add_flag("--fluid", bench.fluid, "add the pore-pressure grid (the seed's scaled fluid)");
  cmd_bench->add_option("--fluid-cell", bench.fluid_cell, "fluid cell edge in grain diameters");
  cmd_bench->add_option("--fluid-every", bench.fluid_every, "fluid step every N grain steps");
  cmd_bench->add_option("--fluid-solver", bench.fluid_solver, "chebyshev or jacobi")
      ->check(CLI::IsMember({"chebyshev", "jacobi"}));
#endif

  CLI11_PARSE(app, argc, argv);
  try {
    if (cmd_run->parsed()) {
      if (t_end >= 0) run.t_end = t_end;
      if (run.vtk_ascii) run.vtk = true;
      // A run ended by SIGINT/SIGTERM has written its final snapshot, but is not complete:
      // exit 128 + signal (the shell convention) so batch scripts do not take it for finished.
      run.stop_signal = &g_stop_signal;
      std::signal(SIGINT, on_stop_signal);
      std::signal(SIGTERM, on_stop_signal);
      const RunSummary sum = run_simulation(run);
      if (sum.signal) return 128 + sum.signal;
      if (sum.stop_reason == "wall limit") {
        std::cerr << "tillsim: stopped at the wall-clock limit (--max-wall); continue with: tillsim run "
                  << sum.last_file << "\n";
        return kExitWallLimit;
      }
    } else if (cmd_info->parsed()) {
      print_info(read_state(info_file), info_file, std::cout);
    } else if (cmd_vtk->parsed()) {
      convert_snapshots_to_vtk(vtk_files, vtk_conv);
    } else if (cmd_schema->parsed()) {
      print_schema_json(std::cout);
    }
#if defined(TILLSIM_HAVE_BENCH)
    else if (cmd_bench->parsed()) {
      return run_bench(bench, std::cout);
    }
#endif
  } catch (const InputError& e) {
    std::cerr << "tillsim: error: " << e.what() << "\n";
    return 2;
  } catch (const RunError& e) {
    std::cerr << "tillsim: run failed: " << e.what() << "\n";
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "tillsim: internal error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
