// Semantic checks of a State (values and counts), shared by the file reader and by any code that
// builds a State in memory. Each problem is reported as ONE line naming the file and section:
//   FILE: section 'grains/radius': grain 17 has radius -0.01 m (must be finite and > 0); fix the input
#pragma once
#include <string>

#include "tillsim/state.h"

namespace tillsim {

constexpr int32_t kMinMaxContacts = 1;
constexpr int32_t kMaxMaxContacts = 256;
// Grain flag bits this build knows; a file with other bits set is refused.
constexpr uint32_t kKnownGrainFlags = kFlagFixed | kFlagDriven;
constexpr size_t kMaxNameLength = 200;
// Largest initial (step 0) overlap of two grains, or of a grain and a wall, as a fraction of the
// smaller radius; a fresh input above it is refused (the worst pair is named).
constexpr Real kMaxInitialOverlap = Real(0.05);
// At most this many snapshots from time/t to time/t_end (time/file_dt); more is a mistake, not a run.
constexpr double kMaxSnapshots = 1e8;
// Output times k * time/file_dt stay distinct doubles up to this k.
constexpr double kMaxOutputIndex = 4503599627370496.0;  // 2^52
// Grain ids are 32-bit and the top 16 codes name walls in the contact history.
constexpr uint64_t kMaxGrains = uint64_t(kWallPartnerBase);

// Throws InputError for the first problem found. `where` is the file name (or another label).
void validate_state(const State& s, const std::string& where);

// True when `name` is usable as a simulation name (output/NAME.outputNNNNN.bin): 1..200
// characters from [A-Za-z0-9._-], not "." or "..".
bool valid_simulation_name(const std::string& name);

}  // namespace tillsim
