// The VTK XML writers (built only when CMake finds VTK 9; src/vtk_unavailable.cpp otherwise).
#include "tillsim/vtk_writer.h"

#include <vtkAOSDataArrayTemplate.h>
#include <vtkCellArray.h>
#include <vtkCellData.h>
#include <vtkCellType.h>
#include <vtkDoubleArray.h>
#include <vtkErrorCode.h>
#include <vtkFieldData.h>
#include <vtkIdTypeArray.h>
#include <vtkImageData.h>
#include <vtkIntArray.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkUnsignedCharArray.h>
#include <vtkUnstructuredGrid.h>
#include <vtkXMLImageDataWriter.h>
#include <vtkXMLPolyDataWriter.h>
#include <vtkXMLUnstructuredGridWriter.h>
#include <vtkZLibDataCompressor.h>
#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <type_traits>

#include "tillsim/atomic_file.h"
#include "tillsim/error.h"
#include "tillsim/physics/walls.h"

namespace tillsim {

bool vtk_available() { return true; }
std::string vtk_unavailable_message() { return ""; }
void require_vtk() {}

namespace {

constexpr size_t kVtkBlockSize = size_t(1) << 20;  // bytes per compressed block

// zlib blocks deflated with the Z_RLE strategy: on floating-point arrays (where LZ77 finds
// almost no matches) within a few percent of the default strategy's size and about 3 times
// faster (integer arrays such as the cell offsets compress less well). The streams
// are ordinary zlib streams, so the class deliberately has no vtkTypeMacro: GetClassName() stays
// "vtkZLibDataCompressor", the name the writer puts into the file's compressor attribute and by
// which every reader (VTK, ParaView, meshio) inflates them.
class RleZLibCompressor : public vtkZLibDataCompressor {
 public:
  static RleZLibCompressor* New() {
    auto* c = new RleZLibCompressor;
    c->InitializeObjectBase();
    return c;
  }
  size_t GetMaximumCompressionSpace(size_t size) override { return size + size / 8 + 1024; }

 protected:
  size_t CompressBuffer(unsigned char const* in, size_t n, unsigned char* out, size_t space) override {
    z_stream z{};
    if (deflateInit2(&z, this->CompressionLevel, Z_DEFLATED, 15, 8, Z_RLE) != Z_OK) return 0;
    z.next_in = const_cast<Bytef*>(in);
    z.avail_in = uInt(n);
    z.next_out = out;
    z.avail_out = uInt(space);
    const int rc = deflate(&z, Z_FINISH);
    const size_t written = size_t(z.total_out);
    deflateEnd(&z);
    return rc == Z_STREAM_END ? written : 0;
  }
};

template <class T>
using Arr = vtkSmartPointer<vtkAOSDataArrayTemplate<T>>;

// An array viewing `v` (no copy; `v` must outlive the write).
template <class T>
Arr<T> view_array(const char* name, const std::vector<T>& v, int components = 1) {
  auto a = Arr<T>::New();
  a->SetName(name);
  a->SetNumberOfComponents(components);
  if (!v.empty()) a->SetArray(const_cast<T*>(v.data()), vtkIdType(v.size()), 1);
  return a;
}

// An array of type T holding `v` converted (a view when T is the element type).
template <class T, class S>
Arr<T> scalar_array(const char* name, const std::vector<S>& v, int components = 1) {
  if constexpr (std::is_same_v<T, S>) {
    return view_array(name, v, components);
  } else {
    auto a = Arr<T>::New();
    a->SetName(name);
    a->SetNumberOfComponents(components);
    a->SetNumberOfTuples(vtkIdType(v.size() / size_t(components)));
    T* p = a->GetPointer(0);
    for (size_t i = 0; i < v.size(); ++i) p[i] = T(v[i]);
    return a;
  }
}

template <class T, class S>
Arr<T> vector_array(const char* name, const std::vector<S>& x, const std::vector<S>& y, const std::vector<S>& z) {
  auto a = Arr<T>::New();
  a->SetName(name);
  a->SetNumberOfComponents(3);
  const size_t n = x.size();
  a->SetNumberOfTuples(vtkIdType(n));
  T* p = a->GetPointer(0);
  for (size_t i = 0; i < n; ++i) {
    p[3 * i] = T(x[i]);
    p[3 * i + 1] = T(y[i]);
    p[3 * i + 2] = T(z[i]);
  }
  return a;
}

void add_time(vtkDataObject* d, double t) {
  auto a = vtkSmartPointer<vtkDoubleArray>::New();
  a->SetName("TimeValue");
  a->SetNumberOfTuples(1);
  a->SetValue(0, t);
  d->GetFieldData()->AddArray(a);
}

void configure(vtkXMLWriter* w, const VtkOptions& opt) {
  w->SetHeaderTypeToUInt64();
  w->SetIdTypeToInt64();
  if (opt.ascii) {
    w->SetDataModeToAscii();
    w->SetCompressorTypeToNone();
    return;
  }
  w->SetDataModeToAppended();
  w->EncodeAppendedDataOff();  // raw binary, not base64
  if (opt.compression_level > 0) {
    if (opt.zlib_rle) {
      auto c = vtkSmartPointer<RleZLibCompressor>::New();
      c->SetCompressionLevel(opt.compression_level);
      w->SetCompressor(c);
    } else {
      w->SetCompressorTypeToZLib();
      w->SetCompressionLevel(opt.compression_level);
    }
    // zlib is set up afresh for every block (compress2): with VTK's default 32 KiB blocks, the
    // allocation and release of its ~270 KiB of state per block costs as much as compressing.
    w->SetBlockSize(kVtkBlockSize);
  } else {
    w->SetCompressorTypeToNone();
  }
}

// Through the atomic writer (VTK's writer fills its temporary file by name), so that a reader
// never sees a partial file.
void write_atomically(vtkXMLWriter* w, vtkDataObject* d, const std::string& path, const VtkOptions& opt) {
  AtomicFile f(path);
  configure(w, opt);
  w->SetFileName(f.temp_path().c_str());
  w->SetInputData(d);
  if (w->Write() != 1 || w->GetErrorCode() != 0) {
    const unsigned long code = w->GetErrorCode();
    f.fail("VTK's writer", code == vtkErrorCode::OutOfDiskSpaceError   ? "out of disk space or the file-size limit"
                           : code == vtkErrorCode::CannotOpenFileError ? "cannot open the file"
                                                                       : "VTK error code " + std::to_string(code));
  }
  f.commit();
}

void check_size(const std::vector<double>& v, size_t n, const char* what) {
  if (!v.empty() && v.size() != n)
    throw RunError(std::string("VTK output: fluid array ") + what + " has " + std::to_string(v.size()) +
                   " entries, expected " + std::to_string(n));
}

}  // namespace

namespace {

// The grains' .vtu with floating-point arrays of type F (float by default, double on request).
template <class F>
void write_grains(const State& s, const std::string& path, const VtkOptions& opt, const FluidFrame* fluid) {
  const GrainArrays& g = s.grains;
  const size_t n = g.size();

  auto grid = vtkSmartPointer<vtkUnstructuredGrid>::New();
  auto points = vtkSmartPointer<vtkPoints>::New();
  points->SetData(vector_array<F>("Points", g.x, g.y, g.z));
  grid->SetPoints(points);

  // One VTK_VERTEX cell per grain: without cells ParaView draws nothing.
  auto offsets = vtkSmartPointer<vtkIdTypeArray>::New();
  auto conn = vtkSmartPointer<vtkIdTypeArray>::New();
  offsets->SetNumberOfTuples(vtkIdType(n + 1));
  conn->SetNumberOfTuples(vtkIdType(n));
  vtkIdType* po = offsets->GetPointer(0);
  vtkIdType* pc = conn->GetPointer(0);
  for (size_t i = 0; i < n; ++i) {
    po[i] = vtkIdType(i);
    pc[i] = vtkIdType(i);
  }
  po[n] = vtkIdType(n);
  auto cells = vtkSmartPointer<vtkCellArray>::New();
  cells->SetData(offsets, conn);
  grid->SetCells(VTK_VERTEX, cells);

  std::vector<uint32_t> id(n);
  std::vector<F> diameter(n);
  std::vector<uint8_t> fixed(n), driven(n);
  for (size_t i = 0; i < n; ++i) {
    id[i] = uint32_t(i);
    diameter[i] = F(Real(2) * g.radius[i]);
    fixed[i] = (g.flags[i] & kFlagFixed) ? 1 : 0;
    driven[i] = (g.flags[i] & kFlagDriven) ? 1 : 0;
  }
  vtkPointData* pd = grid->GetPointData();
  pd->AddArray(view_array("id", id));
  pd->AddArray(scalar_array<F>("radius", g.radius));
  pd->AddArray(view_array("diameter", diameter));
  pd->AddArray(vector_array<F>("velocity", g.vx, g.vy, g.vz));
  pd->AddArray(vector_array<F>("angular_velocity", g.wx, g.wy, g.wz));
  pd->AddArray(vector_array<F>("force", g.fx, g.fy, g.fz));
  pd->AddArray(vector_array<F>("torque", g.tx, g.ty, g.tz));
  pd->AddArray(view_array("contacts", g.n_contacts));
  pd->AddArray(view_array("fixed", fixed));
  pd->AddArray(view_array("driven", driven));
  if (fluid) {
    check_size(fluid->grain_fluid_force, 3 * n, "grain_fluid_force");
    check_size(fluid->grain_pressure, n, "grain_pressure");
    check_size(fluid->grain_stability_ratio, n, "grain_stability_ratio");
    if (!fluid->grain_fluid_force.empty()) pd->AddArray(scalar_array<F>("fluid_force", fluid->grain_fluid_force, 3));
    if (!fluid->grain_pressure.empty()) pd->AddArray(scalar_array<F>("pressure", fluid->grain_pressure));
    if (!fluid->grain_stability_ratio.empty())
      pd->AddArray(scalar_array<F>("stability_ratio", fluid->grain_stability_ratio));
  }
  pd->SetActiveScalars("radius");
  pd->SetActiveVectors("velocity");
  add_time(grid, double(s.time.t));

  auto w = vtkSmartPointer<vtkXMLUnstructuredGridWriter>::New();
  write_atomically(w, grid, path, opt);
}

}  // namespace

void write_grains_vtu(const State& s, const std::string& path, const VtkOptions& opt, const FluidFrame* fluid) {
  if (opt.double_precision)
    write_grains<double>(s, path, opt, fluid);
  else
    write_grains<float>(s, path, opt, fluid);
}

void write_walls_vtp(const State& s, const std::string& path, const VtkOptions& opt) {
  const SimParams& p = s.params;
  const WallSet ws = make_walls(p);
  const Vec3 o = p.domain.origin, L = p.domain.length;
  const bool top_active = ws.plane[kWallTop].active != 0;
  const double x0 = double(o.x), x1 = double(o.x + L.x), y0 = double(o.y), y1 = double(o.y + L.y);
  const double z0 = double(o.z), z1 = top_active ? double(p.top.z) : double(o.z + L.z);

  auto points = vtkSmartPointer<vtkPoints>::New();
  points->SetDataTypeToDouble();
  auto polys = vtkSmartPointer<vtkCellArray>::New();
  auto index = vtkSmartPointer<vtkIntArray>::New();
  index->SetName("wall_index");
  auto normal = vtkSmartPointer<vtkDoubleArray>::New();
  normal->SetName("normal");
  normal->SetNumberOfComponents(3);
  auto velocity = vtkSmartPointer<vtkDoubleArray>::New();
  velocity->SetName("velocity");
  velocity->SetNumberOfComponents(3);
  auto stress = vtkSmartPointer<vtkDoubleArray>::New();
  stress->SetName("normal_stress");  // the top wall's prescribed stress (stress mode), Pa; 0 elsewhere
  auto force = vtkSmartPointer<vtkDoubleArray>::New();
  force->SetName("grain_force_z");  // z-force of the grains on the top wall, N; 0 elsewhere
  auto friction = vtkSmartPointer<vtkDoubleArray>::New();
  friction->SetName("friction");  // Coulomb coefficient of the grain-wall contact, -

  for (int k = 0; k < kMaxWalls; ++k) {
    const Plane& pl = ws.plane[k];
    if (!pl.active) continue;
    double q[4][3];
    switch (k) {
      case kWallBottom:
      case kWallTop: {
        const double z = k == kWallBottom ? z0 : double(p.top.z);
        const double c[4][3] = {{x0, y0, z}, {x1, y0, z}, {x1, y1, z}, {x0, y1, z}};
        std::copy(&c[0][0], &c[0][0] + 12, &q[0][0]);
        break;
      }
      case kWallXMin:
      case kWallXMax: {
        const double x = k == kWallXMin ? x0 : x1;
        const double c[4][3] = {{x, y0, z0}, {x, y1, z0}, {x, y1, z1}, {x, y0, z1}};
        std::copy(&c[0][0], &c[0][0] + 12, &q[0][0]);
        break;
      }
      default: {
        const double y = k == kWallYMin ? y0 : y1;
        const double c[4][3] = {{x0, y, z0}, {x1, y, z0}, {x1, y, z1}, {x0, y, z1}};
        std::copy(&c[0][0], &c[0][0] + 12, &q[0][0]);
        break;
      }
    }
    vtkIdType ids[4];
    for (int c = 0; c < 4; ++c) ids[c] = points->InsertNextPoint(q[c]);
    polys->InsertNextCell(4, ids);
    index->InsertNextValue(k);
    normal->InsertNextTuple3(double(pl.normal.x), double(pl.normal.y), double(pl.normal.z));
    velocity->InsertNextTuple3(double(pl.velocity.x), double(pl.velocity.y), double(pl.velocity.z));
    const bool stressed = k == kWallTop && p.top.mode == int32_t(TopWallMode::kStress);
    stress->InsertNextValue(stressed ? double(top_wall_stress(p.top, s.time.t)) : 0.0);
    force->InsertNextValue(k == kWallTop ? double(p.top.force) : 0.0);
    friction->InsertNextValue(double(pl.mu));
  }

  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(points);
  poly->SetPolys(polys);
  vtkCellData* cd = poly->GetCellData();
  for (vtkDataArray* a :
       {static_cast<vtkDataArray*>(index), static_cast<vtkDataArray*>(normal), static_cast<vtkDataArray*>(velocity),
        static_cast<vtkDataArray*>(stress), static_cast<vtkDataArray*>(force), static_cast<vtkDataArray*>(friction)})
    cd->AddArray(a);
  add_time(poly, double(s.time.t));

  auto w = vtkSmartPointer<vtkXMLPolyDataWriter>::New();
  write_atomically(w, poly, path, opt);
}

void write_fluid_vti(const FluidFrame& f, const std::string& path, const VtkOptions& opt) {
  if (f.nx < 0 || f.ny < 0 || f.nz < 0) throw RunError("VTK output: negative fluid grid size");
  const size_t nc = f.cells();
  check_size(f.pressure, nc, "pressure");
  check_size(f.porosity, nc, "porosity");
  check_size(f.permeability, nc, "permeability");
  check_size(f.dphi_dt, nc, "dphi_dt");
  check_size(f.darcy_flux, 3 * nc, "darcy_flux");
  check_size(f.relative_fluid_velocity, 3 * nc, "relative_fluid_velocity");

  auto img = vtkSmartPointer<vtkImageData>::New();
  img->SetDimensions(f.nx + 1, f.ny + 1, f.nz + 1);  // points: n + 1 per axis
  img->SetOrigin(double(f.origin.x), double(f.origin.y), double(f.origin.z));
  img->SetSpacing(double(f.spacing.x), double(f.spacing.y), double(f.spacing.z));
  vtkCellData* cd = img->GetCellData();
  const std::pair<const char*, const std::vector<double>*> scalars[] = {
      {"pressure", &f.pressure}, {"porosity", &f.porosity}, {"permeability", &f.permeability}, {"dphi_dt", &f.dphi_dt}};
  for (const auto& [name, v] : scalars)
    if (!v->empty()) cd->AddArray(view_array(name, *v, 1));
  if (!f.darcy_flux.empty()) cd->AddArray(view_array("darcy_flux", f.darcy_flux, 3));
  if (!f.relative_fluid_velocity.empty())
    cd->AddArray(view_array("relative_fluid_velocity", f.relative_fluid_velocity, 3));
  if (!f.pressure.empty()) cd->SetActiveScalars("pressure");

  auto w = vtkSmartPointer<vtkXMLImageDataWriter>::New();
  write_atomically(w, img, path, opt);
}

}  // namespace tillsim
