// format_roundtrip_tool IN OUT: read_state(IN) (with validation), then write_state(OUT).
// Used by python/tests/test_format.py (TILLSIM_FORMAT_TOOL) for the C++ <-> Python round trip.
#include <cstdio>
#include <exception>

#include "tillsim/error.h"
#include "tillsim/format.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s IN OUT\n", argc > 0 ? argv[0] : "format_roundtrip_tool");
    return 1;
  }
  try {
    tillsim::write_state(tillsim::read_state(argv[1]), argv[2]);
  } catch (const tillsim::InputError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 3;
  }
  return 0;
}
