#include "multigrid.hpp"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <stdexcept>

#include "parallel.hpp"

namespace drumseg {

RealArray2D mg_array(const MGLevel& lv, const char* name) {
  return RealArray2D(std::string(name), lv.nz + 2, lv.nx + 2);
}

namespace {

MGLevel make_level(int nx, int nz) {
  MGLevel lv;
  lv.nx = nx;
  lv.nz = nz;
  lv.diag = mg_array(lv, "mg_diag");
  lv.cx = mg_array(lv, "mg_cx");
  lv.cz = mg_array(lv, "mg_cz");
  lv.inv_total = mg_array(lv, "mg_inv_total");
  lv.x = mg_array(lv, "mg_x");
  lv.b = mg_array(lv, "mg_b");
  lv.r = mg_array(lv, "mg_r");
  lv.w_x = mg_array(lv, "mg_w_x");
  lv.w_z = mg_array(lv, "mg_w_z");
  lv.w_xz = mg_array(lv, "mg_w_xz");
  lv.spans = make_row_spans("mg_spans", 1, nz, 1, nx);
  return lv;
}

// Sum of face coefficients and diagonal of cell (j, i): zero for inactive cells.
template <class V>
KOKKOS_INLINE_FUNCTION typename V::value_type total(const V& d, const V& cx, const V& cz, int j,
                                                   int i) {
  return d(j, i) + cx(j, i) + cx(j, i + 1) + cz(j, i) + cz(j + 1, i);
}

// a(j, i), or 0 beyond the array (the faces past an odd-sized level's edge).
KOKKOS_INLINE_FUNCTION Real at(const RealArray2D& a, int j, int i) {
  return (j < static_cast<int>(a.extent(0)) && i < static_cast<int>(a.extent(1))) ? a(j, i) : 0;
}

// Interpolation to fine cell (j, i) from its parent (PJ, PI) = ((j+1)/2,
// (i+1)/2) and the coarse cells beside the parent on the child's side
// (sj = −1 for odd j, +1 for even j; si likewise): weight w_x from
// (PJ, PI + si), w_z from (PJ + sj, PI), w_xz diagonally, the parent the rest.

// Fraction of the way from the parent's centre to the neighbouring coarse
// centre at which a child sits, measured in resistance along the fine faces:
// child half cell (inner face) over inner half + crossing face + the
// neighbour's inner half. 1/4 for smooth coefficients (bilinear); near 0 when
// the neighbour is across a strong jump or a wall.
KOKKOS_INLINE_FUNCTION Real resistance_fraction(Real c_inner, Real c_face, Real c_beyond) {
  if (!(c_face > 0)) return 0;
  const Real in = c_inner > 0 ? c_inner : c_face, beyond = c_beyond > 0 ? c_beyond : c_face;
  const Real r_child = 0.5 / in;
  return r_child / (r_child + 1 / c_face + 0.5 / beyond);
}

}  // namespace

// A level's arrays as the cycle's kernels read them: unmanaged views, so
// that the copies into each kernel count no references (a LevelArrays has
// ten managed views; their reference counting cost the host 2–5 % of a
// solve).
template <class T>
using CycleView = Kokkos::View<T**, Layout, MemSpace, Kokkos::MemoryTraits<Kokkos::Unmanaged>>;
template <class T>
struct CycleLevel {
  int nx = 0, nz = 0;
  CycleView<T> diag, cx, cz, inv_total, x, b, r, w_x, w_z, w_xz;
  RowSpans spans;
};
template <class T>
CycleLevel<T> cycle_level(const LevelArrays<T>& lv) {
  return {lv.nx, lv.nz, lv.diag, lv.cx, lv.cz, lv.inv_total, lv.x, lv.b, lv.r, lv.w_x, lv.w_z, lv.w_xz,
          lv.spans};
}

// x = A⁻¹ b at coarsest-level cell (j, i) from the dense inverse (rows and
// columns numbered (j − 1) nx + (i − 1)), in a fixed order: the coarsest
// solve of a device, per level or in the fused coarse cycle.
template <class T>
KOKKOS_INLINE_FUNCTION void dense_solve_at(const Kokkos::View<Real**, Layout, MemSpace>& inv,
                                           const CycleLevel<T>& lv, int j, int i) {
  const int nx = lv.nx, n = lv.nx * lv.nz, row = (j - 1) * nx + (i - 1);
  Real s = 0;
  for (int m = 0; m < n; ++m) s += inv(row, m) * lv.b(1 + m / nx, 1 + m % nx);
  lv.x(j, i) = T(s);
}

// Direct solve of the coarsest level, regularised by a relative 1e-10 on the
// diagonal so that the pure-Neumann (pressure) operator factorises: Eigen's
// sparse LDLᵀ, on the host, once per operator. Where the kernels run on the
// host, each V-cycle's coarsest solve is the LDLᵀ solve in place (no copy).
// On a device (or where the coarse levels run fused, which applies it inside
// the fused kernel), the factorisation gives the dense inverse, which goes to
// the device once per operator: each coarsest solve is then one kernel,
// x = A⁻¹ b in a fixed order, with no host round trip (the device's coarsest
// level is kept small for it, Multigrid::Options). For a pure-Neumann
// operator the regularisation puts a large constant mode into A⁻¹: the LDLᵀ
// solve leaves it as a constant offset (the pure-Neumann solve removes the
// mean afterwards), and the dense inverse is the pseudo-inverse instead
// (factorise()). Its arrays are allocated once, with the hierarchy: a new
// operator is only factorised.
class CoarseSolver {
 public:
  CoarseSolver(const MGLevel& lv, bool dense)
      : nx_(lv.nx),
        nz_(lv.nz),
        dense_(dense || !kHostKernels),
        d_(Kokkos::create_mirror_view(lv.diag)),
        cx_(Kokkos::create_mirror_view(lv.cx)),
        cz_(Kokkos::create_mirror_view(lv.cz)) {
    const int n = nx_ * nz_;
    rhs_.resize(n);
    if (!dense_) return;
    inverse_ = Kokkos::View<Real**, Layout, MemSpace>(
        Kokkos::view_alloc(Kokkos::WithoutInitializing, "mg_coarse_inverse"), n, n);
    inverse_h_ = Kokkos::create_mirror_view(inverse_);
  }

  void factorise(const MGLevel& lv) {
    if constexpr (!kHostKernels) {  // (on the host the mirrors are the level's arrays)
      Kokkos::deep_copy(d_, lv.diag);
      Kokkos::deep_copy(cx_, lv.cx);
      Kokkos::deep_copy(cz_, lv.cz);
    }
    count_host_read();
    const auto d = d_, cx = cx_, cz = cz_;
    const int n = nx_ * nz_;
    std::vector<Eigen::Triplet<double>>& t = triplets_;
    t.clear();
    auto id = [&](int j, int i) { return (j - 1) * nx_ + (i - 1); };
    active_.assign(n, 0);
    for (int j = 1; j <= nz_; ++j)
      for (int i = 1; i <= nx_; ++i) {
        const double s = d(j, i) + cx(j, i) + cx(j, i + 1) + cz(j, i) + cz(j + 1, i);
        if (s <= 0) {
          t.emplace_back(id(j, i), id(j, i), 1.0);
          continue;
        }
        active_[id(j, i)] = 1;
        t.emplace_back(id(j, i), id(j, i), s * (1 + 1e-10));
        if (i > 1 && cx(j, i) > 0) t.emplace_back(id(j, i), id(j, i - 1), -cx(j, i));
        if (i < nx_ && cx(j, i + 1) > 0) t.emplace_back(id(j, i), id(j, i + 1), -cx(j, i + 1));
        if (j > 1 && cz(j, i) > 0) t.emplace_back(id(j, i), id(j - 1, i), -cz(j, i));
        if (j < nz_ && cz(j + 1, i) > 0) t.emplace_back(id(j, i), id(j + 1, i), -cz(j + 1, i));
      }
    Eigen::SparseMatrix<double> A(n, n);
    A.setFromTriplets(t.begin(), t.end());
    ldlt_.compute(A);
    if (ldlt_.info() != Eigen::Success)
      throw std::runtime_error("multigrid: coarsest-level factorisation failed");
    if (!dense_) return;
    // The dense inverse; inactive cells (identity rows) keep x = 0. On a
    // connected part of the level without D (pure Neumann, the pressure's)
    // A is singular, and A⁻¹ of the regularised matrix holds its constant
    // mode amplified 1e10 times: a product with it would lose ten digits to
    // that mode's rounding in every entry. There the columns are those of
    // the pseudo-inverse instead: solved for e_c less its part's mean, their
    // part's mean removed, so the constant mode never enters the product
    // (A⁺ b, the mean-free solution of a consistent b).
    label_parts(d, cx, cz);
    auto h = inverse_h_;
    Eigen::VectorXd e = Eigen::VectorXd::Zero(n);
    for (int c = 0; c < n; ++c) {
      if (!active_[c]) {
        for (int r = 0; r < n; ++r) h(r, c) = 0;
        continue;
      }
      const int k = part_[c];
      const bool neumann = part_singular_[k];
      const double share = 1.0 / part_size_[k];
      if (neumann)
        for (int r = 0; r < n; ++r) e[r] = part_[r] == k ? -share : 0;
      e[c] += 1;
      Eigen::VectorXd col = ldlt_.solve(e);
      e.setZero();
      if (neumann) {
        double mean = 0;
        for (int r = 0; r < n; ++r)
          if (part_[r] == k) mean += col[r];
        mean *= share;
        for (int r = 0; r < n; ++r)
          if (part_[r] == k) col[r] -= mean;
      }
      for (int r = 0; r < n; ++r) h(r, c) = active_[r] ? Real(col[r]) : Real(0);
    }
    for (int r = 0; r < n; ++r)  // exactly symmetric, as the preconditioner must be
      for (int c = r + 1; c < n; ++c) h(r, c) = h(c, r) = Real(0.5) * (h(r, c) + h(c, r));
    Kokkos::deep_copy(inverse_, h);
  }

  // x = A⁻¹ b on the coarsest level lv, in the cycle's scalar T (the
  // factorisation and the inverse are double).
  template <class T>
  void solve(const LevelArrays<T>& lv) {
    if constexpr (kHostKernels) {  // b, x are host memory
      if (!dense_) {
        const auto b = lv.b, x = lv.x;
        for (int j = 1; j <= nz_; ++j)
          for (int i = 1; i <= nx_; ++i) rhs_[(j - 1) * nx_ + (i - 1)] = b(j, i);
        const Eigen::VectorXd sol = ldlt_.solve(rhs_);
        for (int j = 1; j <= nz_; ++j)
          for (int i = 1; i <= nx_; ++i) x(j, i) = T(sol[(j - 1) * nx_ + (i - 1)]);
        return;
      }
    }
    const auto inv = inverse_;
    const CycleLevel<T> L = cycle_level(lv);
    par_for_2d(
        "mg_coarse_solve", 1, nz_, 1, nx_,
        KOKKOS_LAMBDA(const int j, const int i) { dense_solve_at(inv, L, j, i); });
  }

  const Kokkos::View<Real**, Layout, MemSpace>& inverse() const { return inverse_; }

 private:
  // The connected parts of the active cells (through open faces), each
  // marked singular where it has no D: part_ per cell (−1 inactive).
  template <class H>
  void label_parts(const H& d, const H& cx, const H& cz) {
    const int n = nx_ * nz_;
    part_.assign(n, -1);
    part_size_.clear();
    part_singular_.clear();
    std::vector<int> stack;
    for (int start = 0; start < n; ++start) {
      if (!active_[start] || part_[start] >= 0) continue;
      const int k = static_cast<int>(part_size_.size());
      part_size_.push_back(0);
      part_singular_.push_back(1);
      part_[start] = k;
      stack.assign(1, start);
      while (!stack.empty()) {
        const int c = stack.back();
        stack.pop_back();
        ++part_size_[k];
        const int j = c / nx_ + 1, i = c % nx_ + 1;
        if (d(j, i) > 0) part_singular_[k] = 0;
        auto visit = [&](bool open, int m) {
          if (open && active_[m] && part_[m] < 0) part_[m] = k, stack.push_back(m);
        };
        visit(i > 1 && cx(j, i) > 0, c - 1);
        visit(i < nx_ && cx(j, i + 1) > 0, c + 1);
        visit(j > 1 && cz(j, i) > 0, c - nx_);
        visit(j < nz_ && cz(j + 1, i) > 0, c + nx_);
      }
    }
  }

  int nx_, nz_;
  bool dense_;
  std::vector<int> part_, part_size_;
  std::vector<char> part_singular_;
  RealArray2D::HostMirror d_, cx_, cz_;
  std::vector<Eigen::Triplet<double>> triplets_;
  std::vector<char> active_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  Eigen::VectorXd rhs_;
  Kokkos::View<Real**, Layout, MemSpace> inverse_;
  Kokkos::View<Real**, Layout, MemSpace>::HostMirror inverse_h_;
};

Multigrid::Multigrid(int nx, int nz) : Multigrid(nx, nz, Options()) {}

Multigrid::Multigrid(int nx, int nz, Options opt) : opt_(opt) {
  levels_.push_back(make_level(nx, nz));
  while (levels_.back().nx * levels_.back().nz > opt_.coarsest_cells && levels_.back().nx > 2 &&
         levels_.back().nz > 2) {
    const auto& f = levels_.back();
    levels_.push_back(make_level((f.nx + 1) / 2, (f.nz + 1) / 2));
  }
  make_float_levels();
  fused_from_ = first_fused_level(opt_.fuse_coarse_levels, levels(),
                                  [&](int l) { return long(levels_[l].nx) * levels_[l].nz; });
  coarse_ = std::make_unique<CoarseSolver>(levels_.back(), opt_.dense_coarsest || fused_from_ < levels());
}

Multigrid::~Multigrid() = default;

void Multigrid::update_coarse_levels() {
  for (size_t l = 1; l < levels_.size(); ++l) {
    const MGLevel& f = levels_[l - 1];
    const MGLevel& c = levels_[l];
    const auto fd = f.diag, fcx = f.cx, fcz = f.cz;
    const auto cd = c.diag, ccx = c.cx, ccz = c.cz;
    const int fnx = f.nx, fnz = f.nz;
    const int cnx = c.nx, cnz = c.nz;
    par_for_2d(
        "mg_coarsen", 1, cnz + 1, 1, cnx + 1, KOKKOS_LAMBDA(const int J, const int I) {
          const int j = 2 * J - 1, i = 2 * I - 1;
          if (J <= cnz && I <= cnx) {
            Real s = 0;
            for (int a = 0; a < 2; ++a)
              for (int b = 0; b < 2; ++b)
                if (j + a <= fnz && i + b <= fnx) s += fd(j + a, i + b);
            cd(J, I) = s;
          }
          // Coarse face between coarse cells I−1 and I: per fine row, the path from
          // one coarse centre to the next crosses half a fine cell, the fine face
          // on the coarse face, and half a fine cell: conductances in series
          // (resistance 1/(2C_in) + 1/C_face + 1/(2C_in')), the two rows in parallel.
          // Equals the rediscretised coefficient for smooth coefficients and follows
          // a density jump inside a coarse cell.
          // A closed inner face (the fine cell beyond is outside the drum) leaves the
          // half cell to the open fine cell: it takes the face's own conductance.
          auto series = [](Real c_left, Real c_face, Real c_right) -> Real {
            if (!(c_face > 0)) return 0;
            const Real l = c_left > 0 ? c_left : c_face, r = c_right > 0 ? c_right : c_face;
            return 1 / (0.5 / l + 1 / c_face + 0.5 / r);
          };
          // (A coarse cell of a single fine cell at an odd-sized edge has no inner
          // face on that side: its half-cell takes the face's own conductance.)
          if (J <= cnz) {
            Real s = 0;
            for (int a = 0; a < 2; ++a)
              if (j + a <= fnz) {
                const Real face = at(fcx, j + a, i);
                s += series(at(fcx, j + a, i - 1), face,
                            i + 1 <= fnx ? at(fcx, j + a, i + 1) : face);
              }
            ccx(J, I) = (I > 1 && I <= cnx) ? s : 0;
          }
          if (I <= cnx) {
            Real s = 0;
            for (int b = 0; b < 2; ++b)
              if (i + b <= fnx) {
                const Real face = at(fcz, j, i + b);
                s += series(at(fcz, j - 1, i + b), face,
                            j + 1 <= fnz ? at(fcz, j + 1, i + b) : face);
              }
            ccz(J, I) = (J > 1 && J <= cnz) ? s : 0;
          }
        });
  }
  for (size_t l = 0; l + 1 < levels_.size(); ++l) {
    const MGLevel& f = levels_[l];
    const MGLevel& c = levels_[l + 1];
    const auto fcx = f.cx, fcz = f.cz, wx = f.w_x, wz = f.w_z, wxz = f.w_xz;
    const auto cd = c.diag, ccx = c.cx, ccz = c.cz;
    const int fnx = f.nx, fnz = f.nz, cnx = c.nx, cnz = c.nz;
    par_for_2d(
        "mg_weights", 1, fnz, 1, fnx, KOKKOS_LAMBDA(const int j, const int i) {
          const int PJ = (j + 1) / 2, PI = (i + 1) / 2;
          const bool left = i % 2, low = j % 2;  // first child in x / in z
          const int sj = low ? -1 : 1, si = left ? -1 : 1;
          auto active = [&](int J, int I) {
            return J >= 1 && J <= cnz && I >= 1 && I <= cnx && total(cd, ccx, ccz, J, I) > 0;
          };
          // Faces (x): inner = towards the sibling, face = towards the neighbour,
          // beyond = the neighbour's inner face in this row.
          const Real fx =
              active(PJ, PI + si)
                  ? resistance_fraction(at(fcx, j, left ? i + 1 : i), at(fcx, j, left ? i : i + 1),
                                        at(fcx, j, left ? i - 1 : i + 2))
                  : 0;
          const Real fz = active(PJ + sj, PI) ? resistance_fraction(at(fcz, low ? j + 1 : j, i),
                                                                    at(fcz, low ? j : j + 1, i),
                                                                    at(fcz, low ? j - 1 : j + 2, i))
                                              : 0;
          const bool diagonal = active(PJ + sj, PI + si);
          wx(j, i) = fx * (1 - fz);
          wz(j, i) = (1 - fx) * fz;
          wxz(j, i) = diagonal ? fx * fz : 0;
        });
  }
  for (const MGLevel& lv : levels_) {
    const auto d = lv.diag, cx = lv.cx, cz = lv.cz, inv = lv.inv_total;
    par_for_2d(
        "mg_inverse_total", 1, lv.nz, 1, lv.nx, KOKKOS_LAMBDA(const int j, const int i) {
          const Real den = total(d, cx, cz, j, i);
          inv(j, i) = den > 0 ? 1 / den : Real(0);
        });
    // Widened, never narrowed: a cell that closes keeps being visited, so
    // that what the cycle wrote there before is updated (to 0).
    set_row_spans(
        "mg_spans", lv.spans, KOKKOS_LAMBDA(int j, int i) { return inv(j, i) > 0; }, true);
  }
  coarse_->factorise(levels_.back());
  convert_operators();
}

// (A x)(j, i) on one level.
template <class V, class X>
KOKKOS_INLINE_FUNCTION typename X::value_type apply_at(const V& d, const V& cx, const V& cz,
                                                       const X& x, int j, int i) {
  const auto xc = x(j, i);
  return d(j, i) * xc + cx(j, i) * (xc - x(j, i - 1)) + cx(j, i + 1) * (xc - x(j, i + 1)) +
         cz(j, i) * (xc - x(j - 1, i)) + cz(j + 1, i) * (xc - x(j + 1, i));
}

// The V-cycle, once for both scalars (a named namespace: CUDA's extended
// lambdas may not sit in function templates of an unnamed one).
namespace mg_cycle {

// r = b − A x on one level (b, x, r of that level's layout).
template <class T>
void residual(const LevelArrays<T>& lv, const DevArray2D<T>& b, const DevArray2D<T>& x,
              const DevArray2D<T>& r) {
  const auto d = lv.diag, cx = lv.cx, cz = lv.cz;
  par_for_spans(
      "mg_residual", lv.spans, KOKKOS_LAMBDA(const int j, const int i) {
        r(j, i) = b(j, i) - apply_at(d, cx, cz, x, j, i);
      });
}

}  // namespace mg_cycle

void Multigrid::apply(const RealArray2D& x, const RealArray2D& y) const {
  const MGLevel& lv = levels_[0];
  const auto d = lv.diag, cx = lv.cx, cz = lv.cz;
  par_for_spans(
      "mg_apply", lv.spans,
      KOKKOS_LAMBDA(const int j, const int i) { y(j, i) = apply_at(d, cx, cz, x, j, i); });
}

void Multigrid::apply_dot(const RealArray2D& x, const RealArray2D& y,
                          const Kokkos::View<double*, MemSpace>& out, int slot) const {
  const MGLevel& lv = levels_[0];
  const auto d = lv.diag, cx = lv.cx, cz = lv.cz;
  par_sum_spans_to(
      "mg_apply_dot", lv.spans,
      KOKKOS_LAMBDA(const int j, const int i, double& acc) {
        y(j, i) = apply_at(d, cx, cz, x, j, i);
        acc += x(j, i) * y(j, i);
      },
      out, slot);
}

void Multigrid::residual(const RealArray2D& b, const RealArray2D& x, const RealArray2D& r) const {
  mg_cycle::residual(levels_[0], b, x, r);
}

namespace mg_cycle {

// The cycle's work at one point, shared by the kernels of one level and the
// fused coarse cycle (FusedCycle), so both give the same values.

// From x = 0 the first red half-sweep is x = b / (D + ΣC) on the red cells
// (their neighbours are all black, still 0): written with the zeros of the
// black cells and of the ghost layer, over (0 .. nz + 1) × (0 .. nx + 1).
template <class T>
KOKKOS_INLINE_FUNCTION void first_sweep_at(const CycleLevel<T>& lv, int j, int i) {
  // Red: i = 2k + 1 + ((j + 1) mod 2), i.e. (i + j) even (smooth()).
  const bool red = j >= 1 && j <= lv.nz && i >= 1 && i <= lv.nx && ((i + j) & 1) == 0;
  lv.x(j, i) = red ? lv.inv_total(j, i) * lv.b(j, i) : T(0);
}

// The Gauss–Seidel update of cell (j, i).
template <class T>
KOKKOS_INLINE_FUNCTION void smooth_at(const CycleLevel<T>& lv, int j, int i) {
  const auto &x = lv.x, &cx = lv.cx, &cz = lv.cz;
  x(j, i) = lv.inv_total(j, i) * (lv.b(j, i) + cx(j, i) * x(j, i - 1) + cx(j, i + 1) * x(j, i + 1) +
                                  cz(j, i) * x(j - 1, i) + cz(j + 1, i) * x(j + 1, i));
}

// Coarse b at (J, I) = the transpose of the prolongation applied to the
// fine residual (a gather, deterministic).
template <class T>
KOKKOS_INLINE_FUNCTION void restrict_at(const CycleLevel<T>& f, const CycleLevel<T>& c, int J,
                                        int I) {
  const auto &r = f.r, &wx = f.w_x, &wz = f.w_z, &wxz = f.w_xz;
  const auto& cb = c.b;
  const int fnx = f.nx, fnz = f.nz, cnx = c.nx, cnz = c.nz;
  if (!(c.inv_total(J, I) > 0)) {  // inactive coarse cell: no correction
    cb(J, I) = 0;
    return;
  }
  // Fine rows 2J−1, 2J (columns 2I−1, 2I) have J (I) as parent; rows
  // 2J−2 and 2J+1 have it as the neighbour they interpolate from.
  const int j0 = 2 * J - 2, i0 = 2 * I - 2;
  T s = 0;
  if (J > 1 && J < cnz && I > 1 && I < cnx) {
    // Away from the level's edges every one of the 4 × 4 fine cells
    // exists: the same sum, in the same order, without the tests.
    for (int a = 0; a < 4; ++a) {
      const int j = j0 + a;
      if (a == 1 || a == 2) {
        s += wx(j, i0) * r(j, i0);
        s += (1 - wx(j, i0 + 1) - wz(j, i0 + 1) - wxz(j, i0 + 1)) * r(j, i0 + 1);
        s += (1 - wx(j, i0 + 2) - wz(j, i0 + 2) - wxz(j, i0 + 2)) * r(j, i0 + 2);
        s += wx(j, i0 + 3) * r(j, i0 + 3);
      } else {
        s += wxz(j, i0) * r(j, i0);
        s += wz(j, i0 + 1) * r(j, i0 + 1);
        s += wz(j, i0 + 2) * r(j, i0 + 2);
        s += wxz(j, i0 + 3) * r(j, i0 + 3);
      }
    }
    cb(J, I) = s;
    return;
  }
  for (int a = 0; a < 4; ++a) {
    const int j = j0 + a;
    if (j < 1 || j > fnz) continue;
    const bool parent_row = a == 1 || a == 2;
    for (int b = 0; b < 4; ++b) {
      const int i = i0 + b;
      if (i < 1 || i > fnx) continue;
      const bool parent_col = b == 1 || b == 2;
      const T w = parent_row ? (parent_col ? 1 - wx(j, i) - wz(j, i) - wxz(j, i) : wx(j, i))
                             : (parent_col ? wz(j, i) : wxz(j, i));
      s += w * r(j, i);
    }
  }
  cb(J, I) = s;
}

// Fine x += P (coarse x) at (j, i).
template <class T>
KOKKOS_INLINE_FUNCTION void prolong_at(const CycleLevel<T>& f, const CycleLevel<T>& c, int j,
                                       int i) {
  const auto &wx = f.w_x, &wz = f.w_z, &wxz = f.w_xz;
  const auto& cxv = c.x;
  const int PJ = (j + 1) / 2, PI = (i + 1) / 2;
  const int sj = (j % 2) ? -1 : 1, si = (i % 2) ? -1 : 1;
  // Parent, x-, z- and diagonal neighbour (see above). A neighbour beyond
  // the coarse level is its ghost layer, which is 0 (and so is the weight
  // towards it).
  T s = (1 - wx(j, i) - wz(j, i) - wxz(j, i)) * cxv(PJ, PI);
  s += wx(j, i) * cxv(PJ, PI + si);
  s += wz(j, i) * cxv(PJ + sj, PI);
  s += wxz(j, i) * cxv(PJ + sj, PI + si);
  f.x(j, i) += s;
}

// Red: (i + j) even, black: odd. The half-sweeps of smooth() in order.
KOKKOS_INLINE_FUNCTION int half_sweep_colour(int half, bool red_first) {
  return (half == 0) == red_first ? 0 : 1;
}

template <class T>
void first_sweep(const LevelArrays<T>& lv) {
  const CycleLevel<T> L = cycle_level(lv);
  par_for_2d(
      "mg_first_sweep", 0, lv.nz + 1, 0, lv.nx + 1,
      KOKKOS_LAMBDA(const int j, const int i) { first_sweep_at(L, j, i); });
}

template <class T>
void smooth(const LevelArrays<T>& lv, int sweeps, bool red_first, bool skip_first_half) {
  const CycleLevel<T> L = cycle_level(lv);
  for (int s = 0; s < sweeps; ++s)
    for (int half = 0; half < 2; ++half) {
      if (s == 0 && half == 0 && skip_first_half) continue;
      par_for_spans(
          "mg_smooth", lv.spans, KOKKOS_LAMBDA(const int j, const int i) { smooth_at(L, j, i); },
          half_sweep_colour(half, red_first));
    }
}

// The V-cycle from level lv[0] down to the coarsest, lv[count − 1], in one
// team kernel (par_team): on a device one launch instead of ≈ 11 per level,
// for the levels too small to fill it (Options::fuse_coarse_levels). Each
// loop is the one a level's kernel runs, over the same points, ended by a
// barrier, so the values are those of the cycle run level by level with the
// coarsest level's dense inverse.
template <class T>
struct FusedCycle {
  CycleLevel<T> lv[kMaxFusedLevels];
  int count = 0;
  int pre_smooth = 2, post_smooth = 2;
  Kokkos::View<Real**, Layout, MemSpace> inverse;  // of the coarsest level

  KOKKOS_INLINE_FUNCTION void smooth(const TeamMember& t, const CycleLevel<T>& L, int sweeps,
                                     bool red_first, bool skip_first_half) const {
    for (int s = 0; s < sweeps; ++s)
      for (int half = 0; half < 2; ++half) {
        if (s == 0 && half == 0 && skip_first_half) continue;
        team_for_spans(
            t, L.spans, [&](const int j, const int i) { smooth_at(L, j, i); },
            half_sweep_colour(half, red_first));
      }
  }

  KOKKOS_INLINE_FUNCTION void operator()(const TeamMember& t) const {
    for (int l = 0; l + 1 < count; ++l) {
      const CycleLevel<T>& L = lv[l];
      if (pre_smooth > 0) {
        team_for_2d(t, 0, L.nz + 1, 0, L.nx + 1,
                    [&](const int j, const int i) { first_sweep_at(L, j, i); });
        smooth(t, L, pre_smooth, true, /*skip_first_half=*/true);
      } else {
        team_for_2d(t, 0, L.nz + 1, 0, L.nx + 1, [&](const int j, const int i) { L.x(j, i) = 0; });
      }
      team_for_spans(t, L.spans, [&](const int j, const int i) {
        L.r(j, i) = L.b(j, i) - apply_at(L.diag, L.cx, L.cz, L.x, j, i);
      });
      const CycleLevel<T>& C = lv[l + 1];
      team_for_spans(t, C.spans, [&](const int J, const int I) { restrict_at(L, C, J, I); });
    }
    const CycleLevel<T>& Z = lv[count - 1];
    team_for_2d(t, 1, Z.nz, 1, Z.nx, [&](const int j, const int i) { dense_solve_at(inverse, Z, j, i); });
    for (int l = count - 2; l >= 0; --l) {
      const CycleLevel<T>& L = lv[l];
      const CycleLevel<T>& C = lv[l + 1];
      team_for_spans(t, L.spans, [&](const int j, const int i) { prolong_at(L, C, j, i); });
      smooth(t, L, post_smooth, false, false);
    }
  }
};

template <class T>
void cycle(std::vector<LevelArrays<T>>& levels, int l, const Multigrid::Options& opt,
           CoarseSolver& coarse, int fused_from) {
  LevelArrays<T>& lv = levels[l];
  if (l + 1 == static_cast<int>(levels.size())) {
    coarse.solve(lv);
    return;
  }
  if (l == fused_from) {
    FusedCycle<T> f;
    f.count = static_cast<int>(levels.size()) - l;
    for (int k = 0; k < f.count; ++k) f.lv[k] = cycle_level(levels[l + k]);
    f.pre_smooth = opt.pre_smooth, f.post_smooth = opt.post_smooth;
    f.inverse = coarse.inverse();
    par_team("mg_fused_cycle", f);
    return;
  }
  if (opt.pre_smooth > 0) {
    first_sweep(lv);
    smooth(lv, opt.pre_smooth, true, /*skip_first_half=*/true);
  } else {
    fill_2d(lv.x, 0);
  }
  residual(lv, lv.b, lv.x, lv.r);
  LevelArrays<T>& c = levels[l + 1];
  {
    const CycleLevel<T> F = cycle_level(lv), C = cycle_level(c);
    par_for_spans(
        "mg_restrict", c.spans,
        KOKKOS_LAMBDA(const int J, const int I) { restrict_at(F, C, J, I); });
  }
  cycle(levels, l + 1, opt, coarse, fused_from);
  {
    const CycleLevel<T> F = cycle_level(lv), C = cycle_level(c);
    par_for_spans(
        "mg_prolong", lv.spans, KOKKOS_LAMBDA(const int j, const int i) { prolong_at(F, C, j, i); });
  }
  smooth(lv, opt.post_smooth, false, false);
}

// out = in over the whole arrays (a scalar conversion).
template <class A, class B>
void convert(const A& in, const B& out) {
  using T = typename B::value_type;
  par_for_2d(
      "mg_convert", 0, int(in.extent(0)) - 1, 0, int(in.extent(1)) - 1,
      KOKKOS_LAMBDA(const int j, const int i) { out(j, i) = T(in(j, i)); });
}

}  // namespace mg_cycle

void Multigrid::make_float_levels() {
  if (opt_.precision != Precision::Float) return;
  for (const MGLevel& lv : levels_) {
    LevelArrays<float> f;
    f.nx = lv.nx, f.nz = lv.nz;
    auto make = [&](const char* name) { return DevArray2D<float>(std::string(name), lv.nz + 2, lv.nx + 2); };
    f.diag = make("mgf_diag"), f.cx = make("mgf_cx"), f.cz = make("mgf_cz");
    f.inv_total = make("mgf_inv_total"), f.x = make("mgf_x"), f.b = make("mgf_b");
    f.r = make("mgf_r"), f.w_x = make("mgf_w_x"), f.w_z = make("mgf_w_z"), f.w_xz = make("mgf_w_xz");
    f.spans = lv.spans;  // the same view: updated with the double levels'
    float_levels_.push_back(f);
  }
}

void Multigrid::convert_operators() {
  for (size_t l = 0; l < float_levels_.size(); ++l) {
    const MGLevel& d = levels_[l];
    const LevelArrays<float>& f = float_levels_[l];
    mg_cycle::convert(d.diag, f.diag);
    mg_cycle::convert(d.cx, f.cx);
    mg_cycle::convert(d.cz, f.cz);
    mg_cycle::convert(d.inv_total, f.inv_total);
    mg_cycle::convert(d.w_x, f.w_x);
    mg_cycle::convert(d.w_z, f.w_z);
    mg_cycle::convert(d.w_xz, f.w_xz);
  }
}

void Multigrid::vcycle(const RealArray2D& b, const RealArray2D& x) {
  if (opt_.precision == Precision::Float) {
    // b in, the cycle in float, x out (x's ghost layer comes back 0).
    LevelArrays<float>& f = float_levels_[0];
    mg_cycle::convert(b, f.b);
    mg_cycle::cycle(float_levels_, 0, opt_, *coarse_, fused_from_);
    mg_cycle::convert(f.x, x);
    return;
  }
  // The fine level works on the caller's arrays directly (b read, x
  // written): no copy in or out. They must be distinct and of the level's
  // layout.
  MGLevel& f = levels_[0];
  const RealArray2D own_b = f.b, own_x = f.x;
  f.b = b, f.x = x;
  mg_cycle::cycle(levels_, 0, opt_, *coarse_, fused_from_);
  f.b = own_b, f.x = own_x;
}

}  // namespace drumseg
