#include "tillsim/run/snapshot_writer.h"

#include <cstdio>
#include <filesystem>

#include "tillsim/contact_load.h"
#include "tillsim/driver.h"
#include "tillsim/format.h"
#include "tillsim/vtk_writer.h"

namespace tillsim {

std::string snapshot_path(const std::string& output_dir, const std::string& name, int64_t index) {
  char num[32];
  std::snprintf(num, sizeof num, "%05lld", static_cast<long long>(index));
  return (std::filesystem::path(output_dir) / (name + ".output" + num + ".bin")).string();
}

SnapshotWriter::SnapshotWriter(Backend& backend, const StatusFile& status, const RunOptions& opt, const State& s)
    : backend_(backend), status_(status), output_dir_(opt.output_dir), last_step_(s.time.step) {
  if (!opt.vtk) return;
  VtkOptions vo;
  vo.ascii = opt.vtk_ascii;
  const bool continued = !(s.time.step == 0 && s.time.file_index == 0);
  vtk_ = std::make_unique<VtkRunWriter>(opt.output_dir, s.name, vo, continued, double(s.time.t));
}

SnapshotWriter::~SnapshotWriter() = default;

void SnapshotWriter::write(State& s) {
  const int64_t index = s.time.file_index;
  const std::string path = snapshot_path(output_dir_, s.name, index);
  // The VTK frames need every grain here; otherwise the backend writes the file, eq. 6's derived
  // load included, from where its grains are (over MPI: every rank its own).
  const bool on_host = vtk_ != nullptr;
  if (on_host) {
    backend_.download(s);
    if (s.params.fluid.enabled) s.fluid.grain_load = vertical_contact_load(s);  // eq. 6 (derived)
  }
  s.time.file_index += 1;  // the file records the index of the next snapshot to write
  if (on_host)
    write_state(s, path);
  else
    backend_.write_snapshot(s, path);
  if (vtk_) vtk_->write(s, index);
  last_file_ = path;
  last_step_ = s.time.step;
  status_.write(s, path, "running");
}

}  // namespace tillsim
