// The critical time step of the contact law and the automatic choice of dt.
#pragma once
#include "tillsim/state.h"

namespace tillsim {

// sqrt(m_min / k_max) with k_max = E pi r_max (the stiffest contact: two largest grains or a wall), s.
Real critical_time_step(const State& s);

// Upper bound a user-given dt may have without --force: 0.2 * sqrt(m_min / k_max), s.
Real max_stable_time_step(const State& s);

// If params.dt == 0, set it to dt_eps * sqrt(m_min/k_max). Throws InputError when a given dt is
// above max_stable_time_step() and `force` is false.
void choose_time_step(State& s, bool force, const std::string& where);

}  // namespace tillsim
