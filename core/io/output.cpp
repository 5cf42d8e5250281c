#include "output.hpp"

#include <hdf5.h>

#include <cctype>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>

#include "diagnostics.hpp"
#include "error.hpp"
#include "files.hpp"
#include "hdf5_io.hpp"
#include "runtime.hpp"

namespace drumseg {

namespace fs = std::filesystem;

void h5::attr_provenance(hid_t file, const std::string& config_toml) {
  h5::attr_string(file, "config", config_toml);
  h5::attr_string(file, "drumseg_version", version());
  h5::attr_string(file, "git_hash", git_hash());
  h5::attr_string(file, "kokkos_version", kokkos_version());
}

std::string json_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '"' || c == '\\')
      o += '\\', o += c;
    else if (static_cast<unsigned char>(c) < 0x20)
      o += ' ';
    else
      o += c;
  }
  return o;
}

void write_file_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) throw RunError("cannot write " + tmp);
  }
  commit_file(tmp, path);
}

std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

namespace {

// One past the closing quote of the JSON string that opens at t[b] == '"'.
size_t string_end(const std::string& t, size_t b) {
  for (size_t k = b + 1; k < t.size(); ++k) {
    if (t[k] == '\\')
      ++k;
    else if (t[k] == '"')
      return k + 1;
  }
  return t.size();
}

size_t skip_space(const std::string& t, size_t k) {
  while (k < t.size() && std::isspace(static_cast<unsigned char>(t[k]))) ++k;
  return k;
}

// One past the JSON value that starts at t[b]: a string, an object or array
// (to its matching bracket, brackets inside strings not counted), or a bare
// number / true / false / null.
size_t value_end(const std::string& t, size_t b) {
  if (b >= t.size()) return b;
  if (t[b] == '"') return string_end(t, b);
  if (t[b] == '{' || t[b] == '[') {
    int depth = 0;
    for (size_t k = b; k < t.size(); ++k) {
      if (t[k] == '"') {
        k = string_end(t, k) - 1;
      } else if (t[k] == '{' || t[k] == '[') {
        ++depth;
      } else if ((t[k] == '}' || t[k] == ']') && --depth == 0) {
        return k + 1;
      }
    }
    return t.size();
  }
  size_t e = b;
  while (e < t.size() && t[e] != ',' && t[e] != '}' && t[e] != ']' &&
         !std::isspace(static_cast<unsigned char>(t[e])))
    ++e;
  return e;
}

// The contents of a JSON string literal [b, e), its \" and \\ undone (json_escape
// writes no other escapes).
std::string unquote(const std::string& t, size_t b, size_t e) {
  std::string v;
  for (size_t k = b + 1; k + 1 < e; ++k) {
    if (t[k] == '\\' && k + 2 < e) ++k;
    v += t[k];
  }
  return v;
}

// [begin, end) of the value of "key" among the members of the outermost object
// of `text`; {npos, npos} when it has no such member (or is not an object).
std::pair<size_t, size_t> member(const std::string& t, const std::string& key) {
  const auto none = std::make_pair(std::string::npos, std::string::npos);
  size_t k = skip_space(t, 0);
  if (k >= t.size() || t[k] != '{') return none;
  for (++k;;) {
    k = skip_space(t, k);
    if (k < t.size() && t[k] == ',') k = skip_space(t, k + 1);
    if (k >= t.size() || t[k] != '"') return none;  // '}' (the end) or not JSON
    const size_t name_end = string_end(t, k);
    const std::string name = unquote(t, k, name_end);
    k = skip_space(t, name_end);
    if (k >= t.size() || t[k] != ':') return none;
    k = skip_space(t, k + 1);
    const size_t e = value_end(t, k);
    if (name == key) return {k, e};
    k = e;
  }
}

}  // namespace

std::string json_field(const std::string& text, const std::string& key) {
  const auto [b, e] = member(text, key);
  if (b == std::string::npos) return "";
  return text[b] == '"' ? unquote(text, b, e) : text.substr(b, e - b);
}

std::string json_object(const std::string& text, const std::string& key) {
  const auto [b, e] = member(text, key);
  if (b == std::string::npos || text[b] != '{') return "";
  return text.substr(b, e - b);
}

namespace {

using namespace h5;

// Interior block [j0, j0+nj) × [i0, i0+ni) of a host 2-D array, row-major.
template <class V>
std::vector<double> interior(const V& a, int j0, int nj, int i0, int ni) {
  std::vector<double> out(static_cast<size_t>(nj) * ni);
  for (int j = 0; j < nj; ++j)
    for (int i = 0; i < ni; ++i) out[static_cast<size_t>(j) * ni + i] = a(j0 + j, i0 + i);
  return out;
}

std::string xdmf_grid(const std::string& h5, const Problem& p, double time,
                      const std::vector<std::string>& scalars, const std::string& indent) {
  const auto& r = p.grid.range;
  std::ostringstream s;
  s.precision(17);
  const std::string dims = "1 " + std::to_string(r.nz) + " " + std::to_string(r.nx);
  s << indent << "<Grid Name=\"drum\" GridType=\"Uniform\">\n"
    << indent << "  <Time Value=\"" << time
    << "\"/>\n"
    // A one-cell-thick 3-D mesh (orders slowest first: Z Y X), so that ParaView
    // shows drum x, z as its X, Y (a 2DCoRectMesh lands in ParaView's Y–Z plane).
    << indent << "  <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"2 " << r.nz + 1 << " "
    << r.nx + 1 << "\"/>\n"
    << indent << "  <Geometry GeometryType=\"ORIGIN_DXDYDZ\">\n"
    << indent
    << "    <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" "
       "Format=\"XML\">0 "
    << p.grid.z0 << " " << p.grid.x0 << "</DataItem>\n"
    << indent
    << "    <DataItem Dimensions=\"3\" NumberType=\"Float\" Precision=\"8\" "
       "Format=\"XML\">"
    << p.grid.dx << " " << p.grid.dx << " " << p.grid.dx << "</DataItem>\n"
    << indent << "  </Geometry>\n";
  for (const auto& name : scalars)
    s << indent << "  <Attribute Name=\"" << name
      << "\" AttributeType=\"Scalar\" Center=\"Cell\">\n"
      << indent << "    <DataItem Dimensions=\"" << dims
      << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << h5 << ":/fields/" << name
      << "</DataItem>\n"
      << indent << "  </Attribute>\n";
  s << indent << "  <Attribute Name=\"velocity\" AttributeType=\"Vector\" Center=\"Cell\">\n"
    << indent << "    <DataItem Dimensions=\"" << dims
    << " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << h5
    << ":/fields/velocity</DataItem>\n"
    << indent << "  </Attribute>\n"
    << indent << "</Grid>\n";
  return s.str();
}

const char* kXdmfHead =
    "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n"
    " <Domain>\n";
const char* kXdmfTail = " </Domain>\n</Xdmf>\n";

}  // namespace

SnapshotWriter::SnapshotWriter(const std::string& dir, const Problem& problem)
    : dir_(dir), config_toml_(to_toml(problem.config)) {
  for (const auto& n : problem.config.mixture.names) phase_names_.push_back(n);
  phase_names_.push_back("air");
  fs::create_directories(dir_);
}

void SnapshotWriter::adopt_existing(long count) {
  written_.clear();
  for (long k = 0; k < count; ++k) {
    char name[64];
    std::snprintf(name, sizeof name, "snapshot_%06ld.h5", k);
    const std::string path = dir_ + "/" + name;
    if (!fs::exists(path)) throw RunError("restart: " + path + " is missing");
    H5Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "open " + path);
    written_.push_back({name, read_attr_double(file, "time")});
  }
}

std::string SnapshotWriter::write(const Problem& p, double time, long step,
                                  const std::string& special_name) {
  const auto& r = p.grid.range;
  const int nx = r.nx, nz = r.nz, n = p.fields.species;
  char name[64];
  if (special_name.empty())
    std::snprintf(name, sizeof name, "snapshot_%06zu", written_.size());
  else
    std::snprintf(name, sizeof name, "%s", special_name.c_str());
  const std::string h5_name = std::string(name) + ".h5";
  const std::string path = dir_ + "/" + h5_name;

  // Device → host, once per snapshot.
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.phase_fraction);
  auto u = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_x);
  auto w = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.velocity_z);
  auto pr = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.pressure);
  auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  auto marker = Kokkos::create_mirror_view_and_copy(HostSpace(), p.fields.core_marker);

  const std::string tmp = path + ".tmp";
  {
    H5Handle file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
                  "create " + tmp);
    attr_provenance(file, config_toml_);
    attr_scalar(file, "time", time);
    attr_scalar(file, "step", step);
    attr_scalar(file, "drum_rotation_angle", p.config.omega() * time);  // lab = drum rotated by Ωt
    attr_scalar(file, "nx", nx);
    attr_scalar(file, "nz", nz);
    attr_scalar(file, "dx", p.grid.dx);
    attr_scalar(file, "x0", p.grid.x0);
    attr_scalar(file, "z0", p.grid.z0);

    H5Handle fields(H5Gcreate2(file, "fields", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                    "create group fields");
    const std::vector<hsize_t> cells{hsize_t(nz), hsize_t(nx)};
    dataset(fields, "kappa", cells, interior(kappa, r.js, nz, r.is, nx));
    std::vector<double> grains(static_cast<size_t>(nx) * nz, 0.0);
    std::vector<std::vector<double>> phase(n + 1);
    for (int s = 0; s <= n; ++s) {
      auto sub = Kokkos::subview(phi, s, Kokkos::ALL, Kokkos::ALL);
      phase[s] = interior(sub, r.js, nz, r.is, nx);
      dataset(fields, "phi_" + phase_names_[s], cells, phase[s]);
      if (s < n)
        for (size_t c = 0; c < grains.size(); ++c) grains[c] += phase[s][c];
    }
    dataset(fields, "phi_grains", cells, grains);
    // Relative concentrations c^ν = φ^ν/φ^g; the mean composition where there
    // are (almost) no grains (docs/physics.md §2).
    for (int s = 0; s < n; ++s) {
      std::vector<double> c(grains.size());
      for (size_t k = 0; k < c.size(); ++k)
        c[k] = grains[k] > 1e-9 ? phase[s][k] / grains[k] : p.config.mixture.fractions[s];
      dataset(fields, "c_" + phase_names_[s], cells, c);
    }
    dataset(fields, "core_marker", cells, interior(marker, r.js, nz, r.is, nx));
    dataset(fields, "pressure", cells, interior(pr, r.js, nz, r.is, nx));
    std::vector<double> vel(static_cast<size_t>(nx) * nz * 3, 0.0);
    for (int j = 0; j < nz; ++j)
      for (int i = 0; i < nx; ++i) {
        const size_t k = (static_cast<size_t>(j) * nx + i) * 3;
        vel[k] = 0.5 * (u(r.js + j, r.is + i) + u(r.js + j, r.is + i + 1));
        vel[k + 1] = 0.5 * (w(r.js + j, r.is + i) + w(r.js + j + 1, r.is + i));
      }
    dataset(fields, "velocity", {hsize_t(nz), hsize_t(nx), 3}, vel);

    // The staggered (MAC) velocities themselves, interior faces.
    H5Handle mac(H5Gcreate2(file, "mac", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                 "create group mac");
    dataset(mac, "velocity_x", {hsize_t(nz), hsize_t(nx + 1)}, interior(u, r.js, nz, r.is, nx + 1));
    dataset(mac, "velocity_z", {hsize_t(nz + 1), hsize_t(nx)}, interior(w, r.js, nz + 1, r.is, nx));

    // The drum outline in the drum frame (polygon vertices, or the radius).
    H5Handle drum(H5Gcreate2(file, "drum", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                  "create group drum");
    if (p.drum.kind == DrumShape::Kind::Circle) {
      attr_string(drum, "shape", "circle");
      attr_scalar(drum, "radius", p.drum.radius);
    } else {
      attr_string(drum, "shape", "polygon");
      std::vector<double> v;
      for (int k = 0; k < p.drum.n; ++k) v.insert(v.end(), {p.drum.v[k].x, p.drum.v[k].z});
      dataset(drum, "vertices", {hsize_t(p.drum.n), 2}, v);
    }
    attr_scalar(drum, "area", p.drum.area());
    attr_scalar(drum, "surface_height_t0", p.surface_height);

    // Angular Fourier amplitudes (m = 1..6) of the smallest species'
    // concentration on rings about the axis (docs/physics.md §5).
    H5Handle fourier(H5Gcreate2(file, "fourier", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                     H5Gclose, "create group fourier");
    std::vector<double> radii;
    const std::vector<double> amp = fourier_modes(p, phi, 8, radii);
    attr_string(fourier, "description",
                "amplitude |C_m| (as of a cos(m theta) term) of c_" + phase_names_[0] +
                    " on rings about the axis, m = 1..6 (columns); points with phi_grains < 0.5 "
                    "take the mean concentration");
    dataset(fourier, "radius", {hsize_t(radii.size())}, radii);
    dataset(fourier, "c_" + phase_names_[0], {hsize_t(radii.size()), 6}, amp);
  }
  commit_file(tmp, path);

  std::vector<std::string> scalars{"kappa", "phi_grains", "pressure", "core_marker"};
  for (int s = 0; s < n; ++s) scalars.push_back("c_" + phase_names_[s]);
  for (const auto& nm : phase_names_) scalars.push_back("phi_" + nm);
  if (!special_name.empty()) return path;
  write_file_atomic(dir_ + "/" + name + ".xmf",
                    kXdmfHead + xdmf_grid(h5_name, p, time, scalars, "  ") + kXdmfTail);
  written_.push_back({h5_name, time});
  std::string series = std::string(kXdmfHead) +
                       "  <Grid Name=\"snapshots\" GridType=\"Collection\" "
                       "CollectionType=\"Temporal\">\n";
  for (const auto& e : written_) series += xdmf_grid(e.h5_name, p, e.time, scalars, "    ");
  series += "  </Grid>\n" + std::string(kXdmfTail);
  write_file_atomic(dir_ + "/snapshots.xmf", series);
  return path;
}

}  // namespace drumseg
