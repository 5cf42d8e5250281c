// The worst of a test's per-step phase checks, as a run's summary reports
// them: the largest |M_k/M_k(0) − 1| of any phase against the first check,
// the smallest and the largest φ, and the largest |Σφ − 1|.
#pragma once

#include <algorithm>
#include <cmath>

#include "diagnostics.hpp"

namespace drumseg {

struct WorstChecks {
  explicit WorstChecks(const PhaseCheck& first) : first_(first) {}
  void add(const PhaseCheck& c) {
    for (size_t k = 0; k < c.mass.size(); ++k)
      drift = std::max(drift, std::fabs(c.mass[k] / first_.mass[k] - 1));
    lo = std::min(lo, c.min_phi), hi = std::max(hi, c.max_phi);
    dev = std::max(dev, c.max_sum_error);
  }
  double drift = 0, lo = 1, hi = 0, dev = 0;

 private:
  PhaseCheck first_;
};

}  // namespace drumseg
