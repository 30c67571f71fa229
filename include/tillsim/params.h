// Simulation parameters: plain structs passed by value to every kernel (no globals, no __constant__).
// All quantities are SI.
#pragma once
#include "tillsim/fluid_params.h"
#include "tillsim/real.h"

namespace tillsim {

// Grain flags (bit field, stored per grain).
enum GrainFlag : uint32_t {
  kFlagFree = 0,
  kFlagFixed = 1u << 0,   // all velocities held at zero (e.g. a rough bottom layer)
  kFlagDriven = 1u << 1,  // v_x prescribed by the velocity profile, v_y = 0, w = 0, v_z free
};

// Contact partner codes in the history table. Grain partners are their (original) ids.
constexpr uint32_t kNoPartner = 0xFFFFFFFFu;
constexpr uint32_t kWallPartnerBase = 0xFFFFFFF0u;  // + wall index (0..kMaxWalls-1)
TILLSIM_HD inline bool is_wall_partner(uint32_t p) { return p >= kWallPartnerBase && p != kNoPartner; }

struct Material {
  Real E = Real(7e8);         // Young's modulus, Pa (two orders below quartz, as the paper)
  Real mu = Real(0.5);        // Coulomb friction coefficient, grain-grain and grain-wall (TopWall::mu)
  Real rho_s = Real(2600.0);  // grain material density, kg/m^3
  Real gamma_n = Real(0.0);   // optional normal viscous damping, N s/m (off in the paper's model)
};

struct Domain {
  Vec3 origin{0, 0, 0};  // m
  Vec3 length{1, 1, 1};  // m
  int periodic_x = 1;    // 1: periodic, 0: bounded by a fixed frictional side wall
  int periodic_y = 1;
};

// Top wall modes.
enum class TopWallMode : int32_t { kNone = 0, kFixed = 1, kStress = 2, kVelocity = 3 };

// Planar walls. Index order is fixed: the history table refers to walls by index.
enum WallIndex : int32_t { kWallBottom = 0, kWallTop = 1, kWallXMin = 2, kWallXMax = 3, kWallYMin = 4, kWallYMax = 5 };
constexpr int kMaxWalls = 6;

struct TopWall {
  int32_t mode = int32_t(TopWallMode::kNone);
  double z = 0;         // position, m: a double in every build, like the clock (physics/clock.h)
  Real vz = 0;          // velocity, m/s
  Real mass = 1;        // kg (stress mode integrates m_w a_w = F_grains - sigma(t) Lx Ly)
  Real force = 0;       // z-force the grains exert on the wall at the last step, N (restart state)
  Real sigma0 = 0;      // normal stress, Pa
  Real sigma_amp = 0;   // A of sigma0 + A sin(2 pi f t), Pa
  Real sigma_freq = 0;  // f, Hz
  Real velocity = 0;    // prescribed velocity in velocity mode, m/s
  int32_t own_mu = 0;   // 1: the wall's Coulomb coefficient is `mu`; 0: the grains' Material::mu
  Real mu = 0;          // the wall's grain-wall Coulomb coefficient when own_mu (0: frictionless)
};

// Piecewise-linear v_x(y) table for DRIVEN grains; constant beyond the end points.
constexpr int kMaxProfilePoints = 64;
struct VelocityProfile {
  int32_t n = 0;
  Real y[kMaxProfilePoints];
  Real vx[kMaxProfilePoints];
};

// Everything a step needs, by value.
struct SimParams {
  Material material;
  Domain domain;
  Vec3 gravity{0, 0, Real(-9.81)};  // m/s^2
  int32_t bottom_wall = 1;          // 1: fixed frictional plane at z = origin.z
  TopWall top;
  VelocityProfile profile;
  int32_t max_contacts = 24;  // history slots per grain
  Real dt = 0;                // s
  FluidParams fluid;          // pore-pressure grid (off unless fluid.enabled)
};

}  // namespace tillsim
