// The Backend interface's default snapshot: the whole state downloaded and written by the serial
// writer.
#include "tillsim/backend.h"
#include "tillsim/format.h"

namespace tillsim {

void Backend::write_snapshot(State& s, const std::string& path) {
  download(s);
  write_state(s, path);
}

}  // namespace tillsim
