// Snapshots of the fields: one HDF5 file per output time with an XDMF sidecar
// that ParaView opens, plus snapshots.xmf, the time series of all of them.
// Every file carries the resolved configuration (TOML text), code version,
// time and step as attributes. Files are written to a temporary name and
// renamed (commit_file: synced to disk first), so a crash never leaves a
// half-written snapshot.
#pragma once

#include <string>
#include <vector>

#include "setup.hpp"

namespace drumseg {

class SnapshotWriter {
 public:
  SnapshotWriter(const std::string& dir, const Problem& problem);
  // Writes DIR/snapshot_NNNNNN.h5 and .xmf (NNNNNN = running index) and
  // rewrites DIR/snapshots.xmf. Returns the path of the HDF5 file. With a
  // special_name, writes DIR/special_name.h5 alone, outside the series (the
  // state at a failure).
  std::string write(const Problem& problem, double time, long step,
                    const std::string& special_name = "");
  // On restart: take DIR/snapshot_000000 … snapshot_(count-1) as written (their
  // times are read back for snapshots.xmf); later snapshot files, left by a run
  // killed after its last checkpoint, are overwritten as the run gets there.
  void adopt_existing(long count);
  long count() const { return static_cast<long>(written_.size()); }

 private:
  std::string dir_;
  std::string config_toml_;
  struct Entry {
    std::string h5_name;
    double time;
  };
  std::vector<Entry> written_;
  std::vector<std::string> phase_names_;
};

// `s` as the inside of a JSON string: quotes and backslashes escaped, control
// characters as spaces (summary.json).
std::string json_escape(const std::string& s);

// Write `text` to `path` atomically (temporary file in the same folder, then rename).
void write_file_atomic(const std::string& path, const std::string& text);

// The whole file as text ("" when it cannot be read).
std::string read_text(const std::string& path);

// Our own summary.json (see drivers/run.cpp): the value of the top-level member
// "key" (a member of a nested object or of the "sessions" list never matches),
// a string unquoted, a number or null as written, an object or array as its
// JSON text; "" when there is no such member.
std::string json_field(const std::string& text, const std::string& key);

// The JSON text of the top-level member "key" when it is an object ("" when it
// is absent or not an object), e.g. json_field(json_object(s, "S_species"), "small").
std::string json_object(const std::string& text, const std::string& key);

}  // namespace drumseg
