// Diagnostics of docs/physics.md §5 and the per-step checks of docs/physics.md §6.7.
//
// * check_phases(): device reductions every step: the mass (area) of every
//   phase inside the drum, min/max of every φ, max |Σφ − 1| and the count of
//   non-finite values.
// * Diagnostics: one row of DIR/timeseries.csv per output.diagnostics_interval,
//   computed on a host copy (scheduled output). S and the core area are those
//   of the grid the phases are transported on (a finer one than the flow's
//   with numerics.transport_refinement > 1), the rest the flow grid's:
//     S               Danckwerts segregation intensity of the smallest species,
//                     cells weighted by φ^g κ (for n ≥ 3 also S_<name> of each);
//     core_area_m2    Σ κ ψ ΔxΔz of the core marker ψ (grains whose inertial
//                     number never exceeded output.core_inertial_number);
//     max_speed_mps   largest speed relative to the drum (cell centres) in the
//                     grains (φ^g ≥ 0.5; the air, dragged along, is left out);
//     surface_angle_deg  inclination of the least-squares line through the
//                     φ^g = 0.5 crossings, lab frame, positive when the surface
//                     is raised on the side the drum lifts (for Ω = 0: rising
//                     towards +x);
//     avalanche_depth_m  at the middle of that line, along its inward normal:
//                     from the φ^g = 0.5 crossing to where the speed relative to
//                     the drum first falls below 1 % of its peak on the line;
//     mass_drift_max  max over phases of |M(t)/M(0) − 1|.
// * fourier_modes(): amplitudes of the angular modes m = 1..6 of the smallest
//   species' concentration on rings about the axis (FFTW), for the snapshots.
#pragma once

#include <cstdio>
#include <string>
#include <vector>

#include "setup.hpp"

namespace drumseg {

struct PhaseCheck {
  std::vector<double> mass;  // m², Σ κ φ^k ΔxΔz per phase (air last)
  double min_phi = 0, max_phi = 0, max_sum_error = 0;
  long nonfinite = 0;
};

PhaseCheck check_phases(const Problem& p);

struct DiagnosticsRow {
  double t = 0, S = 0, core_area = 0, max_speed = 0, surface_angle_deg = 0, avalanche_depth = 0,
         mass_drift = 0;
  std::vector<double> S_species;  // every species (n ≥ 3 only written)
};

using HostPhases = RealArray3D::HostMirror;
using HostField = RealArray2D::HostMirror;

// Segregation intensity of species k from host copies of φ(phase, j, i) and κ.
double segregation_intensity(const Problem& p, const HostPhases& phi, const HostField& kappa,
                             int k);

// Mode amplitudes |C_m| (m = 1..6, as a cos(mθ) amplitude) of c of the smallest
// species on `rings` rings at radii (r + ½)/rings × inradius; points where
// φ^g < 0.5 take the mean concentration. Returns rings × 6 values, row-major;
// `radii` gets the ring radii (m).
std::vector<double> fourier_modes(const Problem& p, const HostPhases& phi, int rings,
                                  std::vector<double>& radii);

class Diagnostics {
 public:
  // Opens DIR/timeseries.csv and writes its header (append: adds to the rows
  // already there, on restart). `transport`: the problem whose grid carries
  // the phases (p itself, or the finer transport grid of p).
  Diagnostics(const std::string& dir, const Problem& p, const Problem& transport,
              bool append = false);
  Diagnostics(const std::string& dir, const Problem& p, bool append = false)
      : Diagnostics(dir, p, p, append) {}
  ~Diagnostics();
  Diagnostics(const Diagnostics&) = delete;
  Diagnostics& operator=(const Diagnostics&) = delete;

  DiagnosticsRow compute(const Problem& p, const Problem& transport, double t,
                         double mass_drift) const;
  DiagnosticsRow compute(const Problem& p, double t, double mass_drift) const {
    return compute(p, p, t, mass_drift);
  }
  void write(const DiagnosticsRow& row);
  // Every row written so far on disk (fsync), before a checkpoint is committed.
  void sync();

 private:
  std::FILE* file_ = nullptr;
  int species_ = 0;
  HostField kappa_, ax_, az_;  // the cut cells, fixed for the run: copied once
  HostField transport_kappa_;  // those of the transport grid
};

}  // namespace drumseg
