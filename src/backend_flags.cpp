#include "backend_flags.h"

#include <exception>
#include <string>

#include "tillsim/error.h"

namespace tillsim {

namespace {

// An option whose value a parse_* function turns into an enum; its InputError becomes a CLI11
// usage error (one line, exit status 2, as for any other bad option).
template <class E, class Parse>
CLI::Option* add_named(CLI::App& cmd, const std::string& flag, E& target, Parse parse, const std::string& help,
               const std::string& names) {
  return cmd.add_option_function<std::string>(
         flag,
         [&target, parse](const std::string& v) {
           try {
             target = parse(v);
           } catch (const InputError& e) {
             throw CLI::ValidationError(e.what());
           }
         },
         help + " (" + names + ")")
      ->default_str(to_string(target))
      ->type_name("NAME");
}

}  // namespace

BackendFlags add_backend_flags(CLI::App& cmd, BackendOptions& o) {
  BackendFlags f;
  f.device =
      cmd.add_option("--device", o.device, "CUDA device index")->check(CLI::Range(0, 1023))->capture_default_str();
  f.gather = add_named(cmd, "--gather", o.gather, parse_gather,
            "contact gather of the CUDA backend, all with the same bits: auto by grain count, one thread "
            "per grain, or N lanes per grain",
            gather_names());
  f.fluid_solve = add_named(cmd, "--fluid-solve", o.fluid_solve, parse_fluid_solve,
            "Jacobi solve of the CUDA fluid stage, all with the same bits: auto, the one-block solve with the "
            "grid in shared memory or in global memory, or batches of sweep kernels",
            fluid_solve_names());
  f.no_graphs = cmd.add_flag_callback(
      "--no-graphs", [&o] { o.graphs = false; },
      "CUDA backend: launch every kernel directly instead of replaying CUDA graphs (default: graphs)");
  f.watchdog_scan = add_named(cmd, "--watchdog-scan", o.watchdog_scan, parse_watchdog_scan,
            "where the CUDA backend's watchdog scans: on the device, or on the host after a download",
            watchdog_scan_names());
  cmd.add_option("--memory-limit", o.memory_limit_bytes,
                 "host memory the CPU backend may allocate, bytes (0: the least of MemAvailable, ulimit -v and -d, "
                 "and the cgroup's limit)")
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {  // (CLI11 would wrap "-5" around to 2^64 - 5)
            const bool digits = !v.empty() && v.find_first_not_of("0123456789") == std::string::npos;
            return digits ? std::string() : "'" + v + "' is not a whole number of bytes >= 0";
          },
          ""))
      ->capture_default_str()
      ->type_name("BYTES");
  add_named(cmd, "--neighbour-list", o.neighbour_list, parse_neighbour_list,
            "contact search: the 27-cell walk every step, or a Verlet list rebuilt when a grain has moved "
            "half the skin (the same contacts, forces within round-off; the CPU and CUDA backends give the "
            "same bits with either; required under mpirun with several ranks)",
            neighbour_list_names());
  f.skin = cmd.add_option("--skin", o.skin,
                          "skin of the Verlet list, a fraction of the largest grain diameter, in (0, 1]")
      ->check(CLI::Validator(
          [](std::string& v) -> std::string {
            try {
              size_t used = 0;
              const double x = std::stod(v, &used);
              if (used == v.size()) return skin_problem(x);
            } catch (const std::exception&) {}
            return "--skin '" + v + "': the skin is a fraction of the largest grain diameter in (0, 1], e.g. 0.1";
          },
          ""))
      ->capture_default_str()
      ->type_name("FRACTION");
  f.threads = cmd.add_option("--threads", o.threads,
                             "OpenMP threads of the CPU backend (0: OMP_NUM_THREADS, else one per core; "
                             "waiting threads spin at each barrier: on a shared machine give 1 or run with "
                             "OMP_WAIT_POLICY=passive)")
                  ->check(CLI::NonNegativeNumber)
                  ->capture_default_str();
  return f;
}

std::string orphan_flag_message(const CLI::Option& flag, const std::string& needed, const std::string& why) {
  const std::string name = flag.get_name();
  std::string given = name;
  if (flag.get_items_expected_max() > 0 && !flag.results().empty()) given += " " + flag.results().back();
  return given + " means something only with " + needed + " (" + why + "): use " + needed + ", or leave " + name +
         " out";
}

void check_backend_flags(const BackendFlags& f, const std::string& backend, const BackendOptions& o) {
  if (f.skin->count() > 0 && o.neighbour_list != BackendOptions::NeighbourList::Verlet)
    throw CLI::ValidationError(orphan_flag_message(
        *f.skin, "--neighbour-list verlet",
        "the skin of the Verlet list; this run has the cell walk, --neighbour-list cells"));
  if (backend == "cpu")
    for (const CLI::Option* cuda : {f.device, f.gather, f.fluid_solve, f.no_graphs, f.watchdog_scan})
      if (cuda->count() > 0)
        throw CLI::ValidationError(orphan_flag_message(
            *cuda, "--backend cuda (or auto)", "a choice of the CUDA backend, which --backend cpu does not run"));
  if (backend == "cuda" && f.threads->count() > 0)
    throw CLI::ValidationError(orphan_flag_message(
        *f.threads, "--backend cpu (or auto)", "the CPU backend's OpenMP threads; --backend cuda does not run it"));
}

}  // namespace tillsim
