// What a step costs, for `drumseg bench --state`: wall time by stage and the
// loops and host read-backs of the loop layer (parallel.hpp).
//
// * Stage timers: off by default (no effect on a run). When on, each stage
//   boundary fences, so that the time of a stage is its own on a device too.
// * Counters: always on (one integer increment per loop on the calling host
//   thread). `loops` counts every loop of the loop layer, including those a
//   host backend runs inline on the calling thread (on a device each one is a
//   kernel launch); `host_reads` counts the results a loop or copy brings
//   back to the host, each of which waits for the device (a host
//   synchronisation on CUDA).
#pragma once

#include <chrono>

#include "drumseg.hpp"

namespace drumseg {

enum class Stage { Materials, Advection, Viscous, Pressure, Transport, Checks, Count };
inline constexpr int kStages = static_cast<int>(Stage::Count);
inline const char* stage_name(Stage s) {
  static const char* names[kStages] = {"materials", "advection+forces", "viscous",
                                       "pressure",  "transport",        "checks"};
  return names[static_cast<int>(s)];
}

struct Profile {
  bool timing = false;  // stage timers on (fence at every stage boundary)
  double seconds[kStages] = {};
  long loops = 0;       // loops of the loop layer (device kernel launches)
  long host_reads = 0;  // values or arrays read back on the host
  void reset_counts() {
    for (double& s : seconds) s = 0;
    loops = host_reads = 0;
  }
};

// The process's profile (the host code that launches kernels is single-threaded).
inline Profile& profile() {
  static Profile p;
  return p;
}

inline void count_loop() { ++profile().loops; }
inline void count_host_read() { ++profile().host_reads; }

// Adds the wall time of its scope to a stage when the timers are on.
class StageTimer {
 public:
  explicit StageTimer(Stage s) : stage_(s), on_(profile().timing) {
    if (!on_) return;
    Kokkos::fence();
    t0_ = std::chrono::steady_clock::now();
  }
  ~StageTimer() {
    if (!on_) return;
    Kokkos::fence();
    profile().seconds[static_cast<int>(stage_)] +=
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0_).count();
  }
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  Stage stage_;
  bool on_;
  std::chrono::steady_clock::time_point t0_;
};

}  // namespace drumseg
