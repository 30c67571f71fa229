// The tillsim program: run | info | bench.
#include <CLI/CLI.hpp>
#include <iostream>

#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/info.h"
#if __has_include("tillsim/bench.h")
#include "tillsim/bench.h"
#define TILLSIM_HAVE_BENCH 1
#endif

int main(int argc, char** argv) {
  using namespace tillsim;
  CLI::App app{"tillsim: DEM of water-saturated glacial till with a Darcy pore-pressure solver"};
  app.require_subcommand(1);

  RunOptions run;
  double t_end = -1;
  auto* cmd_run = app.add_subcommand("run", "run a simulation from an input file or continue from a snapshot");
  cmd_run->add_option("file", run.input, "input/NAME.bin, or output/NAME.outputNNNNN.bin to continue")
      ->required()
      ->check(CLI::ExistingFile);
  cmd_run->add_option("--backend", run.backend, "cpu, cuda or auto (GPU when usable)")
      ->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  cmd_run->add_option("--device", run.device, "CUDA device index");
  cmd_run->add_option("--output-dir", run.output_dir, "where snapshots and the status file go");
  cmd_run->add_option("--t-end", t_end, "new end time in s (continue a run beyond its old end)");
  cmd_run->add_flag("--quiet", run.quiet, "no progress lines");
  cmd_run->add_flag("--force", run.force, "accept a time step above the stability bound");

  std::string info_file;
  auto* cmd_info = app.add_subcommand("info", "print what a file holds and the derived numbers");
  cmd_info->add_option("file", info_file, "a tillsim .bin file")->required()->check(CLI::ExistingFile);

#if defined(TILLSIM_HAVE_BENCH)
  BenchOptions bench;
  auto* cmd_bench = app.add_subcommand("bench", "time steps of a dense in-memory packing");
  cmd_bench->add_option("--grains", bench.grains, "number of grains");
  cmd_bench->add_option("--steps", bench.steps, "timed steps");
  cmd_bench->add_option("--warmup", bench.warmup, "untimed steps first");
  cmd_bench->add_option("--backend", bench.backend, "cpu, cuda or auto")->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  cmd_bench->add_option("--device", bench.device, "CUDA device index");
#endif

  CLI11_PARSE(app, argc, argv);
  try {
    if (cmd_run->parsed()) {
      if (t_end >= 0) run.t_end = t_end;
      run_simulation(run);
    } else if (cmd_info->parsed()) {
      print_info(read_state(info_file), info_file, std::cout);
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
