#include "mg_pcg.hpp"

#include "parallel.hpp"

namespace drumseg {

namespace {
KrylovLayout level_layout(const MGLevel& lv) {
  KrylovLayout l;
  l.components = 1;
  l.jb = 1, l.ib = 1, l.je0 = lv.nz, l.ie0 = lv.nx;
  return l;
}
}  // namespace

MgPcg::MgPcg(Multigrid& mg)
    : mg_(mg),
      active_(mg_array(mg.fine(), "pcg_active")),
      sums_("pcg_mean_sums", 2),
      pcg_(level_layout(mg.fine()), KrylovVector{mg_array(mg.fine(), "pcg_like"), RealArray2D()},
           "mg_pcg") {
  pcg_.set_spans(mg.fine().spans);  // (the view, widened by each update of the levels)
}

void MgPcg::count_active() {
  const MGLevel& lv = mg_.fine();
  const auto d = lv.diag, cx = lv.cx, cz = lv.cz, act = active_;
  par_sum_2d_to(
      "pcg_active", 1, lv.nz, 1, lv.nx,
      KOKKOS_LAMBDA(int j, int i, double& acc) {
        act(j, i) = (d(j, i) + cx(j, i) + cx(j, i + 1) + cz(j, i) + cz(j + 1, i)) > 0 ? 1 : 0;
        acc += act(j, i);
      },
      sums_, 0);
}

void MgPcg::remove_mean(const RealArray2D& a) const {
  const MGLevel& lv = mg_.fine();
  const auto act = active_;
  const auto sums = sums_;
  par_sum_spans_to(
      "pcg_sum", lv.spans,
      KOKKOS_LAMBDA(int j, int i, double& acc) { acc += act(j, i) * a(j, i); }, sums_, 1);
  par_for_spans(
      "pcg_remove_mean", lv.spans, KOKKOS_LAMBDA(int j, int i) {
        const Real mean = sums(0) > 0 ? Real(sums(1) / sums(0)) : Real(0);
        a(j, i) -= act(j, i) * mean;
      });
}

PcgResult MgPcg::solve(const RealArray2D& b, const RealArray2D& x, double rel_tol,
                       int max_iterations, bool singular) {
  count_active();
  if (singular) remove_mean(b);
  auto apply = [&](const KrylovVector& v, const KrylovVector& av, int slot) {
    if (slot < 0)
      mg_.apply(v.c0, av.c0);
    else
      mg_.apply_dot(v.c0, av.c0, pcg_.scalars(), slot);
  };
  auto precondition = [&](const KrylovVector& r, const KrylovVector& z) {
    mg_.vcycle(r.c0, z.c0);
    if (singular) remove_mean(z.c0);
  };
  const PcgResult res = pcg_.solve(apply, precondition, KrylovVector{b, RealArray2D()},
                                   KrylovVector{x, RealArray2D()}, rel_tol, max_iterations);
  if (singular) remove_mean(x);
  return res;
}

}  // namespace drumseg
