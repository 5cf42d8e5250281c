// The process runtime (core/runtime.cpp): every host thread flushes subnormal
// results to zero, so decaying values never fall onto the slow subnormal path;
// and the durable file replacement of core/files.cpp.
#include <gtest/gtest.h>
#include <unistd.h>

#include <Kokkos_Core.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "error.hpp"
#include "files.hpp"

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

TEST(Runtime, HostThreadsFlushSubnormalsToZero) {
  const int n = 1 << 20, nonzero = subnormal_products(n);
  std::printf("subnormal products: %d of %d nonzero on %d host threads\n", nonzero, n,
              Kokkos::DefaultHostExecutionSpace().concurrency());
  EXPECT_EQ(nonzero, 0);
}

// commit_file (core/files.cpp): the temporary file replaces the real one whole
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
