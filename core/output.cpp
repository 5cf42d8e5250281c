#include "output.hpp"

#include <hdf5.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "diagnostics.hpp"
#include "error.hpp"
#include "runtime.hpp"

namespace drumseg {

namespace fs = std::filesystem;

void write_file_atomic(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) throw RunError("cannot write " + tmp);
  }
  fs::rename(tmp, path);
}

namespace {

// Thin RAII over the HDF5 C API, throwing RunError on failure.
struct H5Handle {
  hid_t id;
  herr_t (*close)(hid_t);
  H5Handle(hid_t i, herr_t (*c)(hid_t), const std::string& what) : id(i), close(c) {
    if (id < 0) throw RunError("HDF5: cannot " + what);
  }
  ~H5Handle() { close(id); }
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  operator hid_t() const { return id; }
};

void check(herr_t e, const std::string& what) {
  if (e < 0) throw RunError("HDF5: cannot " + what);
}

void attr_string(hid_t obj, const std::string& name, const std::string& value) {
  H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "copy string type");
  check(H5Tset_size(type, value.empty() ? 1 : value.size()), "size string type");
  check(H5Tset_strpad(type, H5T_STR_NULLTERM), "pad string type");
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose, "create scalar space");
  H5Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
             "create attribute " + name);
  check(H5Awrite(a, type, value.c_str()), "write attribute " + name);
}

template <class T>
void attr_scalar(hid_t obj, const std::string& name, T value) {
  const hid_t type = std::is_floating_point<T>::value ? H5T_NATIVE_DOUBLE : H5T_NATIVE_LLONG;
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose, "create scalar space");
  H5Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
             "create attribute " + name);
  if constexpr (std::is_floating_point<T>::value) {
    const double v = value;
    check(H5Awrite(a, type, &v), "write attribute " + name);
  } else {
    const long long v = value;
    check(H5Awrite(a, type, &v), "write attribute " + name);
  }
}

// A compressed double dataset of the given shape (row-major, last index fastest).
void dataset(hid_t loc, const std::string& name, const std::vector<hsize_t>& dims,
             const std::vector<double>& data) {
  H5Handle space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr), H5Sclose,
                 "create space for " + name);
  H5Handle plist(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "create property list");
  std::vector<hsize_t> chunk(dims);
  chunk[0] = std::min<hsize_t>(dims[0], 64);
  check(H5Pset_chunk(plist, static_cast<int>(chunk.size()), chunk.data()), "chunk " + name);
  check(H5Pset_shuffle(plist), "shuffle " + name);
  check(H5Pset_deflate(plist, 1), "deflate " + name);
  H5Handle d(
      H5Dcreate2(loc, name.c_str(), H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, plist, H5P_DEFAULT),
      H5Dclose, "create dataset " + name);
  check(H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()),
        "write dataset " + name);
}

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
    attr_string(file, "config", config_toml_);
    attr_string(file, "drumseg_version", version());
    attr_string(file, "git_hash", git_hash());
    attr_string(file, "kokkos_version", kokkos_version());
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
    // are (almost) no grains (SPEC §2).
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
    // concentration on rings about the axis (SPEC §5).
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
  fs::rename(tmp, path);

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
