// The process runtime (core/runtime.cpp): every host thread flushes subnormal
// results to zero, so decaying values never fall onto the slow subnormal path;
// the fixed order of the sums of core/parallel.hpp; and the durable file
// replacement of core/io/files.cpp.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>
#include <vector>
#include <unistd.h>

#include <Kokkos_Core.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "error.hpp"
#include "files.hpp"
#include "parallel.hpp"

namespace {

// Products of size ~1e-320 (subnormal without the flush) on the host threads,
// the work handed out dynamically so that every thread takes some; returns
// how many came out nonzero.
int subnormal_products(int n) {
  using Host = Kokkos::DefaultHostExecutionSpace;
  int nonzero = 0;
  Kokkos::parallel_reduce(
      "subnormal_products", Kokkos::RangePolicy<Host, Kokkos::Schedule<Kokkos::Dynamic>>(0, n),
      [=](int k, int& acc) {
        const double a = 1e-200 * (1 + 1e-3 * (k % 7));  // a run-time value
        acc += a * 1e-120 != 0 ? 1 : 0;
      },
      nonzero);
  return nonzero;
}

}  // namespace

// A functor, not a lambda: CUDA does not take extended lambdas in tests.
struct SumOfView {
  drumseg::RealArray2D a;
  KOKKOS_INLINE_FUNCTION void operator()(int j, int i, double& acc) const { acc += a(j, i); }
};

TEST(Runtime, HostThreadsFlushSubnormalsToZero) {
  const int n = 1 << 20, nonzero = subnormal_products(n);
  std::printf("subnormal products: %d of %d nonzero on %d host threads\n", nonzero, n,
              Kokkos::DefaultHostExecutionSpace().concurrency());
  EXPECT_EQ(nonzero, 0);
}

// An (n + 2)² array whose sum depends on the order of the additions (terms
// of ±1e16 among ones), and its host copy h.
drumseg::RealArray2D order_exposing(int n, drumseg::RealArray2D::HostMirror& h) {
  drumseg::RealArray2D a("a", n + 2, n + 2);
  h = Kokkos::create_mirror_view(a);
  for (int j = 0; j < n + 2; ++j)
    for (int i = 0; i < n + 2; ++i)
      h(j, i) = (7 * j + 3 * i) % 11 == 0 ? ((j + i) % 2 ? 1e16 : -1e16) : 1 + 0.25 * (i % 3);
  Kokkos::deep_copy(a, h);
  return a;
}
// Σ_j (Σ_i h(j, i)) over the rows 1 .. rows, each from first(j) to last(j) in
// i order, then the rows in order: the loop layer's order of summation.
template <class First, class Last>
double rows_in_order(const drumseg::RealArray2D::HostMirror& h, int rows, const First& first,
                     const Last& last) {
  double want = 0;
  for (int j = 1; j <= rows; ++j) {
    double row = 0;
    for (int i = first(j); i <= last(j); ++i) row += h(j, i);
    want += row;
  }
  return want;
}

// par_sum_2d adds each row in i order from 0, then the rows in j order, on the
// serial path (at most kSerialLoopPoints points, host backends) and the
// parallel one alike. Terms of ±1e16 among ones make the sum depend on the
// order: both paths give the host sum in that order, which the reverse order
// misses.
TEST(Parallel, SumsAddTheRowsInOrderOnTheSerialAndTheParallelPath) {
  using namespace drumseg;
  for (const int n : {40, 120}) {  // 1 600 points (serial on the host), 14 400 (parallel)
    RealArray2D::HostMirror h;
    const RealArray2D a = order_exposing(n, h);
    const double want = rows_in_order(h, n, [](int) { return 1; }, [&](int) { return n; });
    double reverse = 0;
    for (int j = n; j >= 1; --j)
      for (int i = n; i >= 1; --i) reverse += h(j, i);
    double got = -1;
    par_sum_2d("sum_order", 1, n, 1, n, SumOfView{a}, got);
    std::printf("n = %d (%s): sum %.17g, reverse order %.17g\n", n,
                runs_serially(1, n, 1, n) ? "serial" : "parallel", got, reverse);
    EXPECT_EQ(runs_serially(1, n, 1, n), kHostKernels && n * n <= kSerialLoopPoints);
    EXPECT_EQ(got, want);
    EXPECT_NE(reverse, want);  // the terms do expose the order
  }
}

// par_sum_2d_to leaves the same sum on the device, in the same order, as one
// loop without a host read-back; the thread that finishes the last row adds
// the rows, and its count is reset for the next call: five calls in a row on
// different ranges each give their own sum (a count left over would give none
// or a partial total).
TEST(Parallel, DeviceSumsAreOneLoopInRowOrderAndRepeat) {
  using namespace drumseg;
  for (const int n : {40, 120, 300}) {  // serial on the host, then parallel
    RealArray2D::HostMirror h;
    const RealArray2D a = order_exposing(n, h);
    Kokkos::View<double*, MemSpace> out("out", 5);
    const long loops0 = profile().loops, reads0 = profile().host_reads;
    for (int c = 0; c < 5; ++c) par_sum_2d_to("sum_to", 1, n - c, 1, n, SumOfView{a}, out, c);
    EXPECT_EQ(profile().loops - loops0, 5);
    EXPECT_EQ(profile().host_reads - reads0, 0);
    auto got = Kokkos::create_mirror_view_and_copy(HostSpace(), out);
    for (int c = 0; c < 5; ++c) {
      const double want = rows_in_order(h, n - c, [](int) { return 1; }, [&](int) { return n; });
      EXPECT_EQ(got(c), want) << "n = " << n << ", call " << c;
    }
  }
}

// Row spans (core/parallel.hpp): row_spans finds each row's first and last
// open point of a mask; par_for_spans visits every point between them once
// (with a colour, only those with (i + j) mod 2 = colour) and nothing else;
// par_for_spans_where only where its test holds; span_union with grow = 1
// covers every open point of both masks and its neighbours; par_sum_spans_to
// adds in the rows' i order, then the rows in order. A disk-like mask (rows
// of very different lengths, one row empty) on the serial and the parallel
// path.
struct MaskOpen {
  Kokkos::View<int**, drumseg::MemSpace> m;
  KOKKOS_INLINE_FUNCTION bool operator()(int j, int i) const { return m(j, i) != 0; }
};
void visit_spans(const drumseg::RowSpans& s, const Kokkos::View<int**, drumseg::MemSpace>& hits,
                 int colour) {
  drumseg::par_for_spans(
      "visit", s, KOKKOS_LAMBDA(int j, int i) { hits(j, i) += 1; }, colour);
}
void visit_where(const drumseg::RowSpans& s, const Kokkos::View<int**, drumseg::MemSpace>& hits,
                 const Kokkos::View<int**, drumseg::MemSpace>& mask) {
  drumseg::par_for_spans_where(
      "visit_where", s, KOKKOS_LAMBDA(int j, int i) { return mask(j, i) == 2; },
      KOKKOS_LAMBDA(int j, int i) { hits(j, i) += 1; });
}

TEST(Parallel, RowSpansVisitTheOpenExtentOfEachRowOnce) {
  using namespace drumseg;
  for (const int n : {30, 200}) {
    Kokkos::View<int**, MemSpace> mask("mask", n + 2, n + 2), mask2("mask2", n + 2, n + 2);
    auto hm = Kokkos::create_mirror_view(mask), hm2 = Kokkos::create_mirror_view(mask2);
    const double c = 0.5 * (n + 1), rad = 0.4 * n;
    for (int j = 0; j < n + 2; ++j)
      for (int i = 0; i < n + 2; ++i) {
        const bool in = (j - c) * (j - c) + (i - c) * (i - c) < rad * rad && j != int(c);
        hm(j, i) = in ? ((i + 2 * j) % 5 == 0 ? 2 : 1) : 0;
        hm2(j, i) = (j == int(c) && i == 3) ? 1 : 0;  // one point in the empty row
      }
    Kokkos::deep_copy(mask, hm);
    Kokkos::deep_copy(mask2, hm2);
    const RowSpans s = row_spans("spans", 1, n, 1, n, MaskOpen{mask});
    const RowSpans s2 = row_spans("spans2", 1, n, 1, n, MaskOpen{mask2});
    const RowSpans u = span_union("union", s, s2, 1, 1, n, 1, n);
    auto hs = Kokkos::create_mirror_view_and_copy(HostSpace(), s.span);
    auto hu = Kokkos::create_mirror_view_and_copy(HostSpace(), u.span);
    long points = 0;
    for (int j = 1; j <= n; ++j) {
      int lo = n + 1, hi = 0;
      for (int i = 1; i <= n; ++i)
        if (hm(j, i)) lo = std::min(lo, i), hi = std::max(hi, i);
      EXPECT_EQ(hs(j - 1, 0), lo) << j;
      EXPECT_EQ(hs(j - 1, 1), hi) << j;
      if (lo <= hi) points += hi - lo + 1;
      // The union grown by one covers every open point's 3 × 3 neighbourhood.
      for (int dj = -1; dj <= 1; ++dj)
        for (int i = 1; i <= n; ++i) {
          const int jj = j + dj;
          if (jj < 1 || jj > n || !(hm(jj, i) || hm2(jj, i))) continue;
          for (int di = -1; di <= 1; ++di)
            if (i + di >= 1 && i + di <= n) {
              EXPECT_LE(hu(j - 1, 0), i + di) << j;
              EXPECT_GE(hu(j - 1, 1), i + di) << j;
            }
        }
    }
    EXPECT_GT(points, n * n / 3);
    for (const int colour : {-1, 0, 1}) {
      Kokkos::View<int**, MemSpace> hits("hits", n + 2, n + 2);
      visit_spans(s, hits, colour);
      auto hh = Kokkos::create_mirror_view_and_copy(HostSpace(), hits);
      for (int j = 0; j < n + 2; ++j)
        for (int i = 0; i < n + 2; ++i) {
          const bool inside = j >= 1 && j <= n && i >= hs(std::max(0, j - 1), 0) &&
                              i <= hs(std::max(0, j - 1), 1) && j - 1 < n;
          const bool want = inside && (colour < 0 || ((i + j) & 1) == colour);
          EXPECT_EQ(hh(j, i), want ? 1 : 0) << "colour " << colour << " at " << j << ", " << i;
        }
    }
    Kokkos::View<int**, MemSpace> hits("hits_where", n + 2, n + 2);
    visit_where(s, hits, mask);
    auto hh = Kokkos::create_mirror_view_and_copy(HostSpace(), hits);
    for (int j = 0; j < n + 2; ++j)
      for (int i = 0; i < n + 2; ++i) EXPECT_EQ(hh(j, i), hm(j, i) == 2 ? 1 : 0) << j << ", " << i;
    // The sum over the spans, in order, of values that expose the order.
    RealArray2D::HostMirror ha;
    const RealArray2D a = order_exposing(n, ha);
    const double want = rows_in_order(
        ha, n, [&](int j) { return hs(j - 1, 0); }, [&](int j) { return hs(j - 1, 1); });
    Kokkos::View<double*, MemSpace> out("out", 1);
    par_sum_spans_to("sum_spans", s, SumOfView{a}, out, 0);
    auto ho = Kokkos::create_mirror_view_and_copy(HostSpace(), out);
    EXPECT_EQ(ho(0), want);
  }
}

// par_max_2d / par_min_2d find the extreme value and where none applies keep
// the given initial value; par_for_1d visits every index of [kb, ke] once; a
// loop and a reduction each count as one loop, the reduction also as one host
// read-back (core/profiling.hpp), on the serial and the parallel path alike.
struct ValueAt {
  drumseg::RealArray2D a;
  KOKKOS_INLINE_FUNCTION void operator()(int j, int i, double& acc) const {
    acc = a(j, i) > acc ? a(j, i) : acc;
  }
};
struct NegValueAt {
  drumseg::RealArray2D a;
  KOKKOS_INLINE_FUNCTION void operator()(int j, int i, double& acc) const {
    acc = -a(j, i) < acc ? -a(j, i) : acc;
  }
};
// hits(k) += 1 for k in [kb, ke] through par_for_1d (a free function: CUDA
// takes no device lambda in a test body).
void count_hits(const Kokkos::View<int*, drumseg::MemSpace>& hits, int kb, int ke) {
  drumseg::par_for_1d("hits", kb, ke, KOKKOS_LAMBDA(int k) { hits(k) += 1; });
}

TEST(Parallel, MinMaxAndOneDimensionalLoopsCoverTheRangeAndAreCounted) {
  using namespace drumseg;
  for (const int n : {40, 120}) {
    RealArray2D a("a", n + 2, n + 2);
    auto h = Kokkos::create_mirror_view(a);
    for (int j = 0; j < n + 2; ++j)
      for (int i = 0; i < n + 2; ++i) h(j, i) = std::sin(0.37 * j + 1.3 * i) * (j + 1);
    h(0, 0) = 1e9;  // outside the range: must not be seen
    Kokkos::deep_copy(a, h);
    double want = -1e300;
    for (int j = 1; j <= n; ++j)
      for (int i = 1; i <= n; ++i) want = std::max(want, h(j, i));
    const long loops0 = profile().loops, reads0 = profile().host_reads;
    double mx = 0, mn = 0, none = 0;
    par_max_2d("max", 1, n, 1, n, ValueAt{a}, mx, -1e300);
    par_min_2d("min", 1, n, 1, n, NegValueAt{a}, mn, 1e300);
    par_max_2d("max_empty", 1, 0, 1, n, ValueAt{a}, none, -7.0);
    EXPECT_EQ(mx, want);
    EXPECT_EQ(mn, -want);
    EXPECT_EQ(none, -7.0);
    EXPECT_EQ(profile().loops - loops0, 2);  // the empty range launches nothing
    EXPECT_EQ(profile().host_reads - reads0, 2);
    Kokkos::View<int*, MemSpace> hits("hits", 5 * n);
    count_hits(hits, 3, 5 * n - 2);
    auto hh = Kokkos::create_mirror_view_and_copy(HostSpace(), hits);
    for (int k = 0; k < 5 * n; ++k) EXPECT_EQ(hh(k), (k >= 3 && k <= 5 * n - 2) ? 1 : 0) << k;
    EXPECT_EQ(profile().loops - loops0, 3);
  }
}

// hits(k) += 1 for k in [0, n), the first quarter of the rows slow.
void count_uneven_hits(const Kokkos::View<int*, drumseg::MemSpace>& hits, int n) {
  drumseg::par_for_1d("uneven", 0, n - 1, KOKKOS_LAMBDA(int k) {
    double x = k;
    for (int m = 0; m < (k < n / 4 ? 20000 : 10); ++m) x = std::sqrt(x + m);
    if (x > 0) Kokkos::atomic_add(&hits(k), 1);
  });
}

// The host threads' row shares (core/parallel.hpp, detail::host_rows): taking
// parts from the front (the owner, a quarter of what is left) and the back
// (another thread, half of it) hands out every row of a share exactly once.
// Then a loop whose first rows are slow, so that the other threads take
// from the first thread's share: every row still runs once.
TEST(Parallel, RowSharesHandOutEveryRowOnceAlsoWhenThreadsTakeFromEachOther) {
  using namespace drumseg;
  for (const int n : {1, 2, 7, 64, 225, 1000}) {
    detail::RowShare share;
    share.range.store(detail::pack_rows(5, uint32_t(5 + n)));
    std::vector<int> taken(size_t(n) + 10, 0);
    int lo = 0, hi = 0, parts = 0;
    for (bool front = true; detail::take_rows(share, front, front ? 4 : 2, lo, hi);
         front = !front, ++parts) {
      ASSERT_LT(lo, hi);
      for (int k = lo; k < hi; ++k) taken[size_t(k)] += 1;
    }
    for (int k = 0; k < n + 10; ++k) EXPECT_EQ(taken[size_t(k)], (k >= 5 && k < 5 + n) ? 1 : 0) << n;
    EXPECT_LE(parts, n);
  }
  const int n = 400;
  Kokkos::View<int*, MemSpace> hits("hits", n);
  for (int round = 0; round < 20; ++round) count_uneven_hits(hits, n);
  auto hh = Kokkos::create_mirror_view_and_copy(HostSpace(), hits);
  for (int k = 0; k < n; ++k) EXPECT_EQ(hh(k), 20) << k;
}

// Bands of cells (par_for_near, host threads): the where-form with no band
// visits every point of the spans once and marks where its test held, with
// the widened rows of the marks; then each radius 0 … 3 around those marks
// visits exactly the points of the spans within that many rows and columns
// of a mark, once. The marks sit at the words' edges (columns 63, 64, 127,
// 128) among others, on rows of 190 cells (three words), and in the first
// and last rows. (Free functions: CUDA takes no device lambda in a test body.)
void near_mark(const drumseg::RowSpans& s, const Kokkos::View<int**, drumseg::MemSpace>& pattern,
               const Kokkos::View<int**, drumseg::MemSpace>& tested,
               const Kokkos::View<int**, drumseg::MemSpace>& worked,
               const drumseg::CellBits& marked) {
  drumseg::par_for_near(
      "near_mark", s, nullptr, 0,
      KOKKOS_LAMBDA(int j, int i) {
        tested(j, i) += 1;
        return pattern(j, i) != 0;
      },
      KOKKOS_LAMBDA(int j, int i) { worked(j, i) += 1; }, &marked);
}
void near_visit(const drumseg::RowSpans& s, const drumseg::CellBits& near, int radius,
                const Kokkos::View<int**, drumseg::MemSpace>& hits) {
  drumseg::par_for_near(
      "near_visit", s, &near, radius, KOKKOS_LAMBDA(int j, int i) { hits(j, i) += 1; });
}

TEST(Parallel, NearBandsVisitThePointsWithinTheRadiusOfTheMarksOnce) {
  using namespace drumseg;
  if constexpr (!kHostKernels) GTEST_SKIP() << "bands are visited on host threads only";
  const int nz = 40, nx = 192;  // spans: rows 1 … 38, columns 1 … 190 (less in some rows)
  Kokkos::View<int**, MemSpace> open("open", nz, nx), pattern("pattern", nz, nx);
  auto ho = Kokkos::create_mirror_view(open), hp = Kokkos::create_mirror_view(pattern);
  for (int j = 0; j < nz; ++j)
    for (int i = 0; i < nx; ++i) {
      ho(j, i) = (j % 7 == 3) ? (i >= 20 && i <= 150) : 1;
      const bool edge = (i == 63 || i == 64 || i == 127 || i == 128) && j % 5 == 0;
      hp(j, i) = edge || (j * 131 + i * 71) % 97 == 0 || (j == 1 && i == 1) || (j == 38 && i == 190);
    }
  Kokkos::deep_copy(open, ho);
  Kokkos::deep_copy(pattern, hp);
  const RowSpans s = row_spans("near_spans", 1, nz - 2, 1, nx - 2, MaskOpen{open});
  auto hs = Kokkos::create_mirror_view_and_copy(HostSpace(), s.span);
  auto in_spans = [&](int j, int i) {
    return j >= 1 && j <= nz - 2 && i >= hs(j - 1, 0) && i <= hs(j - 1, 1);
  };
  Kokkos::View<int**, MemSpace> tested("tested", nz, nx), worked("worked", nz, nx);
  CellBits marks("near_marks", nz, nx);
  ASSERT_TRUE(marks.usable());
  near_mark(s, pattern, tested, worked, marks);
  auto ht = Kokkos::create_mirror_view_and_copy(HostSpace(), tested);
  auto hw = Kokkos::create_mirror_view_and_copy(HostSpace(), worked);
  long n_marks = 0;
  for (int j = 0; j < nz; ++j)
    for (int i = 0; i < nx; ++i) {
      const bool in = in_spans(j, i), mark = in && hp(j, i);
      EXPECT_EQ(ht(j, i), in ? 1 : 0) << j << ", " << i;
      EXPECT_EQ(hw(j, i), mark ? 1 : 0) << j << ", " << i;
      EXPECT_EQ(marks.has(j, i), mark) << j << ", " << i;
      n_marks += mark;
      for (int d = 1; d <= CellBits::kMaxRadius; ++d) {  // the widened rows
        bool near = false;
        for (int di = -d; di <= d; ++di)
          near = near || (i + di >= 0 && i + di < nx && marks.has(j, i + di));
        EXPECT_EQ(((marks.words(d, j, i >> 6) >> (i & 63)) & 1) != 0, near) << d << ": " << j << ", " << i;
      }
    }
  EXPECT_GT(n_marks, 60);
  long n_spans = 0, last = 0;
  for (int j = 0; j < nz; ++j)
    for (int i = 0; i < nx; ++i) n_spans += in_spans(j, i);
  for (int r = 0; r <= CellBits::kMaxRadius; ++r) {
    Kokkos::View<int**, MemSpace> hits("near_hits", nz, nx);
    near_visit(s, marks, r, hits);
    auto hh = Kokkos::create_mirror_view_and_copy(HostSpace(), hits);
    long visited = 0;
    for (int j = 0; j < nz; ++j)
      for (int i = 0; i < nx; ++i) {
        bool near = false;
        for (int dj = -r; dj <= r; ++dj)
          for (int di = -r; di <= r; ++di) {
            const int jj = j + dj, ii = i + di;
            near = near || (jj >= 0 && jj < nz && ii >= 0 && ii < nx && marks.has(jj, ii));
          }
        const bool want = in_spans(j, i) && near;
        EXPECT_EQ(hh(j, i), want ? 1 : 0) << "radius " << r << " at " << j << ", " << i;
        visited += hh(j, i);
      }
    if (r == 0) {
      EXPECT_EQ(visited, n_marks);
    }
    EXPECT_LT(visited, n_spans) << r;  // a band, not all the points
    EXPECT_GT(visited, last) << r;
    last = visited;
  }
}

// commit_file (core/io/files.cpp): the temporary file replaces the real one whole
// and is gone; a missing temporary is an error naming it, and the real file is
// left as it was.
TEST(Files, CommitFileReplacesTheTargetOrFailsLeavingIt) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("drumseg_commit_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string path = (dir / "summary.json").string(), tmp = path + ".tmp";
  auto write = [](const std::string& p, const std::string& text) { std::ofstream(p) << text; };
  auto read = [](const std::string& p) {
    std::ifstream in(p);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  write(path, "old");
  write(tmp, "new contents");
  drumseg::commit_file(tmp, path);
  EXPECT_EQ(read(path), "new contents");
  EXPECT_FALSE(fs::exists(tmp));
  try {
    drumseg::commit_file(tmp, path);
    ADD_FAILURE() << "no error for a missing temporary file";
  } catch (const drumseg::RunError& e) {
    EXPECT_NE(std::string(e.what()).find(tmp), std::string::npos) << e.what();
  }
  EXPECT_EQ(read(path), "new contents");
  fs::remove_all(dir);
}

// The host pool of the loop layer (core/host_pool.hpp, host backends): every
// row of every loop runs once and has run when the loop returns, also when
// the first loop after a pause finds the workers asleep (in those loops and
// the first one the caller's first row waits, up to 10 s, until another
// thread has run a row: the workers wake and join); a loop whose caller
// throws ends cleanly; a loop started in a loop's row runs all its rows on
// that thread; the pool's threads flush
// subnormals to zero as the caller does. (A template, so that a device build
// compiles no host loop here.)
template <bool Host = drumseg::kHostKernels>
void check_host_pool() {
  if constexpr (Host) {
    using namespace drumseg;
    const auto& pool = detail::HostPool::get(int(ExecSpace().concurrency()));
    const bool workers = pool.threads() > 1;
    const int n = 20000;
    std::vector<int> hits(n, 0), nonzero(n, 1);
    const auto caller = std::this_thread::get_id();
    std::atomic<int> off_caller{0};
    std::atomic<bool> waited{false};
    // Until done() holds, at most 10 s.
    const auto wait_until = [](const auto& done) {
      const auto t0 = std::chrono::steady_clock::now();
      while (!done() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10))
        std::this_thread::yield();
    };
    // Run by the caller's first row of a loop that must see a worker.
    const auto wait_for_a_worker = [&] {
      if (!waited.exchange(true)) wait_until([&] { return off_caller.load() > 0; });
    };
    for (int round = 1; round <= 120; ++round) {
      const bool must_join = workers && (round == 1 || round % 40 == 0);
      if (round % 40 == 0)  // longer than the workers spin: they sleep
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      off_caller = 0, waited = false;
      detail::host_rows("pool_rows", 0, n - 1, [&](const int k) {
        hits[size_t(k)] += 1;
        if (std::this_thread::get_id() != caller)
          off_caller.fetch_add(1);
        else if (must_join)
          wait_for_a_worker();
      });
      int wrong = 0;
      for (int k = 0; k < n; ++k) wrong += hits[size_t(k)] != round;
      ASSERT_EQ(wrong, 0) << "round " << round;
      if (must_join) {
        EXPECT_GT(off_caller.load(), 0) << "round " << round;
      }
    }
    std::printf("host pool: %d threads, %s\n", pool.threads(),
                pool.enabled() ? "on" : "off (DRUMSEG_HOST_POOL)");

    // A row of the caller's that throws once a worker is in the loop: the
    // exception leaves the loop only after that worker has left it (no row
    // runs afterwards), and the next loop runs every row once. (Only with
    // the pool: an OpenMP region cannot pass an exception on.)
    if (pool.enabled() && workers) {
      const int m = 2000;
      std::atomic<int> late{0};
      bool threw = false;
      try {
        detail::host_rows("pool_throw", 0, m - 1, [&](const int k) {
          if (std::this_thread::get_id() != caller) {
            const auto t0 = std::chrono::steady_clock::now();
            while (std::chrono::steady_clock::now() - t0 < std::chrono::microseconds(20)) {
            }
            late.fetch_add(1);
          } else if (k == 7) {
            wait_until([&] { return late.load() > 0; });
            throw std::runtime_error("row 7");
          }
        });
      } catch (const std::runtime_error&) {
        threw = true;
      }
      const int at_throw = late.load();
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      EXPECT_TRUE(threw);
      EXPECT_GT(at_throw, 0);
      EXPECT_EQ(late.load(), at_throw) << "rows ran after the loop had thrown";
      std::vector<int> again(n, 0);
      detail::host_rows("pool_after_throw", 0, n - 1, [&](const int k) { again[size_t(k)] += 1; });
      int wrong = 0;
      for (int k = 0; k < n; ++k) wrong += again[size_t(k)] != 1;
      EXPECT_EQ(wrong, 0);
    }

    std::vector<int> inner(64 * 100, 0);
    detail::host_rows("outer", 0, 63, [&](const int a) {
      detail::host_rows("inner", 0, 99, [&](const int b) { inner[size_t(a * 100 + b)] += 1; });
    });
    for (int k = 0; k < 6400; ++k) EXPECT_EQ(inner[size_t(k)], 1) << k;

    off_caller = 0, waited = false;
    detail::host_rows("pool_subnormals", 0, n - 1, [&](const int k) {
      volatile double a = 1e-200 * (1 + 1e-3 * (k % 7));  // a run-time value
      nonzero[size_t(k)] = a * 1e-120 != 0;
      if (std::this_thread::get_id() != caller)
        off_caller.fetch_add(1);
      else if (workers)
        wait_for_a_worker();
    });
    int count = 0;
    for (int k = 0; k < n; ++k) count += nonzero[size_t(k)];
    EXPECT_EQ(count, 0);
    if (workers) {
      EXPECT_GT(off_caller.load(), 0);
    }
  }
}

TEST(Parallel, HostPoolRunsEveryRowOnceAlsoAfterItsThreadsSleptAndInNestedLoops) {
  check_host_pool();
}
