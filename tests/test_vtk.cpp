// VTK output: every written file is read back with VTK's own XML readers and compared with the
// state it came from (grains in id order); the .pvd series list every frame with its time.
#include <gtest/gtest.h>
#include <vtkCallbackCommand.h>
#include <vtkCellData.h>
#include <vtkCellTypes.h>
#include <vtkCommand.h>
#include <vtkDataArray.h>
#include <vtkFieldData.h>
#include <vtkImageData.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkUnstructuredGrid.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLPolyDataReader.h>
#include <vtkXMLUnstructuredGridReader.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include "test_support.h"
#include "tillsim/driver.h"
#include "tillsim/error.h"
#include "tillsim/format.h"
#include "tillsim/vtk_writer.h"
#include "write_failures.h"

using namespace tillsim;
namespace fs = std::filesystem;

namespace {

// A fresh folder per test (ctest runs test cases as parallel processes).
std::string test_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const fs::path d =
      fs::path(::testing::TempDir()) / ("tillsim_vtk_" + std::string(info->test_suite_name()) + "_" + info->name());
  return test::scratch_dir(d).string();
}

// Reads a file with a VTK XML reader, failing the test on any VTK error or warning.
template <class Reader>
vtkSmartPointer<Reader> read_vtk(const std::string& path) {
  auto r = vtkSmartPointer<Reader>::New();
  bool error = false;
  auto cb = vtkSmartPointer<vtkCallbackCommand>::New();
  cb->SetClientData(&error);
  cb->SetCallback([](vtkObject*, unsigned long, void* data, void*) { *static_cast<bool*>(data) = true; });
  r->AddObserver(vtkCommand::ErrorEvent, cb);
  r->AddObserver(vtkCommand::WarningEvent, cb);
  EXPECT_TRUE(r->CanReadFile(path.c_str())) << path;
  r->SetFileName(path.c_str());
  r->Update();
  EXPECT_FALSE(error) << "VTK reported an error reading " << path;
  EXPECT_EQ(r->GetErrorCode(), 0u) << path;
  return r;
}

// A state with n grains of random values, flags, a stress top wall and one bounded axis.
State random_state(size_t n, uint64_t seed) {
  State s = test::empty_state({-0.1, 0.2, 0.05}, {0.5, 0.4, 1.0}, true);
  s.name = "vtktest";
  s.params.domain.periodic_y = 0;
  s.params.bottom_wall = 1;
  s.params.top.mode = int32_t(TopWallMode::kStress);
  s.params.top.z = Real(0.8);
  s.params.top.vz = Real(-0.01);
  s.params.top.sigma0 = Real(2e4);
  s.params.top.force = Real(123.5);
  s.time.t = Real(0.375);
  GrainArrays& g = s.grains;
  g.resize(n);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> nd(0, 1);
  for (size_t i = 0; i < n; ++i) {
    g.x[i] = Real(-0.1 + 0.5 * u(rng)), g.y[i] = Real(0.2 + 0.4 * u(rng)), g.z[i] = Real(0.05 + 0.7 * u(rng));
    g.radius[i] = Real(0.01 * (1 + 0.1 * (u(rng) - 0.5)));
    for (auto* a : {&g.vx, &g.vy, &g.vz, &g.wx, &g.wy, &g.wz, &g.fx, &g.fy, &g.fz, &g.tx, &g.ty, &g.tz})
      (*a)[i] = Real(nd(rng));
    g.flags[i] = uint32_t(i % 3 == 0 ? kFlagFixed : i % 3 == 1 ? kFlagDriven : kFlagFree);
    g.n_contacts[i] = uint32_t(i % 13);
  }
  s.history.clear_for(n);
  return s;
}

vtkDataArray* array(vtkFieldData* d, const char* name, vtkIdType tuples, int components) {
  vtkDataArray* a = d->GetArray(name);
  EXPECT_NE(a, nullptr) << "no array " << name;
  if (!a) return nullptr;
  EXPECT_EQ(a->GetNumberOfTuples(), tuples) << name;
  EXPECT_EQ(a->GetNumberOfComponents(), components) << name;
  if (a->GetNumberOfTuples() != tuples || a->GetNumberOfComponents() != components) return nullptr;
  return a;
}

// What a value becomes in the file: Float32 by default, Float64 with double_precision.
double stored(Real v, bool dbl) { return dbl ? double(v) : double(float(v)); }

// Checks a grains .vtu against the state, value for value in id order.
void expect_grains_match(const State& s, const std::string& path, bool dbl) {
  auto r = read_vtk<vtkXMLUnstructuredGridReader>(path);
  vtkUnstructuredGrid* ug = r->GetOutput();
  const GrainArrays& g = s.grains;
  const vtkIdType n = vtkIdType(g.size());
  ASSERT_EQ(ug->GetNumberOfPoints(), n);
  ASSERT_EQ(ug->GetNumberOfCells(), n);
  for (vtkIdType c = 0; c < n; ++c) {
    ASSERT_EQ(ug->GetCellType(c), VTK_VERTEX);
    ASSERT_EQ(ug->GetCell(c)->GetPointId(0), c);
  }
  if (n > 0) {
    EXPECT_EQ(ug->GetPoints()->GetDataType(), dbl ? VTK_DOUBLE : VTK_FLOAT);
  }
  vtkPointData* pd = ug->GetPointData();
  vtkDataArray* id = array(pd, "id", n, 1);
  vtkDataArray* radius = array(pd, "radius", n, 1);
  vtkDataArray* diameter = array(pd, "diameter", n, 1);
  vtkDataArray* contacts = array(pd, "contacts", n, 1);
  vtkDataArray* fixed = array(pd, "fixed", n, 1);
  vtkDataArray* driven = array(pd, "driven", n, 1);
  const std::pair<const char*, const std::vector<Real>*> vec[] = {
      {"velocity", &g.vx}, {"angular_velocity", &g.wx}, {"force", &g.fx}, {"torque", &g.tx}};
  const std::vector<Real>* comp[4][3] = {
      {&g.vx, &g.vy, &g.vz}, {&g.wx, &g.wy, &g.wz}, {&g.fx, &g.fy, &g.fz}, {&g.tx, &g.ty, &g.tz}};
  vtkDataArray* va[4];
  for (int k = 0; k < 4; ++k) va[k] = array(pd, vec[k].first, n, 3);
  ASSERT_TRUE(id && radius && diameter && contacts && fixed && driven && va[0] && va[1] && va[2] && va[3]);
  for (vtkIdType i = 0; i < n; ++i) {
    double p[3];
    ug->GetPoint(i, p);
    ASSERT_EQ(p[0], stored(g.x[i], dbl)) << i;
    ASSERT_EQ(p[1], stored(g.y[i], dbl)) << i;
    ASSERT_EQ(p[2], stored(g.z[i], dbl)) << i;
    ASSERT_EQ(id->GetTuple1(i), double(i));
    ASSERT_EQ(radius->GetTuple1(i), stored(g.radius[i], dbl));
    ASSERT_EQ(diameter->GetTuple1(i), stored(2 * g.radius[i], dbl));
    ASSERT_EQ(contacts->GetTuple1(i), double(g.n_contacts[i]));
    ASSERT_EQ(fixed->GetTuple1(i), (g.flags[i] & kFlagFixed) ? 1.0 : 0.0);
    ASSERT_EQ(driven->GetTuple1(i), (g.flags[i] & kFlagDriven) ? 1.0 : 0.0);
    for (int k = 0; k < 4; ++k)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(va[k]->GetComponent(i, c), stored((*comp[k][c])[size_t(i)], dbl)) << vec[k].first;
  }
  vtkDataArray* t = ug->GetFieldData()->GetArray("TimeValue");
  ASSERT_NE(t, nullptr);
  EXPECT_EQ(t->GetTuple1(0), double(s.time.t));
}

std::string slurp(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

}  // namespace

TEST(VtkGrains, ValuesEqualTheStateInIdOrder) {
  const std::string dir = test_dir();
  const State s = random_state(500, 1);
  for (bool dbl : {false, true}) {
    VtkOptions o;
    o.double_precision = dbl;
    const std::string path = dir + (dbl ? "/g64.vtu" : "/g32.vtu");
    write_grains_vtu(s, path, o);
    EXPECT_FALSE(fs::exists(path + ".tmp"));
    expect_grains_match(s, path, dbl);
    // Appended raw binary, zlib, UInt64 headers.
    const std::string text = slurp(path);
    EXPECT_NE(text.find("compressor=\"vtkZLibDataCompressor\""), std::string::npos);
    EXPECT_NE(text.find("header_type=\"UInt64\""), std::string::npos);
    EXPECT_NE(text.find("<AppendedData encoding=\"raw\">"), std::string::npos);
  }
}

TEST(VtkGrains, AsciiAndUncompressedReadBackEqual) {
  const std::string dir = test_dir();
  const State s = random_state(40, 2);
  VtkOptions ascii;
  ascii.ascii = true;
  ascii.double_precision = true;
  write_grains_vtu(s, dir + "/a.vtu", ascii);
  const std::string text = slurp(dir + "/a.vtu");
  EXPECT_NE(text.find("format=\"ascii\""), std::string::npos);
  EXPECT_EQ(text.find("AppendedData"), std::string::npos);
  expect_grains_match(s, dir + "/a.vtu", true);
  VtkOptions raw;
  raw.compression_level = 0;
  write_grains_vtu(s, dir + "/r.vtu", raw);
  EXPECT_EQ(slurp(dir + "/r.vtu").find("compressor="), std::string::npos);
  expect_grains_match(s, dir + "/r.vtu", false);
}

TEST(VtkGrains, ZeroOneAndManyGrainsWriteValidFiles) {
  const std::string dir = test_dir();
  for (size_t n : {size_t(0), size_t(1), size_t(100000)}) {
    const State s = random_state(n, 3 + n);
    const VtkFrame f = write_vtk_frame(s, dir, int64_t(n % 7), VtkOptions{});
    ASSERT_EQ(f.files.size(), 2u);
    EXPECT_EQ(f.files[0].first, "grains");
    EXPECT_EQ(f.files[0].second, vtk_frame_path(dir, "vtktest", "grains", int64_t(n % 7)));
    expect_grains_match(s, f.files[0].second, false);
    auto w = read_vtk<vtkXMLPolyDataReader>(f.files[1].second);
    EXPECT_EQ(w->GetOutput()->GetNumberOfPolys(), 4);  // bottom, top, y-min, y-max
  }
}

TEST(VtkGrains, FluidArraysOfTheGrainsWhenGiven) {
  const std::string dir = test_dir();
  const State s = random_state(30, 4);
  FluidFrame f;
  for (size_t i = 0; i < 30; ++i) {
    f.grain_pressure.push_back(1000.0 + double(i));
    f.grain_stability_ratio.push_back(0.01 * double(i));
    for (int c = 0; c < 3; ++c) f.grain_fluid_force.push_back(double(i) + 0.25 * c);
  }
  VtkOptions o;
  o.double_precision = true;
  write_grains_vtu(s, dir + "/g.vtu", o, &f);
  auto r = read_vtk<vtkXMLUnstructuredGridReader>(dir + "/g.vtu");
  vtkPointData* pd = r->GetOutput()->GetPointData();
  vtkDataArray* p = array(pd, "pressure", 30, 1);
  vtkDataArray* ff = array(pd, "fluid_force", 30, 3);
  vtkDataArray* sr = array(pd, "stability_ratio", 30, 1);
  ASSERT_TRUE(p && ff && sr);
  for (vtkIdType i = 0; i < 30; ++i) {
    EXPECT_EQ(p->GetTuple1(i), f.grain_pressure[size_t(i)]);
    EXPECT_EQ(sr->GetTuple1(i), f.grain_stability_ratio[size_t(i)]);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(ff->GetComponent(i, c), f.grain_fluid_force[size_t(3 * i + c)]);
  }
  f.grain_pressure.pop_back();
  EXPECT_THROW(write_grains_vtu(s, dir + "/bad.vtu", o, &f), RunError);
}

TEST(VtkWalls, OneQuadPerActiveWallAtItsPlace) {
  const std::string dir = test_dir();
  State s = random_state(3, 5);
  const Vec3 o = s.params.domain.origin, L = s.params.domain.length;
  write_walls_vtp(s, dir + "/w.vtp", VtkOptions{});
  auto r = read_vtk<vtkXMLPolyDataReader>(dir + "/w.vtp");
  vtkPolyData* pd = r->GetOutput();
  ASSERT_EQ(pd->GetNumberOfPolys(), 4);
  vtkDataArray* idx = array(pd->GetCellData(), "wall_index", 4, 1);
  vtkDataArray* nrm = array(pd->GetCellData(), "normal", 4, 3);
  vtkDataArray* vel = array(pd->GetCellData(), "velocity", 4, 3);
  vtkDataArray* stress = array(pd->GetCellData(), "normal_stress", 4, 1);
  vtkDataArray* friction = array(pd->GetCellData(), "friction", 4, 1);
  ASSERT_TRUE(idx && nrm && vel && stress && friction);
  const int expect_idx[4] = {kWallBottom, kWallTop, kWallYMin, kWallYMax};
  for (vtkIdType c = 0; c < 4; ++c) {
    EXPECT_EQ(int(idx->GetTuple1(c)), expect_idx[c]);
    EXPECT_EQ(friction->GetTuple1(c), double(s.params.material.mu)) << "wall " << expect_idx[c];
    double b[6];
    pd->GetCell(c)->GetBounds(b);
    EXPECT_EQ(pd->GetCell(c)->GetNumberOfPoints(), 4);
    switch (expect_idx[c]) {
      case kWallBottom:
        EXPECT_EQ(b[4], double(o.z));
        EXPECT_EQ(b[5], double(o.z));
        EXPECT_EQ(nrm->GetComponent(c, 2), 1.0);
        break;
      case kWallTop:
        EXPECT_EQ(b[4], double(s.params.top.z));
        EXPECT_EQ(b[5], double(s.params.top.z));
        EXPECT_EQ(vel->GetComponent(c, 2), double(s.params.top.vz));
        EXPECT_EQ(stress->GetTuple1(c), double(s.params.top.sigma0));
        break;
      default:
        EXPECT_EQ(b[2], b[3]);
        EXPECT_EQ(b[2], double(expect_idx[c] == kWallYMin ? o.y : o.y + L.y));
        EXPECT_EQ(b[4], double(o.z));
        EXPECT_EQ(b[5], double(s.params.top.z));  // side walls reach up to the top wall
    }
    if (expect_idx[c] != kWallTop && expect_idx[c] != kWallBottom) continue;
    EXPECT_EQ(b[0], double(o.x));
    EXPECT_EQ(b[1], double(o.x + L.x));
    EXPECT_EQ(b[2], double(o.y));
    EXPECT_EQ(b[3], double(o.y + L.y));
  }
  // A top wall with its own Coulomb coefficient shows it; the other walls keep the grains'.
  s.params.top.own_mu = 1;
  s.params.top.mu = Real(0.125);
  write_walls_vtp(s, dir + "/mu.vtp", VtkOptions{});
  auto rm = read_vtk<vtkXMLPolyDataReader>(dir + "/mu.vtp");
  vtkDataArray* fm = array(rm->GetOutput()->GetCellData(), "friction", 4, 1);
  ASSERT_TRUE(fm);
  for (vtkIdType c = 0; c < 4; ++c)
    EXPECT_EQ(fm->GetTuple1(c), expect_idx[c] == kWallTop ? 0.125 : double(s.params.material.mu));
  // No walls at all: an empty, still valid file.
  s.params.bottom_wall = 0;
  s.params.top.mode = int32_t(TopWallMode::kNone);
  s.params.domain.periodic_y = 1;
  write_walls_vtp(s, dir + "/none.vtp", VtkOptions{});
  auto r2 = read_vtk<vtkXMLPolyDataReader>(dir + "/none.vtp");
  EXPECT_EQ(r2->GetOutput()->GetNumberOfPolys(), 0);
}

TEST(VtkFluid, ImageExtentSpacingAndCellData) {
  const std::string dir = test_dir();
  FluidFrame f;
  f.nx = 4, f.ny = 3, f.nz = 5;
  f.origin = {-0.1, 0.2, 0.05};
  f.spacing = {0.125, 0.5 / 3, 0.2};
  const size_t nc = f.cells();
  for (size_t c = 0; c < nc; ++c) {
    f.pressure.push_back(100.0 * double(c));
    f.porosity.push_back(0.3 + 1e-3 * double(c));
    f.permeability.push_back(1e-12 * double(c + 1));
    f.dphi_dt.push_back(-1e-4 * double(c));
    for (int k = 0; k < 3; ++k) {
      f.darcy_flux.push_back(1e-6 * double(3 * c + k));
      f.relative_fluid_velocity.push_back(-1e-5 * double(3 * c + k));
    }
  }
  write_fluid_vti(f, dir + "/f.vti", VtkOptions{});
  auto r = read_vtk<vtkXMLImageDataReader>(dir + "/f.vti");
  vtkImageData* img = r->GetOutput();
  int ext[6];
  img->GetExtent(ext);
  const int expect_ext[6] = {0, 4, 0, 3, 0, 5};
  for (int k = 0; k < 6; ++k) EXPECT_EQ(ext[k], expect_ext[k]);
  double sp[3], org[3];
  img->GetSpacing(sp);
  img->GetOrigin(org);
  EXPECT_EQ(sp[0], f.spacing.x);
  EXPECT_EQ(sp[1], f.spacing.y);
  EXPECT_EQ(sp[2], f.spacing.z);
  EXPECT_EQ(org[0], f.origin.x);
  EXPECT_EQ(org[1], f.origin.y);
  EXPECT_EQ(org[2], f.origin.z);
  ASSERT_EQ(img->GetNumberOfCells(), vtkIdType(nc));
  vtkCellData* cd = img->GetCellData();
  const std::pair<const char*, const std::vector<double>*> sc[] = {
      {"pressure", &f.pressure}, {"porosity", &f.porosity}, {"permeability", &f.permeability}, {"dphi_dt", &f.dphi_dt}};
  for (const auto& [name, v] : sc) {
    vtkDataArray* a = array(cd, name, vtkIdType(nc), 1);
    ASSERT_TRUE(a);
    for (size_t c = 0; c < nc; ++c) ASSERT_EQ(a->GetTuple1(vtkIdType(c)), (*v)[c]) << name;
  }
  for (const auto& [name, v] :
       {std::pair{"darcy_flux", &f.darcy_flux}, std::pair{"relative_fluid_velocity", &f.relative_fluid_velocity}}) {
    vtkDataArray* a = array(cd, name, vtkIdType(nc), 3);
    ASSERT_TRUE(a);
    for (size_t c = 0; c < nc; ++c)
      for (int k = 0; k < 3; ++k) ASSERT_EQ(a->GetComponent(vtkIdType(c), k), (*v)[3 * c + size_t(k)]) << name;
  }
  // The cell (i, j, k) = (1, 2, 3) is at x fastest: index (3*ny + 2)*nx + 1.
  double centre[3] = {f.origin.x + 1.5 * f.spacing.x, f.origin.y + 2.5 * f.spacing.y, f.origin.z + 3.5 * f.spacing.z};
  int sub[3];
  double pc[3];
  ASSERT_TRUE(img->ComputeStructuredCoordinates(centre, sub, pc));
  EXPECT_EQ(img->ComputeCellId(sub), vtkIdType((3 * 3 + 2) * 4 + 1));
  f.pressure.pop_back();
  EXPECT_THROW(write_fluid_vti(f, dir + "/bad.vti", VtkOptions{}), RunError);
}

TEST(VtkSeries, PvdAddReplaceSortAndReadBack) {
  const std::string dir = test_dir();
  PvdSeries s(dir + "/x.grains.pvd");
  s.add(0.2, "b&<c>.vtu");
  s.add(0.1, "a.vtu");
  s.add(0.3, "c.vtu");
  s.add(0.05, "c.vtu");  // same file: replaced
  s.write();
  EXPECT_FALSE(fs::exists(dir + "/x.grains.pvd.tmp"));
  const auto e = PvdSeries::read(dir + "/x.grains.pvd");
  ASSERT_EQ(e.size(), 3u);
  EXPECT_EQ(e[0].file, "c.vtu");
  EXPECT_EQ(e[0].time, 0.05);
  EXPECT_EQ(e[1].file, "a.vtu");
  EXPECT_EQ(e[2].file, "b&<c>.vtu");
  EXPECT_EQ(e[2].time, 0.2);
  PvdSeries t(dir + "/x.grains.pvd");
  t.load_existing(0.15);
  EXPECT_EQ(t.entries().size(), 2u);
}

// Series written by other tools are XML like any other: comments, a '>' inside an attribute value,
// character references; a file that is not well-formed XML is refused with its name.
TEST(VtkSeries, PvdReadIsAnXmlParser) {
  const std::string dir = test_dir();
  const std::string path = dir + "/other.pvd";
  {
    std::ofstream f(path);
    f << "<?xml version='1.0'?>\n<!-- made by hand: <DataSet file=\"ghost.vtu\"/> -->\n"
         "<VTKFile type='Collection' version='1.0'>\n  <Collection>\n"
         "    <DataSet part='0' file='a>b.vtu' timestep='0.5'/>\n"
         "    <DataSet timestep=\"0.30000000000000004\" file=\"x&#38;y.vtu\"></DataSet>\n"
         "  </Collection>\n</VTKFile>\n";
  }
  const auto e = PvdSeries::read(path);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(e[0].file, "a>b.vtu");
  EXPECT_EQ(e[0].time, 0.5);
  EXPECT_EQ(e[1].file, "x&y.vtu");
  EXPECT_EQ(e[1].time, 0.1 + 0.2);  // every bit of the double
  PvdSeries s(dir + "/round.pvd");
  s.add(0.1 + 0.2, "x&y.vtu");
  s.write();
  EXPECT_EQ(PvdSeries::read(dir + "/round.pvd")[0].time, 0.1 + 0.2);
  {
    std::ofstream f(dir + "/bad.pvd");
    f << "<VTKFile type=\"Collection\"><Collection><DataSet file=\"a.vtu\"";
  }
  try {
    PvdSeries::read(dir + "/bad.pvd");
    ADD_FAILURE() << "no error";
  } catch (const InputError& err) {
    EXPECT_NE(std::string(err.what()).find("bad.pvd"), std::string::npos) << err.what();
  }
}

// A short run with --vtk: one frame per snapshot, series with the snapshots' times; a continued run
// extends them; `tillsim vtk` on any subset rebuilds the same series from the snapshots.
TEST(VtkRun, SeriesListEveryFrameWithTheSnapshotTimes) {
  const std::string dir = test_dir();
  State s = test::empty_state({0, 0, 0}, {0.1, 0.1, 0.2}, false);
  s.name = "vtkrun";
  s.params.gravity = {0, 0, Real(-9.81)};
  s.params.bottom_wall = 1;
  test::add_grain(s, {0.05, 0.05, 0.011}, Real(0.01));
  test::add_grain(s, {0.03, 0.05, 0.05}, Real(0.01));
  s.time.t_end = Real(0.004);
  s.time.file_dt = Real(0.001);
  write_state(s, dir + "/in.bin");

  RunOptions run;
  run.input = dir + "/in.bin";
  run.backend = "cpu";
  run.output_dir = dir + "/out";
  run.quiet = true;
  run.vtk = true;
  run_simulation(run);

  auto check = [&](const std::string& out, size_t frames) {
    for (const char* kind : {"grains", "walls"}) {
      const auto e = PvdSeries::read(vtk_pvd_path(out, "vtkrun", kind));
      ASSERT_EQ(e.size(), frames) << kind;
      for (size_t i = 0; i < frames; ++i) {
        const State snap = read_state(snapshot_path(dir + "/out", "vtkrun", int64_t(i)));
        EXPECT_EQ(e[i].time, double(snap.time.t)) << kind << " " << i;
        EXPECT_EQ(e[i].file, fs::path(vtk_frame_path(out, "vtkrun", kind, int64_t(i))).filename().string());
        ASSERT_TRUE(fs::exists(fs::path(out) / e[i].file));
        if (std::string(kind) == "grains") expect_grains_match(snap, (fs::path(out) / e[i].file).string(), false);
      }
    }
  };
  check(dir + "/out", 5);

  // Continue to t = 0.006 from snapshot 2, replacing the old 3..4: frames 0..2 stay, 3..6 are
  // this run's.
  run.input = snapshot_path(dir + "/out", "vtkrun", 2);
  run.t_end = 0.006;
  EXPECT_THROW(run_simulation(run), InputError);  // (not unless told: 3..4 are in the way)
  run.existing = ExistingOutputs::kOverwrite;
  run_simulation(run);
  check(dir + "/out", 7);

  // Convert a subset elsewhere, then the rest: the series holds them all, sorted by time.
  VtkConvertOptions conv;
  conv.output_dir = dir + "/conv";
  conv.jobs = 2;
  conv.quiet = true;
  std::vector<std::string> odd, even;
  for (int i = 0; i < 7; ++i) (i % 2 ? odd : even).push_back(snapshot_path(dir + "/out", "vtkrun", i));
  const auto frames = convert_snapshots_to_vtk(odd, conv);
  ASSERT_EQ(frames.size(), 3u);
  EXPECT_EQ(PvdSeries::read(vtk_pvd_path(conv.output_dir, "vtkrun", "grains")).size(), 3u);
  convert_snapshots_to_vtk(even, conv);
  check(conv.output_dir, 7);
}

TEST(VtkRun, SnapshotIndexFromTheFileName) {
  State s;
  s.time.file_index = 9;
  EXPECT_EQ(snapshot_index("output/a.b.output00042.bin", s), 42);
  EXPECT_EQ(snapshot_index("input/a.bin", s), 8);
  s.time.file_index = 0;
  EXPECT_EQ(snapshot_index("input/a.bin", s), 0);
}

// A state with the pore-pressure grid: its frame holds the .vti (grid of params.fluid over the
// domain, the state's cell arrays) and the grains' fluid arrays.
TEST(VtkFluid, FrameOfAStateWithTheFluidGrid) {
  const std::string dir = test_dir();
  State s = random_state(20, 9);
  FluidParams& fp = s.params.fluid;
  fp.enabled = 1;
  fp.nx = 2, fp.ny = 3, fp.nz = 4;
  const size_t nc = 24;
  for (size_t c = 0; c < nc; ++c) {
    s.fluid.p.push_back(Real(10.0 * double(c)));
    s.fluid.phi.push_back(Real(0.3 + 0.01 * double(c)));
    s.fluid.k.push_back(Real(1e-12 * (1 + double(c))));
    s.fluid.dphi_dt.push_back(Real(-1e-3 * double(c)));
  }
  const VtkFrame f = write_vtk_frame(s, dir, 3, VtkOptions{});
  ASSERT_EQ(f.files.size(), 3u);
  EXPECT_EQ(f.files[2].first, "fluid");
  EXPECT_EQ(f.files[2].second, vtk_frame_path(dir, "vtktest", "fluid", 3));
  auto r = read_vtk<vtkXMLImageDataReader>(f.files[2].second);
  vtkImageData* img = r->GetOutput();
  int ext[6];
  img->GetExtent(ext);
  EXPECT_EQ(ext[1], 2);
  EXPECT_EQ(ext[3], 3);
  EXPECT_EQ(ext[5], 4);
  double sp[3], org[3];
  img->GetSpacing(sp);
  img->GetOrigin(org);
  const Vec3 o = s.params.domain.origin, L = s.params.domain.length;
  // The cell size of the solver's grid, L / n computed in Real: within eps/2 of it (relative).
  const double half_eps = std::numeric_limits<Real>::epsilon() / 2;
  EXPECT_NEAR(sp[0], double(L.x) / 2, double(L.x) / 2 * half_eps);
  EXPECT_NEAR(sp[1], double(L.y) / 3, double(L.y) / 3 * half_eps);
  EXPECT_NEAR(sp[2], double(L.z) / 4, double(L.z) / 4 * half_eps);
  EXPECT_EQ(org[0], double(o.x));
  EXPECT_EQ(org[1], double(o.y));
  EXPECT_EQ(org[2], double(o.z));
  vtkCellData* cd = img->GetCellData();
  for (const char* name : {"pressure", "porosity", "permeability", "dphi_dt"})
    ASSERT_TRUE(array(cd, name, 24, 1)) << name;
  for (const char* name : {"darcy_flux", "relative_fluid_velocity"}) ASSERT_TRUE(array(cd, name, 24, 3)) << name;
  for (vtkIdType c = 0; c < 24; ++c) {
    EXPECT_EQ(cd->GetArray("pressure")->GetTuple1(c), double(s.fluid.p[size_t(c)]));
    EXPECT_EQ(cd->GetArray("porosity")->GetTuple1(c), double(s.fluid.phi[size_t(c)]));
  }
  auto gr = read_vtk<vtkXMLUnstructuredGridReader>(f.files[0].second);
  vtkDataArray* gp = array(gr->GetOutput()->GetPointData(), "pressure", 20, 1);
  ASSERT_TRUE(gp);
  for (vtkIdType i = 0; i < 20; ++i) {
    double x[3] = {double(s.grains.x[size_t(i)]), double(s.grains.y[size_t(i)]), double(s.grains.z[size_t(i)])};
    int sub[3];
    double pc[3];
    ASSERT_TRUE(img->ComputeStructuredCoordinates(x, sub, pc));
    EXPECT_EQ(gp->GetTuple1(i), double(float(s.fluid.p[size_t(img->ComputeCellId(sub))]))) << i;
  }
}

// Grains without a vertical contact load have an infinite eq. 6 ratio; the files hold NaN there
// (VTK's ASCII reader cannot read "inf", and infinities spoil ParaView's colour ranges), in both
// encodings, and no infinity anywhere.
TEST(VtkFluid, NoInfinitiesInAsciiOrBinaryFilesOfFreeGrains) {
  const std::string dir = test_dir();
  State s = random_state(12, 5);
  FluidParams& fp = s.params.fluid;
  fp.enabled = 1;
  fp.nx = 2, fp.ny = 2, fp.nz = 3;
  fp.grad_x = Real(-500);  // Pa/m: a horizontal gradient on every grain
  const size_t nc = 12;
  s.fluid.p.assign(nc, Real(0));
  s.fluid.phi.assign(nc, Real(0.4));
  s.fluid.k.assign(nc, Real(1e-12));
  s.fluid.dphi_dt.assign(nc, Real(0));
  s.fluid.grain_load.assign(s.grains.size(), Real(0));  // free grains: no contact load
  for (bool ascii : {true, false}) {
    VtkOptions o;
    o.ascii = ascii;
    const VtkFrame f = write_vtk_frame(s, dir, ascii ? 0 : 1, o);
    for (const auto& [kind, path] : f.files) {
      std::string text = slurp(path);
      text = text.substr(0, text.find("<AppendedData"));  // the XML (ranges, ASCII data), not raw bytes
      EXPECT_EQ(text.find("inf"), std::string::npos) << path;
      EXPECT_EQ(text.find("Infinity"), std::string::npos) << path;
    }
    auto r = read_vtk<vtkXMLUnstructuredGridReader>(f.files[0].second);
    vtkUnstructuredGrid* ug = r->GetOutput();
    ASSERT_EQ(ug->GetNumberOfPoints(), vtkIdType(s.grains.size())) << (ascii ? "ascii" : "binary");
    vtkDataArray* m = array(ug->GetPointData(), "stability_ratio", 12, 1);
    ASSERT_TRUE(m);
    for (vtkIdType i = 0; i < 12; ++i) EXPECT_TRUE(std::isnan(m->GetTuple1(i))) << i;
    vtkPointData* pd = ug->GetPointData();
    for (int a = 0; a < pd->GetNumberOfArrays(); ++a) {
      vtkDataArray* arr = pd->GetArray(a);
      for (vtkIdType i = 0; i < arr->GetNumberOfValues(); ++i)
        ASSERT_FALSE(
            std::isinf(arr->GetComponent(i / arr->GetNumberOfComponents(), int(i % arr->GetNumberOfComponents()))))
            << arr->GetName();
    }
  }
}

// Every VTK file goes through the one atomic writer: a failed write is one line naming the file,
// leaves no temporary file and an older file unchanged.
TEST(VtkAtomic, FailedWritesOfEveryKindOfFileAreClean) {
  const State s = random_state(2000, 9);  // a .vtu of ~200 kB, beyond the file-size limit below
  FluidFrame fluid;
  fluid.nx = 4, fluid.ny = 3, fluid.nz = 5;
  fluid.pressure.assign(fluid.cells(), 1.0);
  const std::vector<std::pair<std::string, test::AtomicWriter>> writers = {
      {"grains",
       {[](const std::string& d) { return d + "/g.vtu"; },
        [&s](const std::string& d) { write_grains_vtu(s, d + "/g.vtu", VtkOptions{}); }}},
      {"walls",
       {[](const std::string& d) { return d + "/w.vtp"; },
        [&s](const std::string& d) { write_walls_vtp(s, d + "/w.vtp", VtkOptions{}); }}},
      {"fluid",
       {[](const std::string& d) { return d + "/f.vti"; },
        [&fluid](const std::string& d) { write_fluid_vti(fluid, d + "/f.vti", VtkOptions{}); }}},
      {"pvd",
       {[](const std::string& d) { return d + "/x.grains.pvd"; },
        [](const std::string& d) {
          PvdSeries p(d + "/x.grains.pvd");
          p.add(0.5, "x.grains.00001.vtu");
          p.write();
        }}},
  };
  const fs::path base = test_dir();
  for (const auto& [kind, w] : writers)
    for (test::WriteFailure f : test::all_write_failures())
      EXPECT_EQ(test::check_write_failure(w, f, base / kind, 64), "") << kind << ": " << test::write_failure_name(f);
}
