// The files a run of NAME keeps in its output folder, found by their exact names (a name may
// hold dots: "a" does not own "a.b.status"): the snapshots NAME.outputNNNNN.bin, NAME.status,
// NAME.crash.bin, the run log NAME.log.tsv, the VTK frames NAME.KIND.NNNNN.EXT and series NAME.KIND.pvd, and the
// temporary files FILE.tmp of any of them that a killed run left behind. Before a run writes, it
// removes those temporary files and makes sure that it overwrites nothing of an earlier run and
// leaves nothing of one in its series (claim_run_outputs).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace tillsim {

struct RunOutputFile {
  std::string path;
  int64_t index = -1;     // the snapshot's or VTK frame's number; -1 for the other files
  bool snapshot = false;  // NAME.outputNNNNN.bin
  bool partial = false;   // FILE.tmp: a write that never finished
};

// The files of a run of NAME in output_dir, by path (none when the folder does not exist).
std::vector<RunOutputFile> list_run_outputs(const std::string& output_dir, const std::string& name);

// The newest snapshot of NAME in output_dir (highest number), "" when there is none.
std::string newest_snapshot(const std::string& output_dir, const std::string& name);

// What a run does with the snapshots of an earlier run of its name that it would overwrite or
// leave in its series (those numbered from the first one it writes on).
enum class ExistingOutputs {
  kRefuse,     // InputError naming them and the two fixes below
  kContinue,   // (--continue) the run carries on from the newest snapshot instead (Run)
  kOverwrite,  // (--overwrite) removed first
};

struct OutputClaim {
  std::string output_dir, name;
  int64_t first_index = 0;  // the number of the first snapshot the run writes
  bool fresh = true;        // the run starts from an input (snapshot 0), not from a snapshot
  std::string input;        // the run's input: never removed
  ExistingOutputs existing = ExistingOutputs::kRefuse;
};

// Removes the partial (.tmp) files of NAME in output_dir that a killed run left; a line naming
// them, "" when there were none. Throws RunError when one cannot be removed.
std::string remove_partial_outputs(const std::string& output_dir, const std::string& name);

// Before a run writes into c.output_dir (under its OutputLock): refuses, or removes under
// kOverwrite, the snapshots numbered c.first_index and up and their VTK frames (a fresh run
// under kOverwrite also removes the status, crash and .pvd files). Returns a line saying what
// was removed ("" when nothing). Throws InputError in one line naming the files and the fix;
// RunError when a file cannot be removed.
std::string claim_run_outputs(const OutputClaim& c);
// The refusal of claim_run_outputs alone: throws its InputError, removes nothing.
void check_run_outputs(const OutputClaim& c);

}  // namespace tillsim
