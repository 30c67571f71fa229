// `tillsim info`: what a file holds and the derived numbers (sphere's --dry).
#pragma once
#include <ostream>

#include "tillsim/state.h"

namespace tillsim {

struct DerivedNumbers {
  Real critical_dt = 0;        // sqrt(m_min/k_max), s
  Real auto_dt = 0;            // dt_eps * critical_dt, s
  Real mean_coordination = 0;  // grain-grain contacts per grain (walls excluded)
  Real porosity = 0;           // 1 - V_grains / V_box between the bottom and the top of the packing
  Real packing_height = 0;     // m
  int64_t steps_to_end = 0;    // with the file's dt (or the automatic one)
};

// Counts contacts geometrically (scan_overlaps: O(N) work and memory, whatever the domain).
// Needs a state that passed validate_state.
DerivedNumbers derive_numbers(const State& s);

void print_info(const State& s, const std::string& path, std::ostream& out);

}  // namespace tillsim
