#include "viscous_multigrid.hpp"
#include "viscous_interface.hpp"
#include "viscous_stencil.hpp"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace drumseg {

namespace {

// Largest ghost ratio: an inside point closer than h/100 to the wall is held
// as if it were h/100 away.
constexpr Real kMaxGhostRatio = 99;

// Weights (a_lo, a_hi) of a difference a_hi x_hi − a_lo x_lo between two
// points p_lo < p_hi on a grid line whose part inside the drum is [lo, hi].
// Both open: (1, 1). One closed: it acts as the ghost value −g x_open, with g
// from the wall position, so that the difference is the exact one-sided
// gradient to a no-slip wall.
// θ is the fluid fraction of the segment between the points (1/a of the open
// point when one is a ghost): the term's weight, which makes the diagonal
// W (1 + g) of Gibou et al. rather than W (1 + g)².
KOKKOS_INLINE_FUNCTION void difference_weights(bool open_lo, bool open_hi, double p_lo, double p_hi,
                                               double lo, double hi, Real& a_lo, Real& a_hi,
                                               Real& theta) {
  auto ratio = [](double a, double b) -> Real {
    if (!(b > 0)) return kMaxGhostRatio;
    const double g = a / b;
    return g < 0 ? Real(0) : (g > kMaxGhostRatio ? kMaxGhostRatio : Real(g));
  };
  a_lo = a_hi = 0;
  theta = 1;
  if (open_lo && open_hi) {
    a_lo = a_hi = 1;
  } else if (open_hi) {  // wall at the low end of the fluid interval
    a_hi = 1 + (hi > lo ? ratio(lo - p_lo, p_hi - lo) : kMaxGhostRatio);
    theta = 1 / a_hi;
  } else if (open_lo) {
    a_lo = 1 + (hi > lo ? ratio(p_hi - hi, hi - p_lo) : kMaxGhostRatio);
    theta = 1 / a_lo;
  }
}

RealArray2D like(const RealArray2D& a, const char* name) {
  return RealArray2D(std::string(name), a.extent(0), a.extent(1));
}

}  // namespace

void viscous_difference_weights(const Grid& g, const DrumShape& drum, const RealArray2D& open_u,
                                const RealArray2D& open_w, const RealArray3D& nxw,
                                const RealArray3D& nzw, const RealArray3D& uzw,
                                const RealArray3D& wxw) {
  const IndexRange r = g.range;
  const DrumShape d = drum;
  const auto ou = open_u, ow = open_w;
  // Over corners (j, i) = lower-left corner of cell (j, i); the cell terms of
  // that index are set where the cell is in the interior.
  par_for_2d(
      "viscous_geometry", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        double lo, hi;
        Real a_lo, a_hi, th, th2;
        if (j <= r.je && i <= r.ie) {  // cell (j, i): normal terms
          d.line_inside<1>(g.z_centre(j), lo, hi);
          difference_weights(ou(j, i) > 0, ou(j, i + 1) > 0, g.x_face(i), g.x_face(i + 1), lo, hi,
                             a_lo, a_hi, th);
          nxw(0, j, i) = a_lo;
          nxw(1, j, i) = a_hi;
          nxw(2, j, i) = th;
          d.line_inside<0>(g.x_centre(i), lo, hi);
          difference_weights(ow(j, i) > 0, ow(j + 1, i) > 0, g.z_face(j), g.z_face(j + 1), lo, hi,
                             a_lo, a_hi, th);
          nzw(0, j, i) = a_lo;
          nzw(1, j, i) = a_hi;
          nzw(2, j, i) = th;
        }
        // Corner (j, i): shear terms ∂u/∂z (u-points (j−1, i), (j, i)) and ∂w/∂x
        // (w-points (j, i−1), (j, i)); one weight, the smaller fluid fraction.
        d.line_inside<0>(g.x_face(i), lo, hi);
        difference_weights(ou(j - 1, i) > 0, ou(j, i) > 0, g.z_centre(j - 1), g.z_centre(j), lo, hi,
                           a_lo, a_hi, th);
        uzw(0, j, i) = a_lo;
        uzw(1, j, i) = a_hi;
        d.line_inside<1>(g.z_face(j), lo, hi);
        difference_weights(ow(j, i - 1) > 0, ow(j, i) > 0, g.x_centre(i - 1), g.x_centre(i), lo, hi,
                           a_lo, a_hi, th2);
        wxw(0, j, i) = a_lo;
        wxw(1, j, i) = a_hi;
        uzw(2, j, i) = wxw(2, j, i) = th < th2 ? th : th2;
      });
}

// The level kernels (a named namespace: CUDA's extended lambdas may not sit
// in functions of an unnamed one that templates use).
namespace vmg {

// Explicit stencils from the level's weights (the energy of the header,
// differentiated), each coupling stored once (viscous_multigrid.hpp).
void stencils(const ViscousLevel& L) {
  const IndexRange r = L.grid.range;
  const auto ou = L.open_u, ow = L.open_w, du = L.du, dw = L.dw;
  const auto nxw = L.nxw, nzw = L.nzw, uzw = L.uzw, wxw = L.wxw;
  const auto wc = L.wc, wk = L.wk;
  const auto su = L.su, sw = L.sw, sx = L.sx;
  par_for_2d(
      "vmg_stencils", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je) {  // u-row at face (j, i)
          if (!(ou(j, i) > 0)) {
            for (int k = 0; k < 3; ++k) su(k, j, i) = 0;
            for (int k = 0; k < 4; ++k) sx(k, j, i) = 0;
          } else {
            const Real wl = wc(j, i - 1) * nxw(2, j, i - 1), a0l = nxw(0, j, i - 1),
                       a1l = nxw(1, j, i - 1);
            const Real wr = wc(j, i) * nxw(2, j, i), a0r = nxw(0, j, i);
            const Real kb = wk(j, i) * uzw(2, j, i), b0b = uzw(0, j, i), b1b = uzw(1, j, i);
            const Real kt = wk(j + 1, i) * uzw(2, j + 1, i), b0t = uzw(0, j + 1, i);
            const Real c0b = wxw(0, j, i), c1b = wxw(1, j, i), c0t = wxw(0, j + 1, i),
                       c1t = wxw(1, j + 1, i);
            const Real diag =
                du(j, i) + a1l * a1l * wl + a0r * a0r * wr + kb * b1b * b1b + kt * b0t * b0t;
            su(0, j, i) = diag > 0 ? 1 / diag : Real(0);
            su(1, j, i) = -a1l * a0l * wl;  // u(j, i − 1)
            su(2, j, i) = -kb * b1b * b0b;  // u(j − 1, i)
            sx(0, j, i) = kb * b1b * c1b;   // w(j, i)
            sx(1, j, i) = -kb * b1b * c0b;  // w(j, i − 1)
            sx(2, j, i) = -kt * b0t * c1t;  // w(j + 1, i)
            sx(3, j, i) = kt * b0t * c0t;   // w(j + 1, i − 1)
          }
        }
        if (i <= r.ie) {  // w-row at face (j, i)
          if (!(ow(j, i) > 0)) {
            for (int k = 0; k < 3; ++k) sw(k, j, i) = 0;
          } else {
            const Real wb = wc(j - 1, i) * nzw(2, j - 1, i), a0b = nzw(0, j - 1, i),
                       a1b = nzw(1, j - 1, i);
            const Real wt = wc(j, i) * nzw(2, j, i), a0t = nzw(0, j, i);
            const Real kl = wk(j, i) * wxw(2, j, i), c0l = wxw(0, j, i), c1l = wxw(1, j, i);
            const Real kr = wk(j, i + 1) * wxw(2, j, i + 1), c0r = wxw(0, j, i + 1);
            const Real diag =
                dw(j, i) + a1b * a1b * wb + a0t * a0t * wt + kl * c1l * c1l + kr * c0r * c0r;
            sw(0, j, i) = diag > 0 ? 1 / diag : Real(0);
            sw(1, j, i) = -a1b * a0b * wb;  // w(j − 1, i)
            sw(2, j, i) = -kl * c1l * c0l;  // w(j, i − 1)
          }
        }
      });
}

// What the V-cycle reads and writes on one level (a part of ViscousLevel,
// small enough for the fused coarse cycle to carry several levels), as
// unmanaged views: the copies into each kernel count no references.
using Unmanaged2D = Kokkos::View<Real**, Layout, MemSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
using Unmanaged3D = Kokkos::View<Real***, Layout, MemSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
struct CycleArrays {
  IndexRange r;
  Unmanaged2D ou, ow, xu, xw, bu, bw, ru, rw;
  Unmanaged3D su, sw, sx;
  RowSpans span_u, span_w, span_uw;
};
inline CycleArrays cycle_arrays(const ViscousLevel& L) {
  return {L.grid.range, L.open_u, L.open_w, L.xu, L.xw, L.bu, L.bw, L.ru, L.rw,
          L.su,         L.sw,     L.sx,     L.span_u, L.span_w, L.span_uw};
}

// The cycle's work at one point, shared by the kernels of one level and the
// fused coarse cycle (FusedCycle), so both give the same values.

// Gauss–Seidel updates of u and of w at (j, i).
KOKKOS_INLINE_FUNCTION void smooth_u_at(const CycleArrays& L, int j, int i) {
  L.xu(j, i) = L.su(0, j, i) * (L.bu(j, i) - off_u(L.su, L.sx, L.xu, L.xw, j, i));
}
KOKKOS_INLINE_FUNCTION void smooth_w_at(const CycleArrays& L, int j, int i) {
  L.xw(j, i) = L.sw(0, j, i) * (L.bw(j, i) - off_w(L.sw, L.sx, L.xu, L.xw, j, i));
}

// From x = 0 the first colour class (u, colour 0) is x = b / diagonal (its
// neighbours, of the other colour or of w, are still 0): written with the
// zeros of everything else, ghost layers included, over (0 .. cz − 1) ×
// (0 .. cx − 1) of the w- and u-arrays' extents.
KOKKOS_INLINE_FUNCTION void first_sweep_at(const CycleArrays& L, int j, int i) {
  const IndexRange& r = L.r;
  if (j < int(L.xu.extent(0))) {
    const bool first = j >= r.js && j <= r.je && i >= r.is && i <= r.ie + 1 && ((i + j) & 1) == 0;
    L.xu(j, i) = first ? L.su(0, j, i) * L.bu(j, i) : Real(0);
  }
  if (i < int(L.xw.extent(1))) L.xw(j, i) = 0;
}

// (ru, rw) = (bu, bw) − A (xu, xw) at (j, i), 0 where closed.
KOKKOS_INLINE_FUNCTION void residual_at(const CycleArrays& L, int j, int i) {
  const auto &u = L.xu, &w = L.xw;
  const auto &su = L.su, &sw = L.sw, &sx = L.sx;
  if (j <= L.r.je)
    L.ru(j, i) = L.ou(j, i) > 0 ? L.bu(j, i) - u(j, i) / su(0, j, i) - off_u(su, sx, u, w, j, i)
                                : Real(0);
  if (i <= L.r.ie)
    L.rw(j, i) = L.ow(j, i) > 0 ? L.bw(j, i) - w(j, i) / sw(0, j, i) - off_w(sw, sx, u, w, j, i)
                                : Real(0);
}

// Index maps between a level (range rf) and the next coarser one (rc): the
// fine cell (or face) at the lower-left of coarse cell (or face) J, I.
KOKKOS_INLINE_FUNCTION int fine_of(int fine_start, int coarse_start, int c) {
  return fine_start + 2 * (c - coarse_start);
}

// Coarse (cu, cw) = Pᵀ (fu, fw) at coarse point (J, I), where it is open
// (ou, ow of the coarse level; 0 elsewhere).
template <class V>
KOKKOS_INLINE_FUNCTION void restrict_at(const IndexRange& rf, const IndexRange& rc, const V& ou,
                                        const V& ow, const V& fu, const V& fw, const V& cu,
                                        const V& cw, int J, int I) {
  const int j0 = fine_of(rf.js, rc.js, J), i0 = fine_of(rf.is, rc.is, I);
  // Across a coarse face's rows: ¼ ¾ ¾ ¼; along from face to face: ½ 1 ½.
  const Real across[4] = {0.25, 0.75, 0.75, 0.25}, along[3] = {0.5, 1, 0.5};
  if (J <= rc.je) {  // u at coarse face (J, I): fine faces i0 − 1 .. i0 + 1, rows j0 − 1 .. j0 + 2
    Real s = 0;
    if (ou(J, I) > 0)
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 3; ++b) s += across[a] * along[b] * fu(j0 - 1 + a, i0 - 1 + b);
    cu(J, I) = s;
  }
  if (I <= rc.ie) {  // w at coarse face (J, I): fine faces j0 − 1 .. j0 + 1, columns i0 − 1 .. i0 + 2
    Real s = 0;
    if (ow(J, I) > 0)
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 4; ++b) s += along[a] * across[b] * fw(j0 - 1 + a, i0 - 1 + b);
    cw(J, I) = s;
  }
}

// Fine x += P (coarse x) at fine point (j, i), where it is open.
KOKKOS_INLINE_FUNCTION void prolong_at(const CycleArrays& C, const CycleArrays& F, int j, int i) {
  const IndexRange &rf = F.r, &rc = C.r;
  const auto &cu = C.xu, &cw = C.xw;
  if (j <= rf.je && F.ou(j, i) > 0) {
    // Coarse row of this fine row and the one beside it; coarse face on or
    // left of this fine face.
    const int lj = j - rf.js, li = i - rf.is;
    const int J = rc.js + lj / 2, Jn = (lj & 1) ? J + 1 : J - 1, I = rc.is + li / 2;
    const Real left = Real(0.75) * cu(J, I) + Real(0.25) * cu(Jn, I);
    if (li & 1) {
      const Real right = Real(0.75) * cu(J, I + 1) + Real(0.25) * cu(Jn, I + 1);
      F.xu(j, i) += Real(0.5) * (left + right);
    } else {
      F.xu(j, i) += left;
    }
  }
  if (i <= rf.ie && F.ow(j, i) > 0) {
    const int lj = j - rf.js, li = i - rf.is;
    const int I = rc.is + li / 2, In = (li & 1) ? I + 1 : I - 1, J = rc.js + lj / 2;
    const Real low = Real(0.75) * cw(J, I) + Real(0.25) * cw(J, In);
    if (lj & 1) {
      const Real high = Real(0.75) * cw(J + 1, I) + Real(0.25) * cw(J + 1, In);
      F.xw(j, i) += Real(0.5) * (low + high);
    } else {
      F.xw(j, i) += low;
    }
  }
}

// x = A⁻¹ b at unknown q of the coarsest level from the dense inverse
// (`where` gives each unknown's component and point), in a fixed order.
KOKKOS_INLINE_FUNCTION void dense_solve_at(const Kokkos::View<Real**, Layout, MemSpace>& inv,
                                           const Kokkos::View<int**, Layout, MemSpace>& wh,
                                           const CycleArrays& L, int q) {
  const int n = int(inv.extent(0));
  Real s = 0;
  // inv is exactly symmetric: inv(m, q) = inv(q, m), read so that
  // neighbouring threads read neighbouring entries.
  for (int m = 0; m < n; ++m)
    s += inv(m, q) * (wh(m, 0) == 0 ? L.bu(wh(m, 1), wh(m, 2)) : L.bw(wh(m, 1), wh(m, 2)));
  if (wh(q, 0) == 0)
    L.xu(wh(q, 1), wh(q, 2)) = s;
  else
    L.xw(wh(q, 1), wh(q, 2)) = s;
}

// One colour class of one component: the points with (i + j) mod 2 = colour.
// Host threads walk each row with the rows it reads (u_row, w_row) found
// once: the values of smooth_u_at and smooth_w_at, 5-8 % faster. (A
// template, so that a device build leaves the host's branch out.)
template <bool Host = kHostKernels>
void smooth(const ViscousLevel& level, bool u_component, int colour) {
  const CycleArrays L = cycle_arrays(level);
  if constexpr (Host) {
    // x = (1 / diagonal) (b − off-diagonal part) along each row of a span.
    auto sweep = [&](const char* name, const RowSpans& span, const Unmanaged2D& x,
                     const Unmanaged3D& s, const Unmanaged2D& b, const auto& rows,
                     const auto& off) {
      par_for_span_rows(name, span, [=](const int j, const int lo, const int hi) {
        const auto r = rows(j);
        Real* const xj = &x(j, 0);
        const Real *const d = &s(0, j, 0), *const bj = &b(j, 0);
        for (int i = lo + ((lo + j + colour) & 1); i <= hi; i += 2)
          xj[i] = d[i] * (bj[i] - off(r, i));
      });
    };
    if (u_component)
      sweep(
          "vmg_smooth_u", L.span_u, L.xu, L.su, L.bu,
          [=](const int j) { return u_row(L.su, L.sx, L.xu, L.xw, j); },
          [](const auto& r, const int i) { return off_u(r, i); });
    else
      sweep(
          "vmg_smooth_w", L.span_w, L.xw, L.sw, L.bw,
          [=](const int j) { return w_row(L.sw, L.sx, L.xu, L.xw, j); },
          [](const auto& r, const int i) { return off_w(r, i); });
    return;
  }
  if (u_component)
    par_for_spans(
        "vmg_smooth_u", L.span_u, KOKKOS_LAMBDA(const int j, const int i) { smooth_u_at(L, j, i); },
        colour);
  else
    par_for_spans(
        "vmg_smooth_w", L.span_w, KOKKOS_LAMBDA(const int j, const int i) { smooth_w_at(L, j, i); },
        colour);
}

void first_sweep(const ViscousLevel& level) {
  const CycleArrays L = cycle_arrays(level);
  par_for_2d(
      "vmg_first_sweep", 0, int(L.xw.extent(0)) - 1, 0, int(L.xu.extent(1)) - 1,
      KOKKOS_LAMBDA(const int j, const int i) { first_sweep_at(L, j, i); });
}

void residual(const ViscousLevel& level) {
  const CycleArrays L = cycle_arrays(level);
  par_for_spans(
      "vmg_residual", L.span_uw, KOKKOS_LAMBDA(const int j, const int i) { residual_at(L, j, i); });
}

// Coarse (cu, cw) = Pᵀ (fu, fw) at the coarse level's open points (0 elsewhere).
void restrict_to(const ViscousLevel& F, const RealArray2D& fu, const RealArray2D& fw,
                 const ViscousLevel& C, const RealArray2D& cu, const RealArray2D& cw) {
  const IndexRange rf = F.grid.range, rc = C.grid.range;
  const Unmanaged2D ou = C.open_u, ow = C.open_w, fu_ = fu, fw_ = fw, cu_ = cu, cw_ = cw;
  par_for_spans(
      "vmg_restrict", C.span_uw, KOKKOS_LAMBDA(const int J, const int I) {
        restrict_at(rf, rc, ou, ow, fu_, fw_, cu_, cw_, J, I);
      });
}

// x += (yu, yw) at the level's open points.
void add_kept(const ViscousLevel& level) {
  const CycleArrays L = cycle_arrays(level);
  const Unmanaged2D yu = level.yu, yw = level.yw;
  par_for_spans(
      "vmg_add_kept", L.span_uw, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= L.r.je) L.xu(j, i) += yu(j, i);
        if (i <= L.r.ie) L.xw(j, i) += yw(j, i);
      });
}

// Fine x += P (coarse x) at the fine level's open points.
void prolong(const ViscousLevel& coarse, const ViscousLevel& fine) {
  const CycleArrays C = cycle_arrays(coarse), F = cycle_arrays(fine);
  par_for_spans(
      "vmg_prolong", F.span_uw, KOKKOS_LAMBDA(const int j, const int i) { prolong_at(C, F, j, i); });
}

// The smoothing of a level, by the level-by-level cycle and the fused one:
// before the coarse correction u (colours 0, 1), then w, `sweeps` times, the
// first u class of the first sweep left out (the first sweep wrote it);
// after it, the reverse order.
KOKKOS_INLINE_FUNCTION int smoothing_classes(int sweeps, bool before) {
  return before ? 4 * sweeps - 1 : 4 * sweeps;
}
// Class k of that order: its component (true: u) and colour.
KOKKOS_INLINE_FUNCTION void smoothing_class(int k, bool before, bool& u, int& colour) {
  if (before) {
    const int c = (k + 1) % 4;  // 1, 2, 3, then 0, 1, 2, 3, …
    u = c < 2, colour = c & 1;
  } else {
    const int c = k % 4;  // w 1, w 0, u 1, u 0
    u = c >= 2, colour = 1 - (c & 1);
  }
}

// The V-cycle from level lv[0] down to the coarsest, lv[count − 1], in one
// team kernel (par_team): on a device one launch instead of ≈ 19 per level,
// for the levels too small to fill it. Each loop is the one a level's kernel
// runs, over the same points, ended by a barrier, so the values are those of
// the cycle run level by level with the coarsest level's dense inverse.
struct FusedCycle {
  CycleArrays lv[kMaxFusedLevels];
  int count = 0, sweeps = 2;
  Kokkos::View<Real**, Layout, MemSpace> inverse;
  Kokkos::View<int**, Layout, MemSpace> where;

  KOKKOS_INLINE_FUNCTION void smooth(const TeamMember& t, const CycleArrays& L, bool before) const {
    const int n = smoothing_classes(sweeps, before);
    for (int k = 0; k < n; ++k) {
      bool u;
      int colour;
      smoothing_class(k, before, u, colour);
      if (u)
        team_for_spans(
            t, L.span_u, [&](const int j, const int i) { smooth_u_at(L, j, i); }, colour);
      else
        team_for_spans(
            t, L.span_w, [&](const int j, const int i) { smooth_w_at(L, j, i); }, colour);
    }
  }

  KOKKOS_INLINE_FUNCTION void operator()(const TeamMember& t) const {
    for (int l = 0; l + 1 < count; ++l) {
      const CycleArrays& L = lv[l];
      team_for_2d(t, 0, int(L.xw.extent(0)) - 1, 0, int(L.xu.extent(1)) - 1,
                  [&](const int j, const int i) { first_sweep_at(L, j, i); });
      smooth(t, L, true);
      team_for_spans(t, L.span_uw, [&](const int j, const int i) { residual_at(L, j, i); });
      const CycleArrays& C = lv[l + 1];
      team_for_spans(t, C.span_uw, [&](const int J, const int I) {
        restrict_at(L.r, C.r, C.ou, C.ow, L.ru, L.rw, C.bu, C.bw, J, I);
      });
    }
    const CycleArrays& Z = lv[count - 1];
    team_for_1d(t, 0, int(inverse.extent(0)) - 1,
                [&](const int q) { dense_solve_at(inverse, where, Z, q); });
    for (int l = count - 2; l >= 0; --l) {
      const CycleArrays &L = lv[l], &C = lv[l + 1];
      team_for_spans(t, L.span_uw, [&](const int j, const int i) { prolong_at(C, L, j, i); });
      smooth(t, L, false);
    }
  }
};

// The coarse level's open points: a coarse face is open where one of the
// fine faces on it is.
void coarse_open(const ViscousLevel& F, const ViscousLevel& C) {
  const IndexRange rf = F.grid.range, rc = C.grid.range;
  const auto fu = F.open_u, fw = F.open_w, cu = C.open_u, cw = C.open_w;
  par_for_2d(
      "vmg_coarse_open", rc.js, rc.je + 1, rc.is, rc.ie + 1,
      KOKKOS_LAMBDA(const int J, const int I) {
        const int j0 = fine_of(rf.js, rc.js, J), i0 = fine_of(rf.is, rc.is, I);
        if (J <= rc.je) cu(J, I) = (fu(j0, i0) > 0 || fu(j0 + 1, i0) > 0) ? 1 : 0;
        if (I <= rc.ie) cw(J, I) = (fw(j0, i0) > 0 || fw(j0, i0 + 1) > 0) ? 1 : 0;
      });
}

// Coarse weights from the finer level's: per coarse cell the mean of its
// children's 2η, per coarse corner the bilinear-weighted mean (¼ ½ ¼ in
// each direction) of the nine fine corners around it; cells and corners
// without fluid (weight 0) are left out of the means. (Harmonic, "series"
// means along each difference keep a thin weak layer weak on coarse grids,
// but with this prolongation they make the coarse operator softer than
// Pᵀ A P: the preconditioned spectrum reached 2.8 instead of 1.0,
// docs/performance.md.)
void coarse_weights(const ViscousLevel& F, const ViscousLevel& C) {
  const IndexRange rf = F.grid.range, rc = C.grid.range;
  const auto fc = F.wc, fk = F.wk, cc = C.wc, ck = C.wk;
  par_for_2d(
      "vmg_coarse_weights", rc.js, rc.je + 1, rc.is, rc.ie + 1,
      KOKKOS_LAMBDA(const int J, const int I) {
        const int j0 = fine_of(rf.js, rc.js, J), i0 = fine_of(rf.is, rc.is, I);
        if (J <= rc.je && I <= rc.ie) {
          Real s = 0, n = 0;
          for (int a = 0; a < 2; ++a)
            for (int b = 0; b < 2; ++b) {
              const Real v = fc(j0 + a, i0 + b);
              if (v > 0) s += v, n += 1;
            }
          cc(J, I) = n > 0 ? s / n : Real(0);
        }
        // Corner (J, I) is the fine corner (j0, i0).
        const Real wt[3] = {0.25, 0.5, 0.25};
        Real s = 0, n = 0;
        for (int a = 0; a < 3; ++a)
          for (int b = 0; b < 3; ++b) {
            const Real v = fk(j0 - 1 + a, i0 - 1 + b);
            if (v > 0) s += wt[a] * wt[b] * v, n += wt[a] * wt[b];
          }
        ck(J, I) = n > 0 ? s / n : Real(0);
      });
}

// The spans of the level's open points (RowSpans).
void set_spans(ViscousLevel& L) {
  const IndexRange r = L.grid.range;
  const auto ou = L.open_u, ow = L.open_w;
  L.span_u = row_spans("vmg_span_u", r.js, r.je, r.is, r.ie + 1,
                       PositiveAt{ou});
  L.span_w = row_spans("vmg_span_w", r.js, r.je + 1, r.is, r.ie,
                       PositiveAt{ow});
  L.span_uw = span_union("vmg_span_uw", L.span_u, L.span_w, 0, r.js, r.je + 1, r.is, r.ie + 1);
}

}  // namespace vmg

// Direct solve of the coarsest level: Eigen's sparse LDLᵀ of its stencils on
// the host (the pattern analysed once, the factorisation redone per
// operator). On host backends each solve is the LDLᵀ solve in place; on a
// device (or where the coarse levels run fused, which apply it inside the
// fused kernel) the dense inverse goes to the device once per operator and
// each solve is one kernel (x = A⁻¹ b in a fixed order), with no host round
// trip. Everything is allocated once: the unknowns (the open points) do not
// change.
class ViscousCoarseSolver {
 public:
  ViscousCoarseSolver(const ViscousLevel& L, bool dense)
      : r_(L.grid.range),
        dense_(dense || !kHostKernels),
        su_(Kokkos::create_mirror_view(L.su)),
        sw_(Kokkos::create_mirror_view(L.sw)),
        sx_(Kokkos::create_mirror_view(L.sx)) {
    auto ou = Kokkos::create_mirror_view_and_copy(HostSpace(), L.open_u);
    auto ow = Kokkos::create_mirror_view_and_copy(HostSpace(), L.open_w);
    // Unknown numbers: the open u-faces, then the open w-faces; −1 elsewhere.
    id_u_ = Kokkos::View<int**, HostSpace>("vmg_id_u", ou.extent(0), ou.extent(1));
    id_w_ = Kokkos::View<int**, HostSpace>("vmg_id_w", ow.extent(0), ow.extent(1));
    Kokkos::deep_copy(id_u_, -1);
    Kokkos::deep_copy(id_w_, -1);
    int n = 0;
    for (int j = r_.js; j <= r_.je; ++j)
      for (int i = r_.is; i <= r_.ie + 1; ++i)
        if (ou(j, i) > 0) id_u_(j, i) = n++;
    for (int j = r_.js; j <= r_.je + 1; ++j)
      for (int i = r_.is; i <= r_.ie; ++i)
        if (ow(j, i) > 0) id_w_(j, i) = n++;
    n_ = n;
    rhs_.resize(n);
    if (!dense_) return;
    inverse_ = Kokkos::View<Real**, Layout, MemSpace>(
        Kokkos::view_alloc(Kokkos::WithoutInitializing, "vmg_coarse_inverse"), n, n);
    inverse_h_ = Kokkos::create_mirror_view(inverse_);
    where_ = Kokkos::View<int**, Layout, MemSpace>("vmg_coarse_where", n, 3);
    auto wh = Kokkos::create_mirror_view(where_);
    for (int j = 0; j < int(id_u_.extent(0)); ++j)
      for (int i = 0; i < int(id_u_.extent(1)); ++i)
        if (id_u_(j, i) >= 0)
          wh(id_u_(j, i), 0) = 0, wh(id_u_(j, i), 1) = j, wh(id_u_(j, i), 2) = i;
    for (int j = 0; j < int(id_w_.extent(0)); ++j)
      for (int i = 0; i < int(id_w_.extent(1)); ++i)
        if (id_w_(j, i) >= 0)
          wh(id_w_(j, i), 0) = 1, wh(id_w_(j, i), 1) = j, wh(id_w_(j, i), 2) = i;
    Kokkos::deep_copy(where_, wh);
  }

  // Factorise the level's current stencils.
  void factorise(const ViscousLevel& L) {
    Kokkos::deep_copy(su_, L.su);
    Kokkos::deep_copy(sw_, L.sw);
    Kokkos::deep_copy(sx_, L.sx);
    count_host_read();
    const auto su = su_, sw = sw_, sx = sx_;
    std::vector<Eigen::Triplet<double>>& t = triplets_;
    t.clear();
    auto add = [&](int row, int col, double v) {
      if (col >= 0 && col <= row) t.emplace_back(row, col, v);  // the lower triangle
    };
    // (Numbered u-points first, each row's lower triangle is its west and
    // south couplings, and for a w-point also its four u-couplings.)
    for (int j = r_.js; j <= r_.je; ++j)
      for (int i = r_.is; i <= r_.ie + 1; ++i)
        if (id_u_(j, i) >= 0) vmg::add_stencil_row(add, id_u_, id_w_, su, sw, sx, j, i, true);
    for (int j = r_.js; j <= r_.je + 1; ++j)
      for (int i = r_.is; i <= r_.ie; ++i)
        if (id_w_(j, i) >= 0) vmg::add_stencil_row(add, id_u_, id_w_, su, sw, sx, j, i, false);
    Eigen::SparseMatrix<double> A(n_, n_);
    A.setFromTriplets(t.begin(), t.end());
    if (!analysed_) ldlt_.analyzePattern(A), analysed_ = true;  // the same pattern every time
    ldlt_.factorize(A);                                         // reads the lower triangle
    if (ldlt_.info() != Eigen::Success)
      throw std::runtime_error("viscous multigrid: coarsest-level factorisation failed");
    if (!dense_) return;
    auto h = inverse_h_;
    Eigen::VectorXd e = Eigen::VectorXd::Zero(n_);
    for (int c = 0; c < n_; ++c) {
      e[c] = 1;
      const Eigen::VectorXd col = ldlt_.solve(e);
      e[c] = 0;
      for (int q = 0; q < n_; ++q) h(q, c) = Real(col[q]);
    }
    for (int q = 0; q < n_; ++q)  // exactly symmetric, as the preconditioner must be
      for (int c = q + 1; c < n_; ++c) h(q, c) = h(c, q) = Real(0.5) * (h(q, c) + h(c, q));
    Kokkos::deep_copy(inverse_, h);
  }

  // x = A⁻¹ b at the unknowns; the level's other points are never written
  // (0 from the allocation), so the solve writes only the unknowns.
  void solve(const ViscousLevel& L) {
    if constexpr (kHostKernels) {  // the level's arrays are host memory
      if (!dense_) {
        Kokkos::fence();  // (the restriction that wrote b has finished)
        for (int j = r_.js; j <= r_.je; ++j)
          for (int i = r_.is; i <= r_.ie + 1; ++i)
            if (id_u_(j, i) >= 0) rhs_[id_u_(j, i)] = L.bu(j, i);
        for (int j = r_.js; j <= r_.je + 1; ++j)
          for (int i = r_.is; i <= r_.ie; ++i)
            if (id_w_(j, i) >= 0) rhs_[id_w_(j, i)] = L.bw(j, i);
        const Eigen::VectorXd x = ldlt_.solve(rhs_);
        for (int j = r_.js; j <= r_.je; ++j)
          for (int i = r_.is; i <= r_.ie + 1; ++i)
            if (id_u_(j, i) >= 0) L.xu(j, i) = Real(x[id_u_(j, i)]);
        for (int j = r_.js; j <= r_.je + 1; ++j)
          for (int i = r_.is; i <= r_.ie; ++i)
            if (id_w_(j, i) >= 0) L.xw(j, i) = Real(x[id_w_(j, i)]);
        return;
      }
    }
    const auto inv = inverse_;
    const auto wh = where_;
    const vmg::CycleArrays C = vmg::cycle_arrays(L);
    par_for_1d(
        "vmg_coarse_solve", 0, n_ - 1,
        KOKKOS_LAMBDA(const int q) { vmg::dense_solve_at(inv, wh, C, q); });
  }

  const Kokkos::View<Real**, Layout, MemSpace>& inverse() const { return inverse_; }
  const Kokkos::View<int**, Layout, MemSpace>& where() const { return where_; }

 private:
  IndexRange r_;
  bool dense_;
  int n_ = 0;
  RealArray3D::HostMirror su_, sw_, sx_;
  Kokkos::View<int**, HostSpace> id_u_, id_w_;
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  bool analysed_ = false;
  Eigen::VectorXd rhs_;
  Kokkos::View<Real**, Layout, MemSpace> inverse_;
  Kokkos::View<Real**, Layout, MemSpace>::HostMirror inverse_h_;
  Kokkos::View<int**, Layout, MemSpace> where_;
};

namespace {

// A level's own arrays on grid g (geometry, weights, stencils, work).
ViscousLevel make_level(const Grid& g) {
  const IndexRange r = g.range;
  const int cx = r.cells_x(), cz = r.cells_z();
  ViscousLevel L;
  L.grid = g;
  L.open_u = RealArray2D("vmg_open_u", cz, cx + 1);
  L.open_w = RealArray2D("vmg_open_w", cz + 1, cx);
  L.nxw = RealArray3D("vmg_nxw", 3, cz, cx);
  L.nzw = RealArray3D("vmg_nzw", 3, cz, cx);
  L.uzw = RealArray3D("vmg_uzw", 3, cz + 1, cx + 1);
  L.wxw = RealArray3D("vmg_wxw", 3, cz + 1, cx + 1);
  L.wc = RealArray2D("vmg_wc", cz, cx);
  L.wk = RealArray2D("vmg_wk", cz + 1, cx + 1);
  L.du = like(L.open_u, "vmg_du");
  L.dw = like(L.open_w, "vmg_dw");
  L.xu = like(L.open_u, "vmg_xu");
  L.xw = like(L.open_w, "vmg_xw");
  L.bu = like(L.open_u, "vmg_bu");
  L.bw = like(L.open_w, "vmg_bw");
  return L;
}

// The stencils and residuals every level owns (the fine level too, whose
// other arrays are the viscous solver's or the caller's).
void add_stencils(ViscousLevel& L) {
  const int cx = L.grid.range.cells_x(), cz = L.grid.range.cells_z();
  L.su = RealArray3D("vmg_su", 3, cz, cx + 1);
  L.sw = RealArray3D("vmg_sw", 3, cz + 1, cx);
  L.sx = RealArray3D("vmg_sx", 4, cz, cx + 1);
  L.ru = like(L.open_u, "vmg_ru");
  L.rw = like(L.open_w, "vmg_rw");
}

}  // namespace

ViscousMultigrid::ViscousMultigrid(const Grid& fine, const DrumShape& drum,
                                   const RealArray2D& open_u, const RealArray2D& open_w,
                                   const RealArray3D& nxw, const RealArray3D& nzw,
                                   const RealArray3D& uzw, const RealArray3D& wxw, int smoothing,
                                   const CoarseLevels& coarse)
    : smoothing_(smoothing > 0 ? smoothing : 1) {
  ViscousLevel f;
  f.grid = fine;
  f.open_u = open_u, f.open_w = open_w;
  f.nxw = nxw, f.nzw = nzw, f.uzw = uzw, f.wxw = wxw;
  add_stencils(f);
  vmg::set_spans(f);
  levels_.push_back(f);
  while (long(levels_.back().grid.range.nx) * levels_.back().grid.range.nz > coarse.cells() &&
         levels_.back().grid.range.nx > 2 && levels_.back().grid.range.nz > 2) {
    const Grid& gf = levels_.back().grid;
    Grid gc;
    gc.range = IndexRange((gf.range.nx + 1) / 2, (gf.range.nz + 1) / 2, gf.range.ng);
    gc.dx = 2 * gf.dx;
    gc.x0 = gf.x0, gc.z0 = gf.z0;
    ViscousLevel c = make_level(gc);
    add_stencils(c);
    vmg::coarse_open(levels_.back(), c);
    viscous_difference_weights(gc, drum, c.open_u, c.open_w, c.nxw, c.nzw, c.uzw, c.wxw);
    vmg::set_spans(c);
    levels_.push_back(c);
  }
  fused_from_ = first_fused_level(coarse.fused(), levels(), [&](int l) {
    return long(levels_[l].grid.range.nx) * levels_[l].grid.range.nz;
  });
  coarse_ = std::make_unique<ViscousCoarseSolver>(levels_.back(),
                                                  coarse.dense_coarsest || fused_from_ < levels());
  Kokkos::fence();
}

ViscousMultigrid::~ViscousMultigrid() = default;

void ViscousMultigrid::set_coefficients(const RealArray2D& wc, const RealArray2D& wk,
                                        const RealArray2D& du, const RealArray2D& dw) {
  ViscousLevel& f = levels_[0];
  f.wc = wc, f.wk = wk;
  f.du = du, f.dw = dw;
  vmg::stencils(f);
  for (size_t l = 1; l < levels_.size(); ++l) {
    const ViscousLevel& F = levels_[l - 1];
    const ViscousLevel& C = levels_[l];
    vmg::coarse_weights(F, C);
    vmg::restrict_to(F, F.du, F.dw, C, C.du, C.dw);
    vmg::stencils(C);
  }
  coarse_->factorise(levels_.back());
  if (interface_) interface_->set_operator(f, interface_contrast_, interface_floor_);
}

void ViscousMultigrid::set_interface_solve(double contrast, double floor) {
  if (!(contrast > 0)) {
    interface_.reset();
    return;
  }
  if (!(contrast > 1) || !(floor > 0))
    throw std::invalid_argument("interface solve: a contrast above 1 and a positive floor");
  interface_contrast_ = Real(contrast);
  interface_floor_ = Real(2 * floor);
  if (!interface_) interface_ = std::make_unique<ViscousInterfaceSolve>(levels_[0]);
}

int ViscousMultigrid::interface_points() const { return interface_ ? interface_->size() : 0; }

void ViscousMultigrid::set_w_cycle(bool on) {
  w_cycle_ = on && levels() > 2;  // with two levels the coarse visit is exact
  if (w_cycle_ && !levels_[1].yu.data()) {
    levels_[1].yu = like(levels_[1].open_u, "vmg_yu");
    levels_[1].yw = like(levels_[1].open_w, "vmg_yw");
  }
}

void ViscousMultigrid::cycle(int l) {
  const ViscousLevel& L = levels_[l];
  if (l + 1 == levels()) {
    if (l == 0) {  // a single level: the caller's arrays, zero them first
      fill_2d(L.xu, 0);
      fill_2d(L.xw, 0);
    }
    coarse_->solve(L);
    return;
  }
  if (l == fused_from_) {
    vmg::FusedCycle f;
    f.count = levels() - l;
    for (int k = 0; k < f.count; ++k) f.lv[k] = vmg::cycle_arrays(levels_[l + k]);
    f.sweeps = smoothing_;
    f.inverse = coarse_->inverse();
    f.where = coarse_->where();
    par_team("vmg_fused_cycle", f);
    return;
  }
  // The smoothing in the order of vmg::smoothing_class (the fused cycle's).
  auto smoothing = [&](bool before) {
    for (int k = 0; k < vmg::smoothing_classes(smoothing_, before); ++k) {
      bool u;
      int colour;
      vmg::smoothing_class(k, before, u, colour);
      vmg::smooth(L, u, colour);
    }
  };
  vmg::first_sweep(L);  // = x = 0 and the first colour class of the first sweep
  smoothing(true);
  vmg::residual(L);
  ViscousLevel& C = levels_[l + 1];
  vmg::restrict_to(L, L.ru, L.rw, C, C.bu, C.bw);
  cycle(l + 1);
  if (l == 0 && w_cycle_) {
    // The second visit, on r = b − A x: r takes the place of b (which no
    // one reads again) and x is kept aside while the visit writes its own.
    vmg::residual(C);
    std::swap(C.bu, C.ru), std::swap(C.bw, C.rw);
    std::swap(C.xu, C.yu), std::swap(C.xw, C.yw);
    cycle(l + 1);
    vmg::add_kept(C);
  }
  vmg::prolong(C, L);
  smoothing(false);
}

void ViscousMultigrid::vcycle(const RealArray2D& bu, const RealArray2D& bw, const RealArray2D& xu,
                              const RealArray2D& xw) {
  ViscousLevel& f = levels_[0];
  f.bu = bu, f.bw = bw, f.xu = xu, f.xw = xw;
  const bool band = interface_ && !interface_->empty();
  if (band) interface_->before(f, bu, bw);
  cycle(0);
  if (band) interface_->after(f, bu, bw, xu, xw);
  f.bu = f.bw = f.xu = f.xw = RealArray2D();
}

void ViscousMultigrid::apply(const RealArray2D& u, const RealArray2D& w, const RealArray2D& lu,
                             const RealArray2D& lw) {
  const ViscousLevel& f = levels_[0];
  const IndexRange r = f.grid.range;
  const auto su = f.su, sw = f.sw, sx = f.sx;
  const auto ou = f.open_u, ow = f.open_w;
  par_for_2d(
      "vmg_apply", r.js, r.je + 1, r.is, r.ie + 1, KOKKOS_LAMBDA(const int j, const int i) {
        if (j <= r.je) lu(j, i) = vmg::apply_u(su, sx, ou, u, w, j, i);
        if (i <= r.ie) lw(j, i) = vmg::apply_w(sw, sx, ow, u, w, j, i);
      });
}

namespace vmg {
// Vector a of a cell-major array, read as a 2-D one.
struct Slice {
  CellMajorArray v;
  int a;
  KOKKOS_INLINE_FUNCTION Real operator()(int j, int i) const { return v(a, j, i); }
};
}  // namespace vmg

void ViscousMultigrid::apply_many(const CellMajorArray& u, const CellMajorArray& w, int n,
                                  const CellMajorArray& lu, const CellMajorArray& lw) const {
  const ViscousLevel& f = levels_[0];
  const IndexRange r = f.grid.range;
  const auto su = f.su, sw = f.sw, sx = f.sx;
  const auto ou = f.open_u, ow = f.open_w;
  par_for_spans(
      "vmg_apply_many", f.span_uw, KOKKOS_LAMBDA(const int j, const int i) {
        for (int a = 0; a < n; ++a) {
          const vmg::Slice us{u, a}, ws{w, a};
          if (j <= r.je) lu(a, j, i) = vmg::apply_u(su, sx, ou, us, ws, j, i);
          if (i <= r.ie) lw(a, j, i) = vmg::apply_w(sw, sx, ow, us, ws, j, i);
        }
      });
}

}  // namespace drumseg
