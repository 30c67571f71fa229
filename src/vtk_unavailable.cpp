// Built instead of src/vtk_writer.cpp and src/pvd_xml.cpp when CMake did not find VTK 9: every
// writer and the .pvd reader refuse with one line saying how to get VTK output.
#include "tillsim/error.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

bool vtk_available() { return false; }

std::string vtk_unavailable_message() {
  return "this tillsim was built without VTK: apt-get install libvtk9-dev (or bash .ci/install-deps), then "
         "rebuild (cmake --preset release && cmake --build --preset release); or convert the snapshots "
         "later with `tillsim vtk output/NAME.output*.bin` on a machine that has VTK (where Debian's paraview "
         "is installed, which conflicts with libvtk9-dev, bash .ci/install-deps says what to do)";
}

void require_vtk() { throw InputError(vtk_unavailable_message()); }

void write_grains_vtu(const State&, const std::string&, const VtkOptions&, const FluidFrame*) { require_vtk(); }
void write_walls_vtp(const State&, const std::string&, const VtkOptions&) { require_vtk(); }
void write_fluid_vti(const FluidFrame&, const std::string&, const VtkOptions&) { require_vtk(); }

void PvdSeries::write() const { require_vtk(); }
std::vector<PvdEntry> PvdSeries::read(const std::string&) {
  require_vtk();
  return {};
}

}  // namespace tillsim
