// The XML of a .pvd series, read and written with VTK's XML element tree (vtkXMLDataElement,
// vtkXMLUtilities: its expat parser, entity encoding and decoding). Built only with VTK.
#include <vtkIndent.h>
#include <vtkSmartPointer.h>
#include <vtkXMLDataElement.h>
#include <vtkXMLUtilities.h>

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "tillsim/atomic_file.h"
#include "tillsim/error.h"
#include "tillsim/pvd_series.h"

namespace tillsim {

namespace {

// A time with every bit of the double (the default stream precision would round it).
std::string exact(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

vtkSmartPointer<vtkXMLDataElement> element(const char* name) {
  auto e = vtkSmartPointer<vtkXMLDataElement>::New();
  e->SetName(name);
  return e;
}

}  // namespace

void PvdSeries::write() const {
  auto root = element("VTKFile");
  root->SetAttribute("type", "Collection");
  root->SetAttribute("version", "1.0");
  root->SetAttribute("byte_order", "LittleEndian");
  root->SetAttribute("header_type", "UInt64");
  auto collection = element("Collection");
  for (const PvdEntry& e : entries()) {
    auto d = element("DataSet");
    d->SetAttribute("timestep", exact(e.time).c_str());
    d->SetAttribute("group", "");
    d->SetIntAttribute("part", e.part);
    d->SetAttribute("file", e.file.c_str());
    collection->AddNestedElement(d);
  }
  root->AddNestedElement(collection);
  std::ostringstream x;
  x << "<?xml version=\"1.0\"?>\n";
  vtkIndent indent;
  vtkXMLUtilities::FlattenElement(root, x, &indent, 0);
  x << "\n";
  write_file_atomically(path_, x.str());
}

std::vector<PvdEntry> PvdSeries::read(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path + ": cannot open the .pvd series");
  vtkSmartPointer<vtkXMLDataElement> root;
  root.TakeReference(vtkXMLUtilities::ReadElementFromFile(path.c_str()));
  if (!root) throw InputError(path + ": not well-formed XML: not a .pvd series");
  const char* type = root->GetAttribute("type");
  if (std::string(root->GetName() ? root->GetName() : "") != "VTKFile" || !type || std::string(type) != "Collection")
    throw InputError(path + ": not a VTK Collection (.pvd) file");
  vtkXMLDataElement* collection = root->FindNestedElementWithName("Collection");
  std::vector<PvdEntry> out;
  if (!collection) return out;
  for (int i = 0; i < collection->GetNumberOfNestedElements(); ++i) {
    vtkXMLDataElement* d = collection->GetNestedElement(i);
    if (std::string(d->GetName() ? d->GetName() : "") != "DataSet") continue;
    PvdEntry e;
    const char* file = d->GetAttribute("file");
    if (!file) throw InputError(path + ": a DataSet without a file attribute");
    e.file = file;
    if (const char* t = d->GetAttribute("timestep"); t && !d->GetScalarAttribute("timestep", e.time))
      throw InputError(path + ": bad timestep \"" + t + "\"");
    if (const char* p = d->GetAttribute("part"); p && *p && !d->GetScalarAttribute("part", e.part))
      throw InputError(path + ": bad part \"" + p + "\"");
    out.push_back(e);
  }
  return out;
}

}  // namespace tillsim
