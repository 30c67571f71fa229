// The Backend interface's defaults for files: a state from a file is uploaded from the host, and a
// snapshot is the whole state downloaded and written by the serial writer.
#include "tillsim/backend.h"
#include "tillsim/format.h"

namespace tillsim {

void Backend::upload_from_file(const State& s, const std::string& /*path*/) { upload(s); }

void Backend::write_snapshot(State& s, const std::string& path) {
  download(s);
  write_state(s, path);
}

}  // namespace tillsim
