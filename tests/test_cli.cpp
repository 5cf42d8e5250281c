// The executable's contract: exit status 0 / 2 / 1 and messages naming the
// offending key, for a table of invalid configurations and arguments.
#include <Kokkos_Macros.hpp>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace fs = std::filesystem;

namespace {

struct Result {
  int status;
  std::string output;
};

Result run(const std::string& args) {
  const std::string cmd = std::string(DRUMSEG_BINARY) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int st = pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

fs::path scratch() {
  const fs::path d = fs::temp_directory_path() / ("drumseg_cli_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string write_config(const fs::path& dir, const std::string& name, const std::string& text) {
  const fs::path f = dir / name;
  std::ofstream(f) << text;
  return f.string();
}

}  // namespace

TEST(Cli, InvalidConfigurationsExitTwoNamingTheKey) {
  struct Case {
    const char* toml;
    const char* extra_args;  // e.g. --set overrides
    const char* key;
  };
  const Case cases[] = {
      {"[drum]\nfill = 1.2\n", "", "drum.fill"},
      {"[drum]\nfill = 0\n", "", "drum.fill"},
      {"[drum]\nfil = 0.7\n", "", "drum.fill"},  // named as the suggestion
      {"[drum]\nshape = \"hexagon\"\n", "", "drum.shape"},
      {"[mixture]\ndiameters = [0.35e-3, -0.7e-3]\n", "", "mixture.diameters"},
      {"[mixture]\ndiameters = [0.7e-3, 0.35e-3]\n", "", "mixture.diameters"},
      {"[mixture]\nfractions = [0.6, 0.6]\n", "", "mixture.fractions"},
      {"[mixture]\ndiameters = [1e-4, 2e-4, 3e-4]\n", "", "mixture.fractions"},
      {"[numerics]\ncells_across = 2.5\n", "", "numerics.cells_across"},
      {"[numerics]\neta_max = -1\n", "", "numerics.eta_max"},
      {"[run]\nend_time = -3\n", "", "run.end_time"},
      {"[sidewall]\nenabled = \"yes\"\n", "", "sidewall.enabled"},
      {"[rheology]\nmu_d = 0.3\n", "", "rheology.mu_d"},
      {"[drum]\nshape = \"vertices\"\nvertices = [[0,0],[1,0]]\n", "", "drum.vertices"},
      {"", "--set drum.fill=7", "drum.fill"},
      {"", "--set numerics.cell_across=64", "numerics.cells_across"},
      {"[output]\nsnapshot_interval = 0\n", "", "output.snapshot_interval"},
  };
  const fs::path dir = scratch();
  int k = 0;
  for (const auto& c : cases) {
    const std::string f = write_config(dir, "bad" + std::to_string(k++) + ".toml", c.toml);
    for (const char* cmd : {"check", "run"}) {
      const std::string out = std::string(cmd) == "run" ? " --out " + (dir / "out").string() : "";
      const Result r = run(std::string(cmd) + " " + f + " " + c.extra_args + out);
      EXPECT_EQ(r.status, 2) << cmd << " " << c.toml << c.extra_args << "\n" << r.output;
      EXPECT_NE(r.output.find(c.key), std::string::npos) << r.output;
      EXPECT_NE(r.output.find("error"), std::string::npos) << r.output;
    }
  }
  EXPECT_FALSE(fs::exists(dir / "out" / "config.toml")) << "a rejected run must write nothing";
  fs::remove_all(dir);
}

TEST(Cli, BadArgumentsExitTwo) {
  EXPECT_EQ(run("run").status, 2);                        // missing CONFIG
  EXPECT_EQ(run("frobnicate").status, 2);                 // unknown subcommand
  EXPECT_EQ(run("check /nonexistent/x.toml").status, 2);  // unreadable file
  const Result r = run("check " + std::string(DRUMSEG_SOURCE_DIR) +
                       "/configs/triangle_fill70_small50.toml --set drum.fill");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("section.key=value"), std::string::npos) << r.output;
}

TEST(Cli, VersionHelpAndCheckSucceed) {
  const Result v = run("--version");
  EXPECT_EQ(v.status, 0);
  // The Kokkos this build is compiled against (3.4.1 from tools/setup.sh, or
  // the user's own through Kokkos_ROOT).
  const std::string kokkos = "Kokkos " + std::to_string(KOKKOS_VERSION / 10000) + "." +
                             std::to_string(KOKKOS_VERSION / 100 % 100) + "." +
                             std::to_string(KOKKOS_VERSION % 100);
  EXPECT_NE(v.output.find(kokkos), std::string::npos) << kokkos << " in: " << v.output;
  EXPECT_NE(v.output.find("concurrency"), std::string::npos) << v.output;
  EXPECT_NE(v.output.find("host loops: "), std::string::npos) << v.output;
  EXPECT_EQ(run("--help").status, 0);
  const Result c =
      run("check " + std::string(DRUMSEG_SOURCE_DIR) + "/configs/triangle_fill70_small50.toml");
  EXPECT_EQ(c.status, 0) << c.output;
  EXPECT_NE(c.output.find("valid"), std::string::npos);
  const Result k = run("keys");
  EXPECT_EQ(k.status, 0);
  EXPECT_NE(k.output.find("numerics.eta_max"), std::string::npos);
}

// Every reference case of docs/physics.md §7 / issue 5 has its configuration, and every
// file under configs/ passes `drumseg check`.
TEST(Cli, EveryShippedConfigurationIsValid) {
  const fs::path dir = fs::path(DRUMSEG_SOURCE_DIR) / "configs";
  for (const char* name :
       {"triangle_fill70_small50", "triangle_fill70_small50_nowall", "triangle_fill30_small50",
        "triangle_fill50_small50", "triangle_fill80_small50", "triangle_fill70_small10",
        "triangle_fill70_small30", "triangle_fill70_small70", "triangle_fill70_small90",
        "triangle_fill70_tri30-40-30", "verify/shear_cell"})
    EXPECT_TRUE(fs::exists(dir / (std::string(name) + ".toml"))) << name;
  int checked = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.path().extension() != ".toml") continue;
    if (e.path().parent_path().filename() == "sweeps") continue;  // sweep files: tests/batch.sh
    const Result r = run("check " + e.path().string());
    EXPECT_EQ(r.status, 0) << e.path() << ": " << r.output;
    EXPECT_NE(r.output.find("valid"), std::string::npos) << r.output;
    ++checked;
  }
  EXPECT_GE(checked, 11);
}
