// Implicit viscous operator (docs/physics.md §2): symmetric positive definite, second-order
// accurate against a manufactured no-slip flow in a circle, and solvable by CG with the
// block and the coupled multigrid preconditioners at the 1e5 : 1e-3 viscosity contrast, the
// coupled one also with its interface solve.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <tuple>

#include "config.hpp"
#include "materials.hpp"
#include "parallel.hpp"
#include "profiling.hpp"
#include "setup.hpp"
#include "synthetic_fields.hpp"
#include "viscosity.hpp"

using namespace drumseg;

namespace {

Problem problem(const std::vector<std::string>& overrides) {
  return make_problem(parse_config_string("", "test", overrides));
}

// η: eta_grains where there are grains, eta_air elsewhere; ρ from the mixture.
void properties(const Problem& p, Real eta_grains, Real eta_air, RealArray2D& eta,
                RealArray2D& rho) {
  const IndexRange r = p.grid.range;
  eta = RealArray2D("eta", r.cells_z(), r.cells_x());
  rho = RealArray2D("rho", r.cells_z(), r.cells_x());
  compute_density(p.fields, Mixture::from(p.config.mixture), rho);
  const auto phi = p.fields.phase_fraction;
  const int air = p.fields.air();
  par_for_2d(
      "eta", 0, r.cells_z() - 1, 0, r.cells_x() - 1, KOKKOS_LAMBDA(int j, int i) {
        const Real g = 1 - phi(air, j, i);
        eta(j, i) = g * eta_grains + (1 - g) * eta_air;
      });
}

// Σ a·b over both components, and Σ |a·b| (the scale of its round-off).
std::pair<double, double> component_dot(const RealArray2D& au, const RealArray2D& aw,
                                        const RealArray2D& bu, const RealArray2D& bw) {
  double s = 0, m = 0;
  for (const auto& [a, b] : {std::pair{au, bu}, std::pair{aw, bw}}) {
    auto ha = Kokkos::create_mirror_view_and_copy(HostSpace(), a);
    auto hb = Kokkos::create_mirror_view_and_copy(HostSpace(), b);
    for (size_t j = 0; j < ha.extent(0); ++j)
      for (size_t i = 0; i < ha.extent(1); ++i)
        s += ha(j, i) * hb(j, i), m += std::fabs(ha(j, i) * hb(j, i));
  }
  return {s, m};
}

}  // namespace

TEST(Viscosity, OperatorIsSymmetricPositiveDefiniteOnCutCells) {
  const Problem p = problem({"numerics.cells_across=64", "drum.orientation_deg=17"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  ViscousSolver vs(p.grid, p.cut, p.drum);
  vs.set_coefficients(eta, rho, 1e-3);
  Fields a = make_fields(p.grid, 2), b = make_fields(p.grid, 2), la = make_fields(p.grid, 2),
         lb = make_fields(p.grid, 2);
  fill_random_velocity(a, p.cut, 1.0, 11);
  fill_random_velocity(b, p.cut, 1.0, 21);
  vs.apply(a.velocity_x, a.velocity_z, la.velocity_x, la.velocity_z);
  vs.apply(b.velocity_x, b.velocity_z, lb.velocity_x, lb.velocity_z);
  auto dot = [](const Fields& x, const Fields& y) {
    return component_dot(x.velocity_x, x.velocity_z, y.velocity_x, y.velocity_z);
  };
  const auto ab = dot(la, b), ba = dot(a, lb), aa = dot(la, a);
  EXPECT_NEAR(ab.first, ba.first, 1e-12 * std::max(ab.second, ba.second));
  EXPECT_GT(aa.first, 0);
}

namespace {

// u = U ∇×ψ, ψ = (R² − r²)²: divergence-free, zero on the wall r = R, so
// ∇·(2ηD) = η∇²u = η U (32 z, −32 x) for constant η.
constexpr double kR = 0.1, kU = 100, kEta = 1, kRho = 1, kDt = 1e3;

KOKKOS_INLINE_FUNCTION double exact_u(double x, double z) {
  return -4 * kU * z * (kR * kR - x * x - z * z);
}
KOKKOS_INLINE_FUNCTION double exact_w(double x, double z) {
  return 4 * kU * x * (kR * kR - x * x - z * z);
}

struct Manufactured {
  PcgResult solve;
  double error = 0;      // max over velocity points inside the fluid
  double error_far = 0;  // max over u-points at least 2h from the wall
};

// Max |u − u_e| (and |w − w_e| when with_w) over solved points within radius.
double max_error(const Grid& g, const RealArray2D& du, const RealArray2D& dw, const RealArray2D& u,
                 const RealArray2D& w, double radius, bool with_w) {
  const IndexRange r = g.range;
  double err = 0;
  Kokkos::parallel_reduce(
      "manufactured_error",
      Kokkos::MDRangePolicy<ExecSpace, Kokkos::Rank<2>>({r.js, r.is}, {r.je + 2, r.ie + 2}),
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        if (j <= r.je && du(j, i) > 0) {
          const double x = g.x_face(i), z = g.z_centre(j);
          const double e = std::fabs(u(j, i) - exact_u(x, z));
          if (x * x + z * z < radius * radius) acc = e > acc ? e : acc;
        }
        if (with_w && i <= r.ie && dw(j, i) > 0) {
          const double x = g.x_centre(i), z = g.z_face(j);
          const double e = std::fabs(w(j, i) - exact_w(x, z));
          if (x * x + z * z < radius * radius) acc = e > acc ? e : acc;
        }
      },
      Kokkos::Max<double>(err));
  return err;
}

Manufactured solve_manufactured(int n) {
  const Problem p = problem({"drum.shape=circle", "drum.radius=0.1", "drum.fill=0.3",
                             "numerics.cells_across=" + std::to_string(n)});
  const IndexRange r = p.grid.range;
  RealArray2D eta_c("eta", r.cells_z(), r.cells_x()), rho_c("rho", r.cells_z(), r.cells_x());
  Kokkos::deep_copy(eta_c, kEta);
  Kokkos::deep_copy(rho_c, kRho);
  ViscousSolver vs(p.grid, p.cut, p.drum);
  vs.set_coefficients(eta_c, rho_c, kDt);
  const Grid g = p.grid;
  RealArray2D bu("bu", r.cells_z(), r.cells_x() + 1), bw("bw", r.cells_z() + 1, r.cells_x());
  RealArray2D u("u", r.cells_z(), r.cells_x() + 1), w("w", r.cells_z() + 1, r.cells_x());
  const auto du = vs.inertia_u(), dw = vs.inertia_w();
  // b = D u_e + h² (−η∇²u_e); D = ρ h²/Δt, so h² = D Δt / ρ.
  par_for_2d(
      "manufactured_rhs", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(int j, int i) {
        if (j <= r.je && du(j, i) > 0) {
          const double x = g.x_face(i), z = g.z_centre(j);
          bu(j, i) = du(j, i) * exact_u(x, z) + du(j, i) * kDt / kRho * (-kEta * 32 * kU * z);
        }
        if (i <= r.ie && dw(j, i) > 0) {
          const double x = g.x_centre(i), z = g.z_face(j);
          bw(j, i) = dw(j, i) * exact_w(x, z) + dw(j, i) * kDt / kRho * (kEta * 32 * kU * x);
        }
      });
  Manufactured m;
  m.solve = vs.solve_with_rhs(bu, bw, u, w, 1e-12, 300);
  // A point of a cut face can lie outside the drum, where u_e has no meaning.
  m.error = max_error(g, du, dw, u, w, kR, true);
  m.error_far = max_error(g, du, dw, u, w, kR - 2 * g.dx, false);
  return m;
}

}  // namespace

TEST(Viscosity, ManufacturedNoSlipFlowInACircleConverges) {
  const double umax = 4 * kU * kR * kR * kR * 2 / (3 * std::sqrt(3.0));  // max of 4Ur(R²−r²)
  double previous = 0, previous_far = 0;
  for (int n : {32, 64, 128}) {
    const Manufactured m = solve_manufactured(n);
    ASSERT_TRUE(m.solve.converged) << n;
    std::printf(
        "viscous manufactured flow, %d cells: %d iterations, max error %.3g (2h from the "
        "wall %.3g) of %.3g\n",
        n, m.solve.iterations, m.error, m.error_far, umax);
    // Second order away from the wall, better than first order at it.
    if (previous > 0) {
      EXPECT_GT(std::log2(previous / m.error), 1.2) << n;
      EXPECT_GT(std::log2(previous_far / m.error_far), 1.5) << n;
    }
    previous = m.error;
    previous_far = m.error_far;
  }
  EXPECT_LT(previous, 0.005 * umax);
}

TEST(Viscosity, BlockMultigridCgConvergesWithTheViscosityContrast) {
  for (int n : {128, 256}) {
    const Problem p = problem({"numerics.cells_across=" + std::to_string(n)});
    RealArray2D eta, rho;
    properties(p, 1e5, 1e-3, eta, rho);
    ViscousSolver vs(p.grid, p.cut, p.drum);
    vs.set_coefficients(eta, rho, 1e-3);
    Fields f = make_fields(p.grid, 2);
    fill_random_velocity(f, p.cut, 0.1, 5);
    const PcgResult res = vs.solve(f.velocity_x, f.velocity_z, 1e-10, 300);
    // The same with float V-cycles (numerics.preconditioner_precision).
    ViscousSolver vf(p.grid, p.cut, p.drum, 2, 0, Precision::Float);
    vf.set_coefficients(eta, rho, 1e-3);
    Fields g = make_fields(p.grid, 2);
    fill_random_velocity(g, p.cut, 0.1, 5);
    EXPECT_EQ(vf.multigrid_u().precision(), Precision::Float);
    const PcgResult rf = vf.solve(g.velocity_x, g.velocity_z, 1e-10, 300);
    std::printf(
        "viscous solve, eta 1e5 : 1e-3, dt 1e-3, %d cells across: %d iterations (float "
        "V-cycles: %d)\n",
        n, res.iterations, rf.iterations);
    EXPECT_TRUE(res.converged) << n;
    EXPECT_LE(res.iterations, 60) << n;
    EXPECT_TRUE(rf.converged) << n;
    // Measured 47 and 59 against 42 and 50: float rounding in the V-cycles
    // costs iterations at this contrast and tolerance.
    EXPECT_LE(rf.iterations, 1.25 * res.iterations) << n;
  }
}

namespace {

// Every cut cell less than half inside above the free surface gets η = 1e5
// (grains at the cap); returns how many.
int grains_in_slivers_above_fill(const Problem& p, const RealArray2D& eta) {
  const IndexRange r = p.grid.range;
  const auto kappa = p.cut.volume_fraction;
  const double surface = p.surface_height;
  const Grid g = p.grid;
  int slivers = 0;
  par_sum_2d(
      "sliver_grains", r.js, r.je, r.is, r.ie,
      KOKKOS_LAMBDA(int j, int i, int& acc) {
        if (kappa(j, i) > 0 && kappa(j, i) < 0.5 && g.z_centre(j) > surface) {
          eta(j, i) = 1e5;
          acc += 1;
        }
      },
      slivers);
  return slivers;
}

}  // namespace

// Grains caught at rest in the sliver cut cells along the wall above the fill
// (η at the cap in the air): without linking they make the CG slow with either
// preconditioner; with linking at 0.5 (the configuration's default; the
// class's is 0) the solve is fast again, and the operator's viscosities follow
// the rule exactly: cells at least half inside keep theirs, a smaller one takes
// that of its edge neighbour with the most fluid (when fuller than itself).
TEST(Viscosity, LinkingSliverCellsRestoresTheCgConvergence) {
  const Problem p = problem({"numerics.cells_across=128"});
  const IndexRange r = p.grid.range;
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  const int slivers = grains_in_slivers_above_fill(p, eta);
  ASSERT_GT(slivers, 20);
  auto given = Kokkos::create_mirror_view_and_copy(HostSpace(), eta);
  auto k = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
  int iterations[2][2] = {{0, 0}, {0, 0}};  // [block Gauss–Seidel][linked]
  for (int gs = 0; gs < 2; ++gs)
    for (int linked = 0; linked < 2; ++linked) {
      ViscousSolver vs(p.grid, p.cut, p.drum, 2, linked ? 0.5 : 0.0);
      vs.set_block_gauss_seidel(gs == 1);
      vs.set_coefficients(eta, rho, 1e-3);
      Fields f = make_fields(p.grid, 2);
      fill_random_velocity(f, p.cut, 0.1, 5);
      const PcgResult res = vs.solve(f.velocity_x, f.velocity_z, 1e-10, 300);
      if (linked) {
        EXPECT_TRUE(res.converged) << gs;
      }
      iterations[gs][linked] = res.iterations;
      auto used = Kokkos::create_mirror_view_and_copy(HostSpace(), vs.linked_viscosity());
      int changed = 0;
      for (int j = r.js; j <= r.je; ++j)
        for (int i = r.is; i <= r.ie; ++i) {
          Real expected = given(j, i);
          if (linked && k(j, i) > 0 && k(j, i) < 0.5) {
            Real best = k(j, i);
            for (auto [a, b] : {std::pair{-1, 0}, {1, 0}, {0, -1}, {0, 1}})
              if (k(j + a, i + b) > best) best = k(j + a, i + b), expected = given(j + a, i + b);
          }
          ASSERT_EQ(used(j, i), expected) << j << " " << i << " linked " << linked;
          changed += used(j, i) != given(j, i);
        }
      if (linked) {
        EXPECT_GT(changed, slivers / 2) << gs;
      } else {
        EXPECT_EQ(changed, 0);
      }
    }
  for (int gs = 0; gs < 2; ++gs) {
    std::printf(
        "viscous solve (%s) with %d sliver cells at eta 1e5 above the fill: %d iterations "
        "(300: not converged), %d with linking\n",
        gs ? "block Gauss-Seidel" : "block Jacobi", slivers, iterations[gs][0], iterations[gs][1]);
    EXPECT_LE(iterations[gs][1], 60) << gs;
    EXPECT_GT(iterations[gs][0], 2 * iterations[gs][1]) << gs;
  }
}

// The block Gauss–Seidel preconditioner's coupling r − A_wu x (and r − A_uw x)
// is what the whole operator gives for (x, 0) (and (0, x)).
TEST(Viscosity, CouplingTermsMatchTheOperator) {
  const Problem p = problem({"numerics.cells_across=64"});
  const IndexRange r = p.grid.range;
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_coefficients(eta, rho, 1e-3);
  Fields x = make_fields(p.grid, 2), res = make_fields(p.grid, 2);
  fill_random_velocity(x, p.cut, 0.1, 7);
  fill_random_velocity(res, p.cut, 0.1, 8);
  RealArray2D zu("zu", r.cells_z(), r.cells_x() + 1), zw("zw", r.cells_z() + 1, r.cells_x());
  RealArray2D lu("lu", r.cells_z(), r.cells_x() + 1), lw("lw", r.cells_z() + 1, r.cells_x());
  RealArray2D ou("ou", r.cells_z(), r.cells_x() + 1), ow("ow", r.cells_z() + 1, r.cells_x());
  for (int from_u = 0; from_u < 2; ++from_u) {
    if (from_u) {
      vs.apply(x.velocity_x, zw, lu, lw);
      vs.subtract_coupling(x.velocity_x, res.velocity_z, ow, true);
    } else {
      vs.apply(zu, x.velocity_z, lu, lw);
      vs.subtract_coupling(x.velocity_z, res.velocity_x, ou, false);
    }
    auto out = Kokkos::create_mirror_view_and_copy(HostSpace(), from_u ? ow : ou);
    auto a = Kokkos::create_mirror_view_and_copy(HostSpace(), from_u ? lw : lu);
    auto rr =
        Kokkos::create_mirror_view_and_copy(HostSpace(), from_u ? res.velocity_z : res.velocity_x);
    double worst = 0, scale = 0;
    const int je = from_u ? r.je + 1 : r.je, ie = from_u ? r.ie : r.ie + 1;
    for (int j = r.js; j <= je; ++j)
      for (int i = r.is; i <= ie; ++i) {
        worst = std::max(worst, std::fabs(out(j, i) - (rr(j, i) - a(j, i))));
        scale = std::max(scale, std::fabs(a(j, i)));
      }
    std::printf("coupling from %s: max |difference| %.3g of max |A x| %.3g\n", from_u ? "u" : "w",
                worst, scale);
    EXPECT_GT(scale, 1.0);  // the coupling is not trivially zero
    EXPECT_LE(worst, 1e-14 * scale);
  }
}

namespace {

// A viscous solver with the coupled multigrid for the bed's contrast.
struct CoupledSolver {
  RealArray2D eta, rho;
  ViscousSolver vs;
  explicit CoupledSolver(const Problem& p) : vs(p.grid, p.cut, p.drum, 2, 0.5) {
    properties(p, 1e5, 1e-3, eta, rho);
    vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
    vs.set_coefficients(eta, rho, 1e-3);
  }
};

// ||a − b|| / ||a|| over both velocity components.
double relative_difference(const Fields& a, const Fields& b) {
  double d = 0, n = 0;
  for (int c = 0; c < 2; ++c) {
    auto ha = Kokkos::create_mirror_view_and_copy(HostSpace(), c ? a.velocity_z : a.velocity_x);
    auto hb = Kokkos::create_mirror_view_and_copy(HostSpace(), c ? b.velocity_z : b.velocity_x);
    for (size_t j = 0; j < ha.extent(0); ++j)
      for (size_t i = 0; i < ha.extent(1); ++i)
        d += (ha(j, i) - hb(j, i)) * (ha(j, i) - hb(j, i)), n += ha(j, i) * ha(j, i);
  }
  return std::sqrt(d / n);
}

// M r and M s of the coupled multigrid's cycle M for random r and s (seeds
// 31 and 41), and the products that show M symmetric positive definite.
struct CycleProducts {
  double mrs, rms, mrr, scale;  // ⟨Mr, s⟩, ⟨r, Ms⟩, ⟨Mr, r⟩; scale of the first two
};
CycleProducts cycle_products(const Problem& p, ViscousMultigrid& mg, Fields& r, Fields& mr) {
  Fields s = make_fields(p.grid, 2), ms = make_fields(p.grid, 2);
  fill_random_velocity(r, p.cut, 1.0, 31);
  fill_random_velocity(s, p.cut, 1.0, 41);
  mg.vcycle(r.velocity_x, r.velocity_z, mr.velocity_x, mr.velocity_z);
  mg.vcycle(s.velocity_x, s.velocity_z, ms.velocity_x, ms.velocity_z);
  const auto mrs = component_dot(mr.velocity_x, mr.velocity_z, s.velocity_x, s.velocity_z);
  const auto rms = component_dot(r.velocity_x, r.velocity_z, ms.velocity_x, ms.velocity_z);
  const auto mrr = component_dot(mr.velocity_x, mr.velocity_z, r.velocity_x, r.velocity_z);
  return {mrs.first, rms.first, mrr.first, std::max(mrs.second, rms.second)};
}
void expect_symmetric_positive_definite(const std::string& what, const CycleProducts& c) {
  std::printf("%s: <Mr,s> = %.15g, <r,Ms> = %.15g, <Mr,r> = %.6g\n", what.c_str(), c.mrs, c.rms,
              c.mrr);
  EXPECT_NEAR(c.mrs, c.rms, 1e-12 * c.scale) << what;
  EXPECT_GT(c.mrr, 0) << what;
}

}  // namespace

// The coupled viscous multigrid (kernels/viscous_multigrid.hpp): its fine
// level is the viscous operator, its V-cycle a symmetric positive definite
// preconditioner, and it needs fewer CG iterations than the block
// preconditioners at the 1e5 : 1e-3 contrast, about as many on a grid twice
// as fine.

// The fine level's explicit stencils give what the viscous operator gives,
// on a tilted drum (cut cells everywhere along the wall) with linking.
TEST(ViscousCoupledMultigrid, FineStencilsAreTheViscousOperator) {
  const Problem p = problem({"numerics.cells_across=64", "drum.orientation_deg=17"});
  CoupledSolver c(p);
  ViscousSolver& vs = c.vs;
  ASSERT_NE(vs.coupled_multigrid(), nullptr);
  EXPECT_GE(vs.coupled_multigrid()->levels(), 2);
  Fields x = make_fields(p.grid, 2), a = make_fields(p.grid, 2), b = make_fields(p.grid, 2);
  fill_random_velocity(x, p.cut, 0.1, 3);
  vs.apply(x.velocity_x, x.velocity_z, a.velocity_x, a.velocity_z);
  vs.coupled_multigrid()->apply(x.velocity_x, x.velocity_z, b.velocity_x, b.velocity_z);
  double worst = 0, scale = 0;
  for (int c = 0; c < 2; ++c) {
    auto ha = Kokkos::create_mirror_view_and_copy(HostSpace(), c ? a.velocity_z : a.velocity_x);
    auto hb = Kokkos::create_mirror_view_and_copy(HostSpace(), c ? b.velocity_z : b.velocity_x);
    for (size_t j = 0; j < ha.extent(0); ++j)
      for (size_t i = 0; i < ha.extent(1); ++i) {
        worst = std::max(worst, double(std::fabs(ha(j, i) - hb(j, i))));
        scale = std::max(scale, double(std::fabs(ha(j, i))));
      }
  }
  std::printf("fine stencils against the operator: max |difference| %.3g of max |A x| %.3g\n",
              worst, scale);
  EXPECT_GT(scale, 1.0);
  EXPECT_LE(worst, 1e-13 * scale);
}

// ⟨M r, s⟩ = ⟨r, M s⟩ and ⟨M r, r⟩ > 0 for the V-cycle M (three levels).
TEST(ViscousCoupledMultigrid, VCycleIsSymmetricPositiveDefinite) {
  const Problem p = problem({"numerics.cells_across=128", "drum.orientation_deg=17"});
  CoupledSolver c(p);
  ViscousMultigrid& mg = *c.vs.coupled_multigrid();
  EXPECT_GE(mg.levels(), 3);
  Fields r = make_fields(p.grid, 2), mr = make_fields(p.grid, 2);
  expect_symmetric_positive_definite("V-cycle", cycle_products(p, mg, r, mr));
}

// The W-cycle at the finest level (numerics.viscous_cycle = "W") is a
// symmetric positive definite preconditioner too, and not the V-cycle: its
// second coarse visit changes the result by far more than round-off.
TEST(ViscousCoupledMultigrid, WCycleIsSymmetricPositiveDefiniteAndNotTheVCycle) {
  const Problem p = problem({"numerics.cells_across=128", "drum.orientation_deg=17"});
  CoupledSolver c(p);
  ViscousMultigrid& mg = *c.vs.coupled_multigrid();
  ASSERT_GE(mg.levels(), 3);
  Fields r = make_fields(p.grid, 2), vr = make_fields(p.grid, 2), wr = make_fields(p.grid, 2);
  cycle_products(p, mg, r, vr);
  c.vs.set_w_cycle(true);
  EXPECT_TRUE(mg.w_cycle());
  expect_symmetric_positive_definite("W-cycle", cycle_products(p, mg, r, wr));
  const double dv = relative_difference(wr, vr);
  std::printf("W-cycle against the V-cycle: %.3g\n", dv);
  EXPECT_GT(dv, 1e-8);
  c.vs.set_w_cycle(false);
  EXPECT_FALSE(mg.w_cycle());
}

// At the bed's contrast (η 1e5 in the grains, 1e-3 in the air, Δt = 1e-3)
// the coupled V-cycle takes fewer CG iterations than block Gauss–Seidel
// (three V-cycles an iteration), and about as many at 256 cells across as at
// 128 (block Gauss–Seidel grows with the grid). Measured (to 1e-10):
// coupled 14 and 16, block Gauss–Seidel 26 and 36, block Jacobi 42 and 51.
TEST(ViscousCoupledMultigrid, FewerCgIterationsThanTheBlockPreconditioners) {
  int coupled[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    const int n = k ? 256 : 128;
    const Problem p = problem({"numerics.cells_across=" + std::to_string(n)});
    RealArray2D eta, rho;
    properties(p, 1e5, 1e-3, eta, rho);
    int its[3] = {0, 0, 0};
    for (int pc = 0; pc < 3; ++pc) {
      ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
      vs.set_preconditioner(pc == 0   ? ViscousPreconditioner::CoupledMultigrid
                            : pc == 1 ? ViscousPreconditioner::BlockGaussSeidel
                                      : ViscousPreconditioner::BlockJacobi);
      vs.set_coefficients(eta, rho, 1e-3);
      Fields f = make_fields(p.grid, 2);
      fill_random_velocity(f, p.cut, 0.1, 5);
      const PcgResult res = vs.solve(f.velocity_x, f.velocity_z, 1e-10, 300);
      EXPECT_TRUE(res.converged) << n << " " << pc;
      its[pc] = res.iterations;
    }
    std::printf(
        "viscous CG, %d cells across: coupled multigrid %d, block Gauss-Seidel %d, block "
        "Jacobi %d iterations\n",
        n, its[0], its[1], its[2]);
    EXPECT_LE(its[0], 0.6 * its[1]) << n;
    coupled[k] = its[0];
  }
  EXPECT_LE(coupled[1], 1.3 * coupled[0]);
}

// The fused coarse cycle (numerics.coarse_cycle, a device's default): the
// levels of ≤ 4 096 cells and the coarsest in one team kernel give bitwise
// the coupled V-cycle run level by level with the same coarsest solve (the
// dense inverse), in one loop instead of 19 per level and the solve.
TEST(ViscousCoupledMultigrid, FusedCoarseLevelsGiveTheSameVCycleInOneLaunch) {
  const Problem p = problem({"numerics.cells_across=128", "drum.orientation_deg=17"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  Fields r = make_fields(p.grid, 2);
  fill_random_velocity(r, p.cut, 1.0, 61);
  auto run = [&](CoarseLevels coarse, long& loops, int& fused_from, int& levels) {
    ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5, Precision::Double, coarse);
    vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
    vs.set_coefficients(eta, rho, 1e-3);
    ViscousMultigrid& mg = *vs.coupled_multigrid();
    fused_from = mg.fused_from(), levels = mg.levels();
    Fields x = make_fields(p.grid, 2);
    Kokkos::fence();
    const long before = profile().loops;
    mg.vcycle(r.velocity_x, r.velocity_z, x.velocity_x, x.velocity_z);
    Kokkos::fence();
    loops = profile().loops - before;
    return std::make_pair(Kokkos::create_mirror_view_and_copy(HostSpace(), x.velocity_x),
                          Kokkos::create_mirror_view_and_copy(HostSpace(), x.velocity_z));
  };
  long per_level_loops = 0, fused_loops = 0, ldlt_loops = 0;
  int from_p = 0, from_f = 0, from_l = 0, levels = 0;
  const auto per_level = run({256, CoarseCycle::PerLevel, true}, per_level_loops, from_p, levels);
  const auto fused = run({256, CoarseCycle::Fused, false}, fused_loops, from_f, levels);
  const auto ldlt = run({256, CoarseCycle::PerLevel, false}, ldlt_loops, from_l, levels);
  // Five levels; the second, of more than 4 096 cells, is the last that runs
  // level by level.
  EXPECT_EQ(levels, 5);
  EXPECT_EQ(from_f, 2);
  EXPECT_EQ(from_p, levels);
  double worst = 0, ldlt_diff = 0, scale = 0;
  for (int k = 0; k < 2; ++k) {
    const auto& a = k ? per_level.second : per_level.first;
    const auto& b = k ? fused.second : fused.first;
    const auto& c = k ? ldlt.second : ldlt.first;
    for (size_t j = 0; j < a.extent(0); ++j)
      for (size_t i = 0; i < a.extent(1); ++i) {
        worst = std::max(worst, double(std::fabs(a(j, i) - b(j, i))));
        ldlt_diff = std::max(ldlt_diff, double(std::fabs(a(j, i) - c(j, i))));
        scale = std::max(scale, double(std::fabs(a(j, i))));
      }
  }
  std::printf("coupled fused coarse cycle: %ld loops a V-cycle against %ld level by level (%ld "
              "with the LDLT solve on the host); largest difference %.3g, against the LDLT solve "
              "%.3g of %.3g\n",
              fused_loops, per_level_loops, ldlt_loops, worst, ldlt_diff, scale);
  EXPECT_GT(scale, 0);
  EXPECT_EQ(worst, 0);  // bitwise
  EXPECT_LT(ldlt_diff, 1e-6 * scale);
  // Level by level: 19 loops on each of the four finer levels (the first
  // sweep, 7 colour classes, residual, restriction, prolongation, 8 colour
  // classes) and the coarsest solve; fused: the two finest levels' 19 and one.
  EXPECT_EQ(per_level_loops, 4 * 19 + 1);
  EXPECT_EQ(fused_loops, 2 * 19 + 1);
  EXPECT_EQ(ldlt_loops, 4 * 19);
}

// A grid small enough for one level: the V-cycle is the direct solve of the
// coupled operator (its residual at round-off), and it writes 0 at every
// point that is not an unknown whatever the output array held.
TEST(ViscousCoupledMultigrid, SingleLevelIsTheDirectSolve) {
  const Problem p = problem({"numerics.cells_across=20", "drum.orientation_deg=17"});
  CoupledSolver c(p);
  ViscousMultigrid& mg = *c.vs.coupled_multigrid();
  ASSERT_EQ(mg.levels(), 1);
  Fields r = make_fields(p.grid, 2), x = make_fields(p.grid, 2), ax = make_fields(p.grid, 2);
  fill_random_velocity(r, p.cut, 1.0, 51);
  Kokkos::deep_copy(x.velocity_x, 7.0);
  Kokkos::deep_copy(x.velocity_z, 7.0);
  mg.vcycle(r.velocity_x, r.velocity_z, x.velocity_x, x.velocity_z);
  c.vs.apply(x.velocity_x, x.velocity_z, ax.velocity_x, ax.velocity_z);
  const ViscousLevel& f = mg.level(0);
  double worst = 0, scale = 0;
  int stale = 0;
  for (int k = 0; k < 2; ++k) {
    auto hr = Kokkos::create_mirror_view_and_copy(HostSpace(), k ? r.velocity_z : r.velocity_x);
    auto hx = Kokkos::create_mirror_view_and_copy(HostSpace(), k ? x.velocity_z : x.velocity_x);
    auto ha = Kokkos::create_mirror_view_and_copy(HostSpace(), k ? ax.velocity_z : ax.velocity_x);
    auto open = Kokkos::create_mirror_view_and_copy(HostSpace(), k ? f.open_w : f.open_u);
    for (size_t j = 0; j < hx.extent(0); ++j)
      for (size_t i = 0; i < hx.extent(1); ++i) {
        if (!(open(j, i) > 0)) {
          stale += hx(j, i) != 0;
          continue;
        }
        worst = std::max(worst, double(std::fabs(ha(j, i) - hr(j, i))));
        scale = std::max(scale, double(std::fabs(hr(j, i))));
      }
  }
  std::printf("one level: max |A x - r| %.3g of max |r| %.3g, %d nonzero non-unknowns\n", worst,
              scale, stale);
  EXPECT_LE(worst, 1e-9 * scale);
  EXPECT_EQ(stale, 0);
}

namespace {

// A block of bed under the free surface cut free from the rest by a weak
// layer two cells thick (η = 1e-2 against the bed's 1e5): it can slide and
// turn at little cost, which gives M A a few isolated eigenvalues of about
// 1e-3 below its bulk ([0.1, 1]; the drum's sliding blocks at the avalanche
// onset).
void cut_free_block(const Problem& p, const RealArray2D& eta) {
  const IndexRange r = p.grid.range;
  const Grid g = p.grid;
  const double x0 = g.x_face(r.is), x1 = g.x_face(r.ie + 1);
  const double xl = x0 + 0.35 * (x1 - x0), xr = x0 + 0.65 * (x1 - x0);
  const double top = p.surface_height, bottom = top - 0.15 * (x1 - x0), w = 2 * g.dx;
  par_for_2d(
      "cut_free_block", r.js, r.je, r.is, r.ie, KOKKOS_LAMBDA(int j, int i) {
        const double x = g.x_centre(i), z = g.z_centre(j);
        const bool around = x > xl - w && x < xr + w && z > bottom - w && z < top;
        const bool inside = x > xl && x < xr && z > bottom;
        if (around && !inside && eta(j, i) > 1) eta(j, i) = 1e-2;
      });
}


}  // namespace

// Deflation (Pcg::set_deflation): a sequence of solves with the same
// operator and new right-hand sides, as the time steps make. From the second
// solve on the Ritz vectors harvested from the ones before take the block's
// modes out of the CG, which then needs far fewer iterations for the same
// solution; the kept Ritz values lie between the floor and the threshold.
// With a threshold below every Ritz value nothing is kept and the iterates
// are bitwise those of the plain CG.
TEST(ViscousDeflation, RecycledRitzVectorsCutTheIterationsOfLaterSolves) {
  const Problem p = problem({"numerics.cells_across=128"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  cut_free_block(p, eta);
  ViscousSolver plain(p.grid, p.cut, p.drum, 2, 0.5), deflated(p.grid, p.cut, p.drum, 2, 0.5),
      empty(p.grid, p.cut, p.drum, 2, 0.5), one_by_one(p.grid, p.cut, p.drum, 2, 0.5);
  deflated.set_deflation(8, 24, 0.05);
  empty.set_deflation(8, 24, 1e-300);
  // W applied vector by vector through the CG's operator (the path of the
  // block preconditioners) instead of the multigrid's stencils at once.
  one_by_one.set_deflation(8, 24, 0.05);
  one_by_one.krylov().set_deflation_apply(
      [](const CellMajorArray&, const CellMajorArray&, int, const CellMajorArray&,
         const CellMajorArray&) { return false; });
  for (ViscousSolver* s : {&plain, &deflated, &empty, &one_by_one}) {
    s->set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
    s->set_coefficients(eta, rho, 1e-3);
  }
  int its_plain[4], its_deflated[4];
  for (int k = 0; k < 4; ++k) {
    Fields a = make_fields(p.grid, 2), b = make_fields(p.grid, 2), c = make_fields(p.grid, 2),
           d = make_fields(p.grid, 2);
    for (Fields* f : {&a, &b, &c, &d}) fill_random_velocity(*f, p.cut, 0.1, 11 + k);
    const PcgResult rp = plain.solve(a.velocity_x, a.velocity_z, 1e-10, 400);
    const PcgResult rd = deflated.solve(b.velocity_x, b.velocity_z, 1e-10, 400);
    const PcgResult re = empty.solve(c.velocity_x, c.velocity_z, 1e-10, 400);
    const PcgResult r1 = one_by_one.solve(d.velocity_x, d.velocity_z, 1e-10, 400);
    ASSERT_TRUE(rp.converged && rd.converged && re.converged && r1.converged) << k;
    // The two ways of applying W differ by round-off only.
    EXPECT_LE(std::abs(r1.iterations - rd.iterations), 1) << k;
    EXPECT_LT(relative_difference(a, d), 1e-6) << k;
    its_plain[k] = rp.iterations, its_deflated[k] = rd.iterations;
    // The same solution to the tolerance's order (both residuals ≤ 1e-10).
    EXPECT_LT(relative_difference(a, b), 1e-6) << k;
    // Nothing kept: bitwise the plain CG.
    EXPECT_EQ(re.iterations, rp.iterations) << k;
    EXPECT_EQ(relative_difference(a, c), 0) << k;
    EXPECT_GT(deflated.krylov().deflation_vectors(), 0) << k;  // the block's modes were found
  }
  // The space handed over (what a checkpoint stores, deflation_space →
  // set_deflation_space) makes a fresh solver solve the next system bitwise
  // as the one that built it: the deflated start, μ and the projection.
  ViscousSolver fresh(p.grid, p.cut, p.drum, 2, 0.5);
  fresh.set_deflation(8, 24, 0.05);
  fresh.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  fresh.set_coefficients(eta, rho, 1e-3);
  const Pcg& built = deflated.krylov();
  fresh.krylov().set_deflation_space(built.deflation_space(0), built.deflation_space(1),
                                     built.deflation_ritz_values());
  EXPECT_EQ(fresh.krylov().deflation_vectors(), built.deflation_vectors());
  Fields e = make_fields(p.grid, 2), g = make_fields(p.grid, 2);
  for (Fields* f : {&e, &g}) fill_random_velocity(*f, p.cut, 0.1, 99);
  const PcgResult rb = deflated.solve(e.velocity_x, e.velocity_z, 1e-10, 400);
  const PcgResult rf = fresh.solve(g.velocity_x, g.velocity_z, 1e-10, 400);
  EXPECT_EQ(rf.iterations, rb.iterations);
  EXPECT_EQ(relative_difference(e, g), 0);
  // A space of another shape is refused.
  EXPECT_THROW(fresh.krylov().set_deflation_space(built.deflation_space(1), built.deflation_space(0),
                                                  built.deflation_ritz_values()),
               std::invalid_argument);
  std::printf("viscous CG with a cut-free block, 128 cells: plain %d %d %d %d, deflated %d %d %d %d\n",
              its_plain[0], its_plain[1], its_plain[2], its_plain[3], its_deflated[0],
              its_deflated[1], its_deflated[2], its_deflated[3]);
  EXPECT_EQ(its_deflated[0], its_plain[0]);  // nothing to deflate yet: the same CG
  for (int k = 2; k < 4; ++k) EXPECT_LE(its_deflated[k], 0.7 * its_plain[k]) << k;
}

namespace {

// η of a bed at the cap under an inclined interface z = z₀ + (x − x₀)/2
// (26.6°, across the grid's lines): 1e5 below, a soft layer of grains
// three cells deep (1 Pa s) above it, then air (1e-3), as at the avalanche
// onset.
void inclined_bed(const Problem& p, const RealArray2D& eta) {
  const IndexRange r = p.grid.range;
  const Grid g = p.grid;
  const double xm = 0.5 * (g.x_face(r.is) + g.x_face(r.ie + 1)), zm = p.surface_height;
  const double h = g.dx;
  par_for_2d(
      "inclined_bed", 0, r.cells_z() - 1, 0, r.cells_x() - 1, KOKKOS_LAMBDA(int j, int i) {
        const double d = g.z_centre(j) - (zm - 0.1 * (g.x_face(r.ie + 1) - xm) +
                                          0.5 * (g.x_centre(i) - xm));
        eta(j, i) = d < 0 ? Real(1e5) : d < 3 * h ? Real(1) : Real(1e-3);
      });
}

// The viscous CG's iterations to 1e-10 for the inclined bed, with the
// interface solve at that contrast (0: none), and the band's size.
std::pair<int, int> inclined_bed_iterations(int cells, double contrast, bool w_cycle = false) {
  const Problem p = problem({"numerics.cells_across=" + std::to_string(cells)});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  inclined_bed(p, eta);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  vs.set_interface_solve(contrast, 1e-3);
  vs.set_w_cycle(w_cycle);
  vs.set_coefficients(eta, rho, 1e-3);
  Fields f = make_fields(p.grid, 2);
  fill_random_velocity(f, p.cut, 0.1, 7);
  const PcgResult res = vs.solve(f.velocity_x, f.velocity_z, 1e-10, 400);
  EXPECT_TRUE(res.converged) << cells << " " << contrast;
  return {res.iterations, vs.coupled_multigrid()->interface_points()};
}

}  // namespace


// The interface solve (kernels/viscous_interface.hpp) keeps the V-cycle a
// symmetric positive definite preconditioner, and leaves the right-hand side
// it works on as it was (bitwise).
TEST(ViscousInterfaceSolve, KeepsTheVCycleSymmetricPositiveDefiniteAndTheRightHandSide) {
  if (!kHostKernels) GTEST_SKIP() << "the interface solve runs on host backends only";
  const Problem p = problem({"numerics.cells_across=128", "drum.orientation_deg=17"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  inclined_bed(p, eta);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  vs.set_interface_solve(100, 1e-3);
  vs.set_coefficients(eta, rho, 1e-3);
  ViscousMultigrid& mg = *vs.coupled_multigrid();
  EXPECT_GT(mg.interface_points(), 100);
  Fields r = make_fields(p.grid, 2), mr = make_fields(p.grid, 2), r0 = make_fields(p.grid, 2);
  const CycleProducts m = cycle_products(p, mg, r, mr);
  fill_random_velocity(r0, p.cut, 1.0, 31);
  EXPECT_EQ(relative_difference(r, r0), 0);
  expect_symmetric_positive_definite(
      "with the interface solve (" + std::to_string(mg.interface_points()) + " points)", m);
}

namespace {

// The comparison of the test below (a function: on a device, where the test
// is skipped, its loops would be unreachable code in the test's body).
void compare_inclined_bed() {
  int plain[2], with[2], points[2];
  for (int k = 0; k < 2; ++k) {
    const int n = k ? 256 : 128;
    plain[k] = inclined_bed_iterations(n, 0).first;
    std::tie(with[k], points[k]) = inclined_bed_iterations(n, 100);
  }
  std::printf(
      "viscous CG under an inclined bed, 128 / 256 cells: plain %d / %d, with the interface "
      "solve %d / %d (band %d / %d points)\n",
      plain[0], plain[1], with[0], with[1], points[0], points[1]);
  for (int k = 0; k < 2; ++k) EXPECT_LE(with[k], 0.25 * plain[k]) << k;
  EXPECT_LE(with[1], 1.4 * with[0]);
}

}  // namespace

// Under an inclined interface between a bed at the cap and soft grains and
// air, the plain coupled V-cycle needs over a hundred CG iterations; with the
// interface solve a fifth of that on both grids. Measured (to 1e-10): plain
// 109 and 119, with the solve 17 and 21 (bands of 1 052 and 2 125 points), at
// 128 and 256 cells across.
TEST(ViscousInterfaceSolve, CutsTheIterationsUnderAnInclinedInterfaceOnEveryGrid) {
  if (!kHostKernels) GTEST_SKIP() << "the interface solve runs on host backends only";
  compare_inclined_bed();
}

namespace {

// η of a flowing layer `depth` deep on the inclined bed at the cap, falling
// from `bottom` at its base to `top` at its surface (log-linearly, as η of
// μ(I) falls with the shear rate), air above.
void graded_bed(const Problem& p, const RealArray2D& eta, double depth, double top,
                double bottom) {
  const IndexRange r = p.grid.range;
  const Grid g = p.grid;
  const double xm = 0.5 * (g.x_face(r.is) + g.x_face(r.ie + 1)), zm = p.surface_height;
  par_for_2d(
      "graded_bed", 0, r.cells_z() - 1, 0, r.cells_x() - 1, KOKKOS_LAMBDA(int j, int i) {
        const double d = g.z_centre(j) - (zm - 0.1 * (g.x_face(r.ie + 1) - xm) +
                                          0.5 * (g.x_centre(i) - xm));
        const double a = d / depth;
        eta(j, i) = d < 0 ? Real(1e5) : a < 1 ? Real(bottom * std::pow(top / bottom, a)) : Real(1e-3);
      });
}
// The viscous CG's iterations to 1e-10 under that layer, 5 % of the drum's
// width deep, with the interface solve and V- or W-cycles.
int graded_iterations(int cells, bool w) {
  const Problem p = problem({"numerics.cells_across=" + std::to_string(cells)});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  graded_bed(p, eta, 0.05 * cells * p.grid.dx, 1, 1e3);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  vs.set_interface_solve(100, 1e-3);
  vs.set_w_cycle(w);
  vs.set_coefficients(eta, rho, 1e-3);
  Fields f = make_fields(p.grid, 2);
  fill_random_velocity(f, p.cut, 0.1, 7);
  const PcgResult res = vs.solve(f.velocity_x, f.velocity_z, 1e-10, 400);
  EXPECT_TRUE(res.converged) << cells << " " << w;
  return res.iterations;
}

}  // namespace

// Under a flowing layer whose η falls smoothly (three decades over 5 % of
// the drum), the W-cycle at the finest level takes fewer CG iterations than
// the V-cycle. Measured (to 1e-10, with the interface solve): V 15 and 18,
// W 14 and 16 at 128 and 256 cells across (V 20, W 17 at 512). On the drum's
// own states the gain is larger (docs/performance.md, "The W-cycle").
TEST(ViscousCoupledMultigrid, WCycleTakesFewerIterationsUnderAGradedLayer) {
  if (!kHostKernels) GTEST_SKIP() << "the interface solve runs on host backends only";
  const int v = graded_iterations(256, false), w = graded_iterations(256, true);
  std::printf("viscous CG under a graded layer, 256 cells: V-cycle %d, W-cycle %d iterations\n", v, w);
  EXPECT_LT(w, v);
}
