// Thin helpers over the HDF5 C API for the snapshot and checkpoint writers
// (internal to core/): RAII handles, attributes, double datasets; errors
// become RunError.
#pragma once

#include <hdf5.h>

#include <algorithm>
#include <string>
#include <type_traits>
#include <vector>

#include "error.hpp"

namespace drumseg::h5 {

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

inline void check(herr_t e, const std::string& what) {
  if (e < 0) throw RunError("HDF5: cannot " + what);
}

inline void attr_string(hid_t obj, const std::string& name, const std::string& value) {
  H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose, "copy string type");
  check(H5Tset_size(type, value.empty() ? 1 : value.size()), "size string type");
  check(H5Tset_strpad(type, H5T_STR_NULLTERM), "pad string type");
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose, "create scalar space");
  H5Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose,
             "create attribute " + name);
  check(H5Awrite(a, type, value.c_str()), "write attribute " + name);
}

template <class T>
inline void attr_scalar(hid_t obj, const std::string& name, T value) {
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
inline void dataset(hid_t loc, const std::string& name, const std::vector<hsize_t>& dims,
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

// The provenance every file carries: the resolved configuration (TOML),
// version and git hash of the code that wrote it.
void attr_provenance(hid_t file, const std::string& config_toml);

inline std::string read_attr_string(hid_t obj, const std::string& name) {
  H5Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  H5Handle type(H5Aget_type(a), H5Tclose, "type of attribute " + name);
  const size_t n = H5Tget_size(type);
  std::string s(n, '\0');
  check(H5Aread(a, type, s.data()), "read attribute " + name);
  s.resize(std::min(s.find('\0'), s.size()));
  return s;
}

inline double read_attr_double(hid_t obj, const std::string& name) {
  H5Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  double v = 0;
  check(H5Aread(a, H5T_NATIVE_DOUBLE, &v), "read attribute " + name);
  return v;
}

inline long long read_attr_llong(hid_t obj, const std::string& name) {
  H5Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, "open attribute " + name);
  long long v = 0;
  check(H5Aread(a, H5T_NATIVE_LLONG, &v), "read attribute " + name);
  return v;
}

// A double dataset, which must have the dimensions `dims`.
inline std::vector<double> read_dataset(hid_t loc, const std::string& name,
                                        const std::vector<hsize_t>& dims) {
  H5Handle d(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose, "open dataset " + name);
  H5Handle space(H5Dget_space(d), H5Sclose, "space of " + name);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> have(rank > 0 ? rank : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space, have.data(), nullptr);
  if (have != dims) throw RunError("HDF5: dataset " + name + " has other dimensions than this grid");
  size_t n = 1;
  for (auto x : dims) n *= x;
  std::vector<double> v(n);
  check(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()),
        "read dataset " + name);
  return v;
}

}  // namespace drumseg::h5
