// The Backend interface's defaults for files: a state from a file is uploaded from the host, and a
// snapshot is the whole state downloaded and written by the serial writer.
#include "tillsim/backend.h"
#include "tillsim/contact_load.h"
#include "tillsim/format.h"

namespace tillsim {

void Backend::upload_from_file(const State& s, const std::string& /*path*/) { upload(s); }

void Backend::write_snapshot(State& s, const std::string& path) {
  download(s);
  if (s.params.fluid.enabled) s.fluid.grain_load = vertical_contact_load(s);  // eq. 6 (derived)
  write_state(s, path);
}

}  // namespace tillsim
