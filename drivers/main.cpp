// drumseg: granular flow and size segregation in partly filled rotating drums.
#include <CLI/CLI.hpp>
#include <iostream>

#include "commands.hpp"
#include "config.hpp"
#include "error.hpp"
#include "runtime.hpp"

int main(int argc, char** argv) {
  using namespace drumseg;
  CLI::App app{
      "drumseg: granular flow and particle-size segregation in partly filled rotating drums.\n"
      "Threads: OMP_NUM_THREADS. Exit status: 0 success, 2 bad input, 1 failed run.",
      "drumseg"};
  app.require_subcommand(0, 1);
  bool show_version = false;
  app.add_flag("--version", show_version, "print version, git hash, Kokkos backend and threads");

  RunOptions opt;
  auto* run = app.add_subcommand("run", "run the case of a configuration file");
  auto* run_config = run->add_option("config", opt.config_path, "configuration file (TOML)");
  auto* run_out = run->add_option("--out", opt.out_dir, "output folder (default runs/<config name>)");
  auto* run_restart = run->add_option(
      "--restart", opt.restart_dir,
      "continue the run in this folder from its checkpoint.h5 (with --set only " +
          drumseg::keys_changeable_on_restart_text() + " may change)");
  auto* run_overwrite = run->add_flag(
      "--overwrite", opt.overwrite,
      "start afresh even when the output folder holds an unfinished run (deletes its checkpoint "
      "and outputs; a finished run's outputs are replaced without it)");
  run_restart->excludes(run_config)->excludes(run_out)->excludes(run_overwrite);
  run->callback([&] {
    if (opt.config_path.empty() && opt.restart_dir.empty())
      throw CLI::RequiredError("a configuration file (or --restart DIR)");
  });
  run->add_option("--set", opt.overrides, "override a key: --set section.key=value (repeatable)");
  auto* check = app.add_subcommand("check", "validate a configuration file and exit");
  check->add_option("config", opt.config_path, "configuration file (TOML)")->required();
  check->add_option("--set", opt.overrides, "override a key: --set section.key=value (repeatable)");
  auto* keys = app.add_subcommand("keys", "list every configuration key with its default and unit");
  BenchOptions bench_opt;
  auto* bench =
      app.add_subcommand("bench", "time the solvers, or (--state) the coupled steps from a stored drum state, next to a triad bandwidth");
  bench->add_option("--cells-across", bench_opt.cells_across, "grid sizes (default 256 1024)")
      ->check(CLI::Range(8, 16384));
  bench->add_option("--repeat", bench_opt.repeat, "timed solves per size (default 5)")
      ->check(CLI::Range(1, 1000));
  bench->add_option("--tolerance", bench_opt.tolerance, "relative residual (default 1e-8)")
      ->check(CLI::Range(1e-15, 1e-1));
  bench->add_option("--state", bench_opt.state,
                    "drum benchmark: run --steps coupled steps from this checkpoint.h5 (e.g. the "
                    "one tools/make_bench_state.sh writes), with this version's solver settings "
                    "unless --set gives them, and report each step's cost")
      ->check(CLI::ExistingFile);
  bench->add_option("--steps", bench_opt.steps, "steps of the drum benchmark (default 20)")
      ->check(CLI::Range(1, 100000));
  bench->add_option("--set", bench_opt.overrides,
                    "drum benchmark: override a key of the checkpoint's configuration "
                    "(e.g. numerics.viscous_tolerance=1e-8)");
  bench->add_option("--save-state", bench_opt.save_state,
                    "drum benchmark: write the state after the steps to this file (checkpoint "
                    "format)");
  bench->add_option("--reference", bench_opt.reference,
                    "drum benchmark: compare the velocity after the steps with the state in this "
                    "file (from --save-state)")
      ->check(CLI::ExistingFile);
  bench->add_option("--kernels", bench_opt.kernels,
                    "drum benchmark: also time every kernel and print the N that take longest "
                    "(on a device each kernel is then fenced)")
      ->check(CLI::Range(0, 10000));

  BatchOptions batch_opt;
  auto* batch = app.add_subcommand(
      "batch", "run every case of a sweep file (local jobs, MPI ranks under mpirun, or one case)");
  batch->add_option("sweep", batch_opt.sweep_path, "sweep file (TOML: base, [set], [sweep], [[case]])")
      ->required();
  batch->add_option("--out", batch_opt.out_dir, "output folder (default runs/<sweep name>)");
  batch->add_option("--jobs", batch_opt.jobs, "cases at once on this machine (default: one per core)")
      ->check(CLI::Range(1, 4096));
  batch->add_flag("--list", batch_opt.list, "print the cases with their indices and folders, run nothing");
  batch->add_flag("--rerun-changed", batch_opt.rerun_changed,
                  "delete and run afresh the cases in the output folder that were run with a "
                  "configuration other than the sweep's now (without it such cases stop the batch)");
  batch->add_option("--case", batch_opt.only_case, "run case K alone (for scheduler job arrays)")
      ->check(CLI::Range(0L, 1000000L));

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return 2;
  }
  try {
    if (show_version) {
      Runtime rt;
      std::cout << version_banner();
#ifdef DRUMSEG_HAVE_MPI
      std::cout << "batch: MPI (mpirun -n R drumseg batch ...)\n";
#else
      std::cout << "batch: no MPI in this build (local jobs and --case only)\n";
#endif
      return 0;
    }
    if (keys->parsed()) {
      std::cout << describe_keys();
      return 0;
    }
    if (check->parsed()) return check_command(opt);
    if (bench->parsed()) {
      Runtime rt;
      return bench_command(bench_opt);
    }
    if (batch->parsed()) return batch_command(batch_opt);
    if (run->parsed()) {
      Runtime rt;
      return run_command(opt);
    }
    std::cout << app.help();
    return 2;
  } catch (const InputError& e) {
    std::cerr << "drumseg: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "drumseg: run failed: " << e.what() << "\n";
    return 1;
  }
}
