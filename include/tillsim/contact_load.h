// The vertical contact load of each grain: sum over its contacts of |f_n . z|, the magnitudes of
// the vertical components of the normal contact forces, N. This is the "vertical compressive
// force" of the seed's eq. 6: mu times it is the frictional resistance of the grain's contacts to
// a horizontal push. (The net vertical contact force, by contrast, balances only the grain's own
// buoyant weight at rest, whatever load it carries.) A grain squeezed between two horizontal
// planes with normal forces N_top and N_top + W' has load 2 N_top + W'.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "tillsim/state.h"

namespace tillsim {

// Per grain (id order), from the positions, velocities and the contact partners of the history
// (the contacts of the last step; pairs no longer touching count zero), with the engine's
// normal contact law (contact_law.h, pair and wall geometry of contact_gather.h). Host only.
std::vector<Real> vertical_contact_load(const State& s);

// The same for rows 0 .. rows - 1 of a state that holds some of the grains (a rank's own grains,
// then copies of their partners): ids[k] is the id of row k, r_max (m) the largest radius of all
// the grains (the cell grid's minimum image). A partner not held counts zero.
std::vector<Real> vertical_contact_load(const State& s, size_t rows, const std::vector<uint32_t>& ids, Real r_max);

}  // namespace tillsim
