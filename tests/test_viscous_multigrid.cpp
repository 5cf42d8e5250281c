// The coupled viscous multigrid (kernels/viscous_multigrid.hpp): its fine
// level is the viscous operator, its V-cycle a symmetric positive definite
// preconditioner, and it needs fewer CG iterations than the block
// preconditioners at the 1e5 : 1e-3 viscosity contrast, about as many on a
// grid twice as fine.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "config.hpp"
#include "materials.hpp"
#include "parallel.hpp"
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
std::pair<double, double> dot(const RealArray2D& au, const RealArray2D& aw, const RealArray2D& bu,
                              const RealArray2D& bw) {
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

// The fine level's explicit stencils give what the viscous operator gives,
// on a tilted drum (cut cells everywhere along the wall) with linking.
TEST(ViscousMultigrid, FineStencilsAreTheViscousOperator) {
  const Problem p = problem({"numerics.cells_across=64", "drum.orientation_deg=17"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  vs.set_coefficients(eta, rho, 1e-3);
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
TEST(ViscousMultigrid, VCycleIsSymmetricPositiveDefinite) {
  const Problem p = problem({"numerics.cells_across=128", "drum.orientation_deg=17"});
  RealArray2D eta, rho;
  properties(p, 1e5, 1e-3, eta, rho);
  ViscousSolver vs(p.grid, p.cut, p.drum, 2, 0.5);
  vs.set_preconditioner(ViscousPreconditioner::CoupledMultigrid);
  vs.set_coefficients(eta, rho, 1e-3);
  ViscousMultigrid& mg = *vs.coupled_multigrid();
  EXPECT_GE(mg.levels(), 3);
  Fields r = make_fields(p.grid, 2), s = make_fields(p.grid, 2), mr = make_fields(p.grid, 2),
         ms = make_fields(p.grid, 2);
  fill_random_velocity(r, p.cut, 1.0, 31);
  fill_random_velocity(s, p.cut, 1.0, 41);
  mg.vcycle(r.velocity_x, r.velocity_z, mr.velocity_x, mr.velocity_z);
  mg.vcycle(s.velocity_x, s.velocity_z, ms.velocity_x, ms.velocity_z);
  const auto mrs = dot(mr.velocity_x, mr.velocity_z, s.velocity_x, s.velocity_z);
  const auto rms = dot(r.velocity_x, r.velocity_z, ms.velocity_x, ms.velocity_z);
  const auto mrr = dot(mr.velocity_x, mr.velocity_z, r.velocity_x, r.velocity_z);
  std::printf("V-cycle: <Mr,s> = %.15g, <r,Ms> = %.15g, <Mr,r> = %.6g\n", mrs.first, rms.first,
              mrr.first);
  EXPECT_NEAR(mrs.first, rms.first, 1e-12 * std::max(mrs.second, rms.second));
  EXPECT_GT(mrr.first, 0);
}

// At the bed's contrast (η 1e5 in the grains, 1e-3 in the air, Δt = 1e-3)
// the coupled V-cycle takes fewer CG iterations than block Gauss–Seidel
// (three V-cycles an iteration), and about as many at 256 cells across as at
// 128 (block Gauss–Seidel grows with the grid). Measured (to 1e-10):
// coupled 14 and 16, block Gauss–Seidel 26 and 36, block Jacobi 42 and 51.
TEST(ViscousMultigrid, FewerCgIterationsThanTheBlockPreconditioners) {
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
    std::printf("viscous CG, %d cells across: coupled multigrid %d, block Gauss-Seidel %d, block "
                "Jacobi %d iterations\n",
                n, its[0], its[1], its[2]);
    EXPECT_LE(its[0], 0.6 * its[1]) << n;
    coupled[k] = its[0];
  }
  EXPECT_LE(coupled[1], 1.3 * coupled[0]);
}
