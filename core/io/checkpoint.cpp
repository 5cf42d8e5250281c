#include "checkpoint.hpp"

#include <cstdio>
#include <filesystem>
#include <sstream>

#include "files.hpp"
#include "hdf5_io.hpp"
#include "runtime.hpp"

namespace drumseg {

using namespace h5;

namespace {

template <class V>
std::vector<hsize_t> dims_of(const V& v) {
  std::vector<hsize_t> d;
  for (unsigned r = 0; r < V::rank; ++r) d.push_back(v.extent(r));
  return d;
}

// A whole device array to a double vector (row-major) and back; Real may be
// float, which round-trips exactly through double.
template <class V>
std::vector<double> to_vector(const V& v) {
  auto h = Kokkos::create_mirror_view_and_copy(HostSpace(), v);
  size_t n = 1;
  for (unsigned r = 0; r < V::rank; ++r) n *= h.extent(r);
  std::vector<double> out(n);
  if constexpr (V::rank == 2) {
    size_t k = 0;
    for (size_t a = 0; a < h.extent(0); ++a)
      for (size_t b = 0; b < h.extent(1); ++b) out[k++] = h(a, b);
  } else {
    size_t k = 0;
    for (size_t a = 0; a < h.extent(0); ++a)
      for (size_t b = 0; b < h.extent(1); ++b)
        for (size_t c = 0; c < h.extent(2); ++c) out[k++] = h(a, b, c);
  }
  return out;
}

template <class V>
void from_vector(const V& v, const std::vector<double>& data) {
  auto h = Kokkos::create_mirror_view(v);
  size_t k = 0;
  if constexpr (V::rank == 2) {
    for (size_t a = 0; a < h.extent(0); ++a)
      for (size_t b = 0; b < h.extent(1); ++b) h(a, b) = static_cast<Real>(data[k++]);
  } else {
    for (size_t a = 0; a < h.extent(0); ++a)
      for (size_t b = 0; b < h.extent(1); ++b)
        for (size_t c = 0; c < h.extent(2); ++c) h(a, b, c) = static_cast<Real>(data[k++]);
  }
  Kokkos::deep_copy(v, h);
}

template <class V>
void put(hid_t loc, const std::string& name, const V& v) {
  dataset(loc, name, dims_of(v), to_vector(v));
}

template <class V>
void get(hid_t loc, const std::string& name, const V& v) {
  from_vector(v, read_dataset(loc, name, dims_of(v)));
}

H5Handle open_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw RunError("no checkpoint " + path);
  return H5Handle(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, "open " + path);
}

// The counters and fields of a checkpoint, one list for writing and reading.
template <class C, class F>
void each_counter(C& c, F&& f) {
  f("time", c.t);
  f("step", c.step);
  f("snapshots", c.snapshots);
  f("diagnostics", c.diagnostics);
  f("frames", c.frames);
  f("snapshot_files", c.snapshot_files);
  f("frame_files", c.frame_files);
  f("wall_s", c.wall_s);
  f("worst_min", c.worst_min);
  f("worst_max", c.worst_max);
  f("worst_sum", c.worst_sum);
  f("worst_drift", c.worst_drift);
}

template <class F>
void each_field(const Fields& f, const RealArray2D& viscous_u, const RealArray2D& viscous_w, F&& g) {
  g("phase_fraction", f.phase_fraction);
  g("velocity_x", f.velocity_x);
  g("velocity_z", f.velocity_z);
  g("pressure", f.pressure);
  g("core_marker", f.core_marker);
  g("viscous_velocity_x", viscous_u);
  g("viscous_velocity_z", viscous_w);
}

// The sessions as text, a line each: git hash, backend, threads, t from, t to,
// steps, wall seconds (tab-separated; "-" for a backend not recorded).
std::string sessions_text(const std::vector<RunSession>& sessions) {
  std::string s;
  char b[160];
  for (const auto& r : sessions) {
    std::snprintf(b, sizeof b, "\t%d\t%.17g\t%.17g\t%ld\t%.17g\n", r.threads, r.t_from, r.t_to,
                  r.steps, r.wall_s);
    s += r.git_hash + "\t" + (r.backend.empty() ? "-" : r.backend) + b;
  }
  return s;
}

std::vector<RunSession> sessions_from_text(const std::string& text, const std::string& path) {
  std::vector<RunSession> v;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream l(line);
    RunSession r;
    if (!(l >> r.git_hash >> r.backend >> r.threads >> r.t_from >> r.t_to >> r.steps >> r.wall_s))
      throw RunError(path + ": unreadable session record \"" + line + "\"");
    if (r.backend == "-") r.backend.clear();
    v.push_back(r);
  }
  return v;
}

}  // namespace

void write_checkpoint(const std::string& path, const Problem& p, const RunCounters& c,
                      const RealArray2D& viscous_u, const RealArray2D& viscous_w,
                      const std::string& config_toml, const SolverMemory& memory) {
  const std::string tmp = path + ".tmp";
  {
    H5Handle file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose,
                  "create " + tmp);
    attr_provenance(file, config_toml);
    attr_string(file, "run_name", c.name);
    attr_string(file, "sessions", sessions_text(c.sessions));
    each_counter(c, [&](const char* name, const auto& v) { attr_scalar(file, name, v); });
    dataset(file, "mass0", {hsize_t(c.mass0.size())}, c.mass0);
    if (!c.last_S.empty()) dataset(file, "last_S", {hsize_t(c.last_S.size())}, c.last_S);
    each_field(p.fields, viscous_u, viscous_w,
               [&](const char* name, const auto& v) { put(file, name, v); });
    if (const int n = memory.vectors(); n > 0) {
      attr_scalar(file, "deflation_vectors", static_cast<long long>(n));
      put(file, "deflation_u", memory.deflation_u);
      put(file, "deflation_w", memory.deflation_w);
      dataset(file, "deflation_ritz", {hsize_t(n)}, memory.ritz);
    }
    if (memory.previous_viscous_dt > 0 && memory.previous_viscous_u.data()) {
      attr_scalar(file, "previous_viscous_dt", memory.previous_viscous_dt);
      put(file, "previous_viscous_velocity_x", memory.previous_viscous_u);
      put(file, "previous_viscous_velocity_z", memory.previous_viscous_w);
    }
    if (memory.refined_ratio > 1 && memory.refined_phase_fraction.data()) {
      attr_scalar(file, "refined_ratio", static_cast<long long>(memory.refined_ratio));
      put(file, "refined_phase_fraction", memory.refined_phase_fraction);
      put(file, "refined_core_marker", memory.refined_core_marker);
    }
    check(H5Fflush(file, H5F_SCOPE_GLOBAL), "flush " + tmp);
  }
  commit_file(tmp, path);
}

std::string read_checkpoint_config(const std::string& path) {
  H5Handle file = open_file(path);
  return read_attr_string(file, "config");
}

double read_checkpoint_time(const std::string& path) {
  H5Handle file = open_file(path);
  return read_attr_double(file, "time");
}

RunCounters read_checkpoint(const std::string& path, Problem& p, const RealArray2D& viscous_u,
                            const RealArray2D& viscous_w, SolverMemory* memory) {
  H5Handle file = open_file(path);
  RunCounters c;
  each_counter(c, [&](const char* name, auto& v) {
    if constexpr (std::is_floating_point_v<std::decay_t<decltype(v)>>)
      v = read_attr_double(file, name);
    else
      v = read_attr_llong(file, name);
  });
  c.mass0 = read_dataset(file, "mass0", {hsize_t(p.fields.species + 1)});
  if (H5Aexists(file, "run_name") > 0) c.name = read_attr_string(file, "run_name");
  if (H5Aexists(file, "sessions") > 0) {
    c.sessions = sessions_from_text(read_attr_string(file, "sessions"), path);
  } else {
    // From before sessions were kept: all of it as one, by the binary that
    // wrote the checkpoint (its backend and threads not recorded).
    RunSession r;
    r.git_hash = read_attr_string(file, "git_hash");
    r.t_to = c.t, r.steps = c.step, r.wall_s = c.wall_s;
    c.sessions.push_back(r);
  }
  if (H5Lexists(file, "last_S", H5P_DEFAULT) > 0)
    c.last_S = read_dataset(file, "last_S", {hsize_t(p.fields.species)});
  each_field(p.fields, viscous_u, viscous_w,
             [&](const char* name, const auto& v) { get(file, name, v); });
  if (memory) {
    *memory = SolverMemory();
    if (H5Aexists(file, "deflation_vectors") > 0) {
      const auto n = static_cast<size_t>(read_attr_llong(file, "deflation_vectors"));
      memory->deflation_u =
          RealArray3D("deflation_u", n, viscous_u.extent(0), viscous_u.extent(1));
      memory->deflation_w =
          RealArray3D("deflation_w", n, viscous_w.extent(0), viscous_w.extent(1));
      get(file, "deflation_u", memory->deflation_u);
      get(file, "deflation_w", memory->deflation_w);
      memory->ritz = read_dataset(file, "deflation_ritz", {hsize_t(n)});
    }
    if (H5Aexists(file, "previous_viscous_dt") > 0) {
      memory->previous_viscous_dt = read_attr_double(file, "previous_viscous_dt");
      memory->previous_viscous_u =
          RealArray2D("previous_viscous_u", viscous_u.extent(0), viscous_u.extent(1));
      memory->previous_viscous_w =
          RealArray2D("previous_viscous_w", viscous_w.extent(0), viscous_w.extent(1));
      get(file, "previous_viscous_velocity_x", memory->previous_viscous_u);
      get(file, "previous_viscous_velocity_z", memory->previous_viscous_w);
    }
    if (H5Aexists(file, "refined_ratio") > 0) {
      const int r = static_cast<int>(read_attr_llong(file, "refined_ratio"));
      const IndexRange f = refined_grid(p.grid, r).range;
      memory->refined_ratio = r;
      memory->refined_phase_fraction = RealArray3D(
          "refined_phase_fraction", p.fields.species + 1, f.cells_z(), f.cells_x());
      memory->refined_core_marker = RealArray2D("refined_core_marker", f.cells_z(), f.cells_x());
      get(file, "refined_phase_fraction", memory->refined_phase_fraction);
      get(file, "refined_core_marker", memory->refined_core_marker);
    }
  }
  return c;
}

}  // namespace drumseg
