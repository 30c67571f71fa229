// The sums over the grains that a run reports between snapshots: the run log's energies, grain
// volume, packing top and contact count, and the stop criterion's rest test (the free grains'
// kinetic energy and mass). Each grain adds its terms (add_grain, the one definition of them);
// the sums are exact (ExactSum), so they depend on no order: one process sums its grains in any
// order, a decomposed run sums each rank's grains and adds the ranks' sums (merge), and both
// give the same bits.
#pragma once
#include <cstdint>
#include <limits>

#include "tillsim/exact_sum.h"
#include "tillsim/state.h"

namespace tillsim {

// What one grain contributes (its stored values).
struct GrainMotion {
  Real r = 0, z = 0;            // m
  Real vx = 0, vy = 0, vz = 0;  // m/s
  Real wx = 0, wy = 0, wz = 0;  // rad/s
  uint32_t flags = 0;           // FIXED / DRIVEN: not a free grain
  uint32_t contacts = 0;        // its grain-grain history rows (walls excluded)
};

struct GrainSums {
  ExactSum ke_translational, ke_rotational;  // sum of m |v|^2 / 2 and I |w|^2 / 2, J (m = rho 4/3 pi r^3 in double)
  ExactSum volume;                           // sum of 4/3 pi r^3, m^3
  ExactSum free_two_e, free_mass;            // free grains: sum of m v^2 + I w^2 (J) and of m (kg), in Real's m and I
  double highest = -std::numeric_limits<double>::infinity();  // m, the largest z + r (NaN ignored)
  uint64_t contacts = 0;                                      // grain-grain history rows
  uint64_t grains = 0;

  // Grain g's terms, with the grains' density rho (kg/m^3).
  void add_grain(const GrainMotion& g, Real rho);
  void merge(const GrainSums& other);
};

// The sums over the grains of s (history rows counted from s.history).
GrainSums grain_sums(const State& s);

}  // namespace tillsim
