// Process-wide runtime: Kokkos initialisation (Kokkos 3.4 and 4.x APIs) and the
// description of the build and backend that --version and outputs report.
#pragma once

#include <string>

namespace drumseg {

// Initialises Kokkos for the lifetime of the object (threads from
// OMP_NUM_THREADS, as Kokkos reads it).
class Runtime {
 public:
  Runtime();
  ~Runtime();
  Runtime(const Runtime&) = delete;
  Runtime& operator=(const Runtime&) = delete;
};

std::string version();         // "0.1.0"
std::string git_hash();        // short hash at build time, "-dirty" if modified
std::string kokkos_version();  // "3.4.1"
std::string backend();         // execution space name, e.g. "OpenMP" or "Cuda"
int concurrency();             // threads (host) or the device's concurrency
std::string host_loops();      // how host loops run: "drumseg's pool, 2 threads", …
std::string version_banner();  // the full --version text

}  // namespace drumseg
