// Transport of the phase fractions (docs/transport.md): n grain
// species and the excess air, conservative finite volumes on the cut-cell
// grid, plus the advected core marker.
//
// * Face volume fluxes U = a u Δx from the projected MAC velocity, made
//   discretely divergence-free to round-off before use (the projection leaves
//   ~1e-10 relative; that would make Σφ drift): the net flux of every grid
//   line of z-faces is taken out of its widest face, then each row is swept
//   left to right, every cell's residual going into its east face.
// * Every face carries, per phase, two one-way ("gross") volume fluxes, A→B
//   and B→A, each ≥ 0: the advected volume U φ_face of the upwind side, and
//   the swaps of segregation.hpp (segregation, air expulsion, diffusion). Their
//   difference is the net flux; what leaves a cell through its faces bounds
//   the substep.
// * Scheme numerics.transport_scheme = "second_order" (the default):
//   - face states from a limited upwind-biased reconstruction in each cell
//     (Koren's third-order one by default; MC or van Leer slopes): of the
//     smaller of excess air and grain total φ^g (the larger is 1 minus it),
//     and of the concentrations c^ν = φ^ν/φ^g inside the grains, each with
//     limits of its own; φ^ν_face = φ^g_face c^ν_face. So the face values of the phases sum to 1, lie in [0, 1],
//     the air–grain interface does not flatten the slopes of c, and packed
//     cells have exactly no air at their faces;
//   - advection takes the upwind side's face state; segregation the donor's
//     face state of the phase that leaves and the receiver's of its partner;
//     diffusion the second-order central form with face means (cell values),
//     f and 𝒟 face means of the two cells; air expulsion the cell values (it
//     acts only at the free surface, a front of its compressive flux, where
//     face states would only shorten the substeps it sets);
//   - numerics.transport_streamline_order (default on): in a cell with two
//     inflow and two outflow faces, each outflow face's concentrations are
//     shifted towards the inflow that its streamlines bring (stream-function
//     order along the cell's boundary), within the values around
//     (streamline_faces);
//   - SSP-RK2 (Heun) substeps: φ¹ = φ⁰ + Δt L(φ⁰), φ = φ⁰ + ½Δt (L(φ⁰) + L(φ¹)),
//     as the conservative update of φ⁰ with the mean of the two stages' face
//     fluxes.
//   Scheme "first_order" is that of drumseg 0.9: cell-centre swaps, one
//   van Leer factor for all phases, explicit Euler substeps.
// * Bounds: a substep Δt lets no phase of any cell (group) lose more than
//   0.9 of what it holds in its first stage; the second stage is accepted
//   when Δt · (what leaves at φ¹) ≤ φ⁰ + φ¹ for every phase, which makes
//   φ ≥ 0 (else the substep is redone with a shorter Δt). Of the excess air
//   and the grain total, the smaller is updated from its own flux and the
//   larger is 1 minus it; the main species of a cell is the grain total minus
//   the others: Σφ = 1 exactly, every phase conservative to round-off, every
//   φ in [0, 1] (traces below 1e-14 may dip to −1e-14).
// * Air expulsion split off (numerics.air_expulsion = "split", the default;
//   "coupled" keeps it in the substeps above): the air's
//   fast compaction of the free surface (f_ag = 5 m/s) would otherwise set the
//   substeps of the whole transport. Strang splitting: half a flow step of air
//   expulsion alone, the rest (advection, segregation, diffusion) under its
//   own bound, then the second half of air expulsion. The air operator runs
//   SSP-RK2 substeps (Shu–Osher form) under an a-priori bound: what any phase
//   loses through the faces is at most f_ag h (A_x |ĝ_x| + A_z |ĝ_z|) times
//   its fraction (A: the larger open fraction of the cell's two faces in x,
//   in z, summed over a group), so Δt ≤ 0.9 κ_eff h / (f_ag (A_x|ĝ_x| +
//   A_z|ĝ_z|)), with |ĝ_x|, |ĝ_z| their largest over the step, keeps both
//   stages non-negative for any state whose small-cell groups hold one
//   content each (made so first where they do not): no reduction and no
//   host read-back. Each stage is one kernel that computes a cell's four face
//   swaps itself (the two cells of a face compute it identically, so the
//   phases stay conservative), on the cells a substep can change.
// * Small cells: a cut cell with κ < 0.5 is merged with the neighbour across
//   its widest open face (following chains to a cell with κ ≥ 0.5); after each
//   update the members of a group share the group's content, so the group acts
//   as one cell of the summed volume and small cells do not limit Δt.
#pragma once

#include <type_traits>
#include <vector>

#include "parallel.hpp"
#include "segregation.hpp"
#include "setup.hpp"

namespace drumseg {

struct TransportReport {
  int substeps = 0;
  int air_substeps = 0;  // of the split air expulsion (0 when coupled)
  int rejected = 0;  // second stages that failed the bound and were redone shorter
};

class PhaseTransport {
 public:
  explicit PhaseTransport(const Problem& problem);

  // Advance φ and the core marker of `f` from t by dt with the (projected)
  // velocity and the pressure now in f.
  TransportReport advance(Fields& f, double t, double dt);

  // The face volume fluxes (set_fluxes) and ‖D‖ per cell of the velocity in
  // f, without advancing: what advance() moves the phases with.
  const RealArray2D& set_flow(const Fields& f);

  // The same with the volume fluxes already set (set_fluxes or
  // set_volume_fluxes) and given ‖D‖ per cell; for prescribed flows.
  TransportReport advance_with_fluxes(Fields& f, const RealArray2D& strain, double t, double dt);

  // Verification only (docs/verification.md, closed column): every pair's f
  // (m/s) and 𝒟 (m²/s) fixed instead of computed from the flow.
  void set_constant_rates(double f, double D) { constant_f_ = f, constant_D_ = D, constant_ = true; }

  // Face volume fluxes U = a u Δx (m²/s) from MAC velocities, made
  // divergence-free to round-off.
  void set_fluxes(const RealArray2D& u, const RealArray2D& w);
  // Face volume fluxes given directly (m²/s; closed faces must carry 0),
  // made divergence-free to round-off.
  void set_volume_fluxes(const RealArray2D& ux, const RealArray2D& uz);
  // max over cells of |Σ_faces U| / max over faces |U| (0 when no flow).
  double relative_divergence() const;

  // The face states of the last reconstruction (tests): face_states()(4 q +
  // side, j, i), side W, E, S, N; q = phases, then the core marker.
  const CellMajorArray& face_states() const { return face_; }
  const RealArray2D& flux_x() const { return ux_; }
  const RealArray2D& flux_z() const { return uz_; }
  int merged_cells() const { return merged_; }
  TransportScheme scheme() const { return scheme_; }

  // One-way face fluxes of one evaluation (m²/s): per phase A→B (fwd) and
  // B→A (bwd), and the marker's net flux.
  struct FaceFluxes {
    CellMajorArray fwd_x, bwd_x, fwd_z, bwd_z;
    RealArray2D marker_x, marker_z;
    // Their swaps alone (segregation, diffusion, coupled air expulsion), where
    // numerics.transport_trace_fraction > 0 (else empty).
    CellMajorArray swap_fwd_x, swap_bwd_x, swap_fwd_z, swap_bwd_z;
  };

  // Public only because CUDA forbids extended (KOKKOS_LAMBDA) lambdas in
  // private member functions; not part of the interface.
  void correct_divergence();
  void compute_rates(const Fields& f, const RealArray2D& strain);
  void reconstruct(const Fields& f);
  void reconstruct_first_order(const Fields& f);
  // numerics.transport_streamline_order: after reconstruct (second order).
  void streamline_faces(const Fields& f);
  void face_fluxes(const Fields& f, double gx, double gz, const FaceFluxes& out);
  // w1: the weight of phi1 in the content (phi + w1 phi1). With a trace
  // fraction, the swaps of the phases below it do not count (limit_swaps).
  double max_substep(const RealArray3D& phi, const RealArray3D* phi1, const FaceFluxes& fl,
                     double w1 = 1);
  // Scale down the swaps of fl where, in a substep hs, they would take more of
  // a trace phase out of a cell than 0.9 of its content (the losses of fl from
  // max_substep of the same content, called just before).
  void limit_swaps(const RealArray3D& phi, const RealArray3D* phi1, double hs,
                   const FaceFluxes& fl);
  // The net flux of a, the mean of a and b, or the mean of a, b and c.
  void update(const RealArray3D& phi0, const RealArray2D& marker0, Fields& f, double dt,
              const FaceFluxes& a, const FaceFluxes* b, const FaceFluxes* c = nullptr);
  // Average the content_ of every group (or of those flagged in *only) over
  // its cells into phi and marker.
  // presence: also set it for the group's cells (air_presence_, split air).
  void share_group_content(const RealArray3D& phi, const RealArray2D& marker,
                           const Kokkos::View<int*, MemSpace>* only = nullptr,
                           bool presence = false);
  void equalise_groups(Fields& f);  // groups whose cells differ take their mean
  void set_open_faces();                    // open_faces_ from the apertures
  void set_air_presence(const RealArray3D& phi);
  void mark_air_contacts(const CellBits* near);
  // presence: also set air_presence_ where out is written (the last stage).
  // mark (the first stage): set air_active_ from air_contact_ as it goes,
  // and out = src in the cells that stop being active; on host threads only
  // within 2 of the cells of *near (all if null), and *marked = the active
  // cells. Not mark: only the cells of *near (all if null).
  void air_stage(const RealArray3D& src, const RealArray3D& base, double w_base,
                 const RealArray3D& out, const RealArray2D& marker, double dt, double gx,
                 double gz, bool presence, bool mark, const CellBits* near,
                 const CellBits* marked);
  void clear_marker(Fields& f);
  // live_ for an evaluation of `stage` from phi and marker (see live_).
  void mark_live(const RealArray3D& phi, const RealArray2D& marker, int stage);

  // The kernels above for NP phases known when compiled (NP = 3: two grain
  // species and air, the common mixture: the phase loops unroll), or NP = 0
  // for phases_ at run time; with_phases() picks one.
  template <int NP>
  void compute_rates_n(const Fields& f, const RealArray2D& strain);
  template <int NP>
  void reconstruct_n(const Fields& f);
  template <int NP>
  void streamline_faces_n(const Fields& f);
  template <int NP>
  void face_fluxes_n(const Fields& f, double gx, double gz, const FaceFluxes& out);
  template <int NP>
  void update_n(const RealArray3D& phi0, const RealArray2D& marker0, Fields& f, double dt,
                const FaceFluxes& a, const FaceFluxes* b, const FaceFluxes* c);
  template <int NP>
  void air_stage_n(const RealArray3D& src, const RealArray3D& base, double w_base,
                   const RealArray3D& out, const RealArray2D& marker, double dt, double gx,
                   double gz, bool presence, bool mark, const CellBits* near,
                   const CellBits* marked);
  // Use the run-time kernels (NP = 0) for every mixture (tests compare them).
  void set_generic_kernels(bool on) { generic_kernels_ = on; }
  // The split air expulsion's substeps after the first visit only the band
  // around the last one's active cells (host threads; the same values as
  // visiting every cell, which tests compare with `false`).
  void set_air_bands(bool on) { air_bands_ = on; }
  bool air_bands() const { return air_bands_ && kHostKernels && air_bits_[0].usable(); }
  template <class F>
  void with_phases(const F& f) const {
    if (phases_ == 3 && !generic_kernels_)
      f(std::integral_constant<int, 3>());
    else
      f(std::integral_constant<int, 0>());
  }

 private:
  // stage: which RK stage's fluxes `out` holds (the bit of its cells in live_).
  void evaluate(Fields& f, const RealArray2D& strain, double gx, double gz, const FaceFluxes& out,
                int stage);
  // Air expulsion alone over [t, t + dt] (split transport); returns its substeps.
  int advance_air(Fields& f, double t, double dt);
  // The a-priori forward-Euler bound of the air expulsion for ĝ = (gx, gz).
  double air_substep_bound(double gx, double gz) const;
  // The transport without the split air expulsion, or all of it (coupled).
  void advance_coupled(Fields& f, const RealArray2D& strain, double t, double dt,
                       TransportReport& rep);
  void advance_rk32(Fields& f, const RealArray2D& strain, double t, double dt,
                    TransportReport& rep);

  Grid grid_;
  CutCells cut_;
  SegregationLaw law_;
  TransportScheme scheme_ = TransportScheme::SecondOrder;
  SlopeLimiter limiter_ = SlopeLimiter::Koren;
  double thinc_beta_ = 3.5;  // numerics.thinc_beta (limiter_ ThincBvd)
  double thinc_still_cells_ = 1;  // numerics.thinc_still_cells (limiter_ ThincBvd)
  TransportIntegrator integrator_ = TransportIntegrator::SspRk22;
  bool split_air_ = false;
  int phases_ = 0;  // n + 1
  double omega_ = 0;           // rad/s, turns ĝ in the drum frame
  double core_threshold_ = 0;
  RealArray2D ux_, uz_;             // m²/s, face volume fluxes
  RealArray2D strain_;              // ‖D‖ per cell
  // The rows' extents of the cells inside the drum, and of the faces around
  // them: the kernels visit nothing outside (what they write there is 0).
  RowSpans cells_, faces_;
  bool generic_kernels_ = false;
  bool air_bands_ = true;
  RealArray3D pair_f_;              // f_νλ per pair and cell, m/s
  RealArray2D diff_;                // 𝒟/Δx per cell, m/s
  RealArray2D inertial_;            // I per cell
  CellMajorArray face_;             // face states: 4 (q) + side (W, E, S, N); q = phases, marker
  bool streamline_order_ = false;   // numerics.transport_streamline_order
  CellMajorArray face_out_;         // its output, then swapped with face_
  FaceFluxes stage_[3];             // the RK stages' face fluxes
  // Where an evaluation works (numerics.transport_skip_grain_free): bit 0 a
  // cell within one cell of grains above kTrace (its faces carry grains),
  // bit 1 + s a cell within two cells of them in the evaluation of stage s
  // (rates, face states, losses and updates), or grouped; grain_here_ the
  // cells that hold such grains. Every bit set when the skip is off.
  DevArray2D<int> live_, grain_here_;
  bool skip_grain_free_ = true;
  int live_bits_ = 2;               // the bit of the stage being evaluated
  int stage_bit(const FaceFluxes* F) const { return 2 << int(F - stage_); }
  RealArray3D phi0_;                // φ at the start of a substep
  RealArray3D phi1_;                // first stage of an air-expulsion substep (split)
  DevArray2D<int> air_contact_, air_active_;  // cells the air substep can change (split)
  CellBits air_bits_[2];  // host threads: the active cells of the last and this substep
  // Per cell: bit 0 air, bit 1 grains above the trace level kTrace (kept
  // up to date through an air-expulsion half-step); the open faces W, E, S,
  // N as bits 0–3 (split).
  DevArray2D<int> air_presence_, open_faces_;
  Kokkos::View<int*, MemSpace> group_flag_;    // per group: its cells differed (split)
  // Per cell inside the drum, host: κ_eff h and the group's A_x, A_z (split air).
  std::vector<double> air_volume_, air_ax_, air_az_;
  RealArray2D marker0_;
  RealArray3D content_;             // κ φ after an update: phases, marker, grain total
  RealArray2D kappa_eff_;           // κ of a cell's group (its own κ when not merged)
  DevArray2D<int> grouped_;         // 1 for the cells of a group
  CellMajorArray loss_;             // per phase and cell: outflow per unit time, m²/s
  CellMajorArray swap_loss_;        // its swaps' part, then their factor θ (trace fraction)
  DevArray2D<int> swap_limited_;    // 1 where a phase's θ < 1
  double trace_fraction_ = 0;       // numerics.transport_trace_fraction
  // The content below which a phase is a trace (per unit of the stage's 1 + w1).
  double trace_threshold(bool two, double w1) const { return trace_fraction_ * (two ? 1 + w1 : 1); }
  Kokkos::View<int*, MemSpace> line_face_;  // i of the widest open z-face of line j, −1 none
  Kokkos::View<int*, MemSpace> group_start_, group_cells_;  // CSR: group g's cells (j·cx + i)
  int groups_ = 0, merged_ = 0;
  bool constant_ = false;
  double constant_f_ = 0, constant_D_ = 0;
};

}  // namespace drumseg
