// Backends of the parameterized suites by name: "cpu", "cuda" (automatic choices),
// "cuda:GATHER" (the CUDA backend with BackendOptions::gather forced, e.g. "cuda:lanes8") or
// "BACKEND:verlet" (BackendOptions::neighbour_list Verlet: "cpu:verlet", "cuda:verlet").
#pragma once
#include <memory>
#include <string>

#include "tillsim/backend.h"
#include "tillsim/backend_options.h"

namespace tillsim::test {

// The gathers every CUDA suite runs: one thread per grain, and the multi-lane gather at 8 lanes
// (the auto choice for small systems) and at 32 lanes (a whole warp per grain).
inline const std::string kCudaGathers[] = {"thread", "lanes8", "warp"};

// "cuda:lanes8" -> backend "cuda", gather "lanes8"; "cpu" -> "cpu", "".
inline std::string backend_of(const std::string& spec) { return spec.substr(0, spec.find(':')); }
inline std::string gather_of(const std::string& spec) {
  const size_t c = spec.find(':');
  return c == std::string::npos ? std::string() : spec.substr(c + 1);
}

// Options with the contact gather `gather` ("" = the auto choice).
inline BackendOptions gather_options(const std::string& gather) {
  BackendOptions o;
  if (!gather.empty()) o.gather = parse_gather(gather);
  return o;
}

// The options a spec names: a neighbour list ("cpu:verlet", "cuda:verlet"), else the CUDA gather.
inline BackendOptions spec_options(const std::string& spec) {
  const std::string what = gather_of(spec);
  if (backend_of(spec) != "cpu" && what != "verlet") return gather_options(what);
  BackendOptions o;
  if (!what.empty()) o.neighbour_list = parse_neighbour_list(what);
  return o;
}

// The backend a spec names, made with its options.
inline std::unique_ptr<Backend> make_backend_of(const std::string& spec) {
  return make_backend(backend_of(spec), spec_options(spec));
}

}  // namespace tillsim::test
