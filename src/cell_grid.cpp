// Backend-independent helpers: the contact cell grid and the contact-overflow message.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "tillsim/backend.h"
#include "tillsim/error.h"

namespace tillsim {

CellGrid make_cell_grid(const SimParams& p, Real r_max) {
  CellGrid g;
  g.origin = p.domain.origin;
  g.length = p.domain.length;
  g.periodic_x = p.domain.periodic_x;
  g.periodic_y = p.domain.periodic_y;
  const Real width = std::max(Real(2) * r_max, Real(1e-300));
  auto cells = [&](Real L) {
    const double c = std::floor(double(L) / double(width));
    return int32_t(std::max(1.0, std::min(c, 2048.0)));
  };
  g.nx = cells(g.length.x);
  g.ny = cells(g.length.y);
  g.nz = cells(g.length.z);
  auto check = [&](int32_t n, int32_t periodic, const char* axis) {
    if (periodic && n < 3) {
      std::ostringstream m;
      m << "domain length along " << axis << " is shorter than 3 contact cells (3 x 2 r_max = " << 3 * width
        << " m) on a periodic axis: enlarge the domain or make the axis non-periodic";
      throw InputError(m.str());
    }
  };
  check(g.nx, g.periodic_x, "x");
  check(g.ny, g.periodic_y, "y");
  g.inv_size = {Real(g.nx) / g.length.x, Real(g.ny) / g.length.y, Real(g.nz) / g.length.z};
  return g;
}

CellGrid make_contact_grid(const SimParams& p, Real r_max, bool verlet, double skin) {
  if (!verlet) return make_cell_grid(p, r_max);
  // The skin is skin x 2 r_max; cells of 2 r_max + skin hold every candidate in the 27 cells.
  try {
    return make_cell_grid(p, r_max + Real(skin) * r_max);
  } catch (const InputError& e) {
    throw InputError(std::string(e.what()) + " (the Verlet list's cells are 2 r_max (1 + skin) wide: a smaller " +
                     "--skin, or --neighbour-list cells)");
  }
}

std::string contact_overflow_message(uint32_t grain_id, uint32_t count, int32_t max_contacts, int64_t step) {
  std::ostringstream m;
  m << "grain " << grain_id << " has " << count << " contacts at step " << step
    << ", more than max_contacts = " << max_contacts
    << " (the history holds this step's contacts and those of the step before together): raise "
    << "max_contacts in the input, or check for large overlaps (time step too large?)";
  return m.str();
}

}  // namespace tillsim
