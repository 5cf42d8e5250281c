// The subcommands of the drumseg executable.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace drumseg {

struct RunOptions {
  std::string config_path;
  std::string out_dir;  // empty: runs/<config file stem>
  std::string restart_dir;  // run --restart DIR: continue from DIR/checkpoint.h5
  std::vector<std::string> overrides;
  bool overwrite = false;  // run --overwrite: start afresh over an unfinished run in --out
};

struct BenchOptions {
  std::vector<int> cells_across{256, 1024};
  int repeat = 5;
  double tolerance = 1e-8;
  // The drum benchmark: steps of the coupled solver from a stored state.
  std::string state;                   // a checkpoint.h5 (empty: the solver benchmark)
  int steps = 20;
  std::vector<std::string> overrides;  // --set on the checkpoint's configuration
  std::string save_state;              // write the state after the steps (checkpoint format)
  std::string reference;               // compare the velocity after the steps with this one
  int kernels = 0;                     // print the kernels taking most time (this many)
};

struct BatchOptions {
  std::string sweep_path;
  std::string out_dir;  // empty: runs/<sweep file stem>
  int jobs = 0;         // 0: default for the cores and the case size
  bool list = false;
  long only_case = -1;  // --case K
  bool rerun_changed = false;  // --rerun-changed: cases run with another configuration start afresh
};

// Exit status: 0 success, 2 bad input, 1 the run failed.
int run_command(const RunOptions& opt);
int check_command(const RunOptions& opt);
int bench_command(const BenchOptions& opt);
int bench_state_command(const BenchOptions& opt);  // bench --state
// Best of `repeat` triads a = b + s c over n doubles (GB/s counting 3 arrays; bench.cpp).
double stream_triad_gbs(size_t n, int repeat);
// 0 when every case finished, 1 when any did not, 2 bad input, 128 + signal.
int batch_command(const BatchOptions& opt);

}  // namespace drumseg
