// The process runtime (core/runtime.cpp): every host thread flushes subnormal
// results to zero, so decaying values never fall onto the slow subnormal path;
// the fixed order of the sums of core/parallel.hpp; and the durable file
// replacement of core/io/files.cpp.
#include <gtest/gtest.h>

#include <cmath>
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

// par_sum_2d adds each row in i order from 0, then the rows in j order, on the
// serial path (at most kSerialLoopPoints points, host backends) and the
// parallel one alike. Terms of ±1e16 among ones make the sum depend on the
// order: both paths give the host sum in that order, which the reverse order
// misses.
TEST(Parallel, SumsAddTheRowsInOrderOnTheSerialAndTheParallelPath) {
  using namespace drumseg;
  for (const int n : {40, 120}) {  // 1 600 points (serial on the host), 14 400 (parallel)
    RealArray2D a("a", n + 2, n + 2);
    auto h = Kokkos::create_mirror_view(a);
    for (int j = 0; j < n + 2; ++j)
      for (int i = 0; i < n + 2; ++i)
        h(j, i) = (7 * j + 3 * i) % 11 == 0 ? ((j + i) % 2 ? 1e16 : -1e16) : 1 + 0.25 * (i % 3);
    Kokkos::deep_copy(a, h);
    double want = 0, reverse = 0;
    for (int j = 1; j <= n; ++j) {
      double row = 0;
      for (int i = 1; i <= n; ++i) row += h(j, i);
      want += row;
    }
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
    RealArray2D a("a", n + 2, n + 2);
    auto h = Kokkos::create_mirror_view(a);
    for (int j = 0; j < n + 2; ++j)
      for (int i = 0; i < n + 2; ++i)
        h(j, i) = (7 * j + 3 * i) % 11 == 0 ? ((j + i) % 2 ? 1e16 : -1e16) : 1 + 0.25 * (i % 3);
    Kokkos::deep_copy(a, h);
    Kokkos::View<double*, MemSpace> out("out", 5);
    const long loops0 = profile().loops, reads0 = profile().host_reads;
    for (int c = 0; c < 5; ++c) par_sum_2d_to("sum_to", 1, n - c, 1, n, SumOfView{a}, out, c);
    EXPECT_EQ(profile().loops - loops0, 5);
    EXPECT_EQ(profile().host_reads - reads0, 0);
    auto got = Kokkos::create_mirror_view_and_copy(HostSpace(), out);
    for (int c = 0; c < 5; ++c) {
      double want = 0;
      for (int j = 1; j <= n - c; ++j) {
        double row = 0;
        for (int i = 1; i <= n; ++i) row += h(j, i);
        want += row;
      }
      EXPECT_EQ(got(c), want) << "n = " << n << ", call " << c;
    }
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
