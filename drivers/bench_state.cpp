// `drumseg bench --state FILE`: the drum benchmark. Runs coupled steps (the
// library step, Simulation::advance) from a stored flowing state and reports
// per step the wall time by stage (fenced), the solver iterations, the loops
// of the loop layer (kernel launches on a device), the Kokkos kernels,
// fences and deep copies (Kokkos' profiling hooks), the host read-backs,
// and the cell-updates per second; then one V-cycle of each solver against
// a triad bandwidth measured in the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <numeric>
#include <string>

#include "checkpoint.hpp"
#include "commands.hpp"
#include "config.hpp"
#include "error.hpp"
#include "parallel.hpp"
#include "profiling.hpp"
#include "runtime.hpp"
#include "setup.hpp"
#include "simulation.hpp"

namespace drumseg {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Kokkos' own view of the work: kernels, fences and deep copies.
struct KokkosCounts {
  long kernels = 0, fences = 0, copies = 0, allocations = 0;
  double allocated_bytes = 0;
};
KokkosCounts g_kokkos;

// Per-kernel wall time (--kernels): the time from a kernel's begin to its end
// callback, summed by name. Host backends run a kernel to completion before
// its end callback; on a device the end callback fences first, which adds a
// synchronisation per kernel (the table then shows where the device time
// goes, not how the step overlaps).
struct KernelTime {
  double seconds = 0;
  long calls = 0;
};
bool g_kernel_times = false;
std::map<std::string, KernelTime> g_kernel_table;
std::vector<std::pair<KernelTime*, Clock::time_point>> g_open_kernels;  // by kernel id
void on_kernel(const char* name, const uint32_t, uint64_t* id) {
  ++g_kokkos.kernels;
  if (!g_kernel_times) return;
  *id = g_open_kernels.size();
  g_open_kernels.emplace_back(&g_kernel_table[name], Clock::now());
}
void on_kernel_end(uint64_t id) {
  if (!g_kernel_times || id >= g_open_kernels.size()) return;
  if constexpr (!kHostKernels) Kokkos::fence();
  auto& [k, t0] = g_open_kernels[id];
  k->seconds += since(t0);
  ++k->calls;
  if (id + 1 == g_open_kernels.size()) g_open_kernels.pop_back();
}
void on_fence(const char*, const uint32_t, uint64_t*) { ++g_kokkos.fences; }
void on_copy(Kokkos_Profiling_SpaceHandle, const char*, const void*, Kokkos_Profiling_SpaceHandle,
             const char*, const void*, uint64_t) {
  ++g_kokkos.copies;
}
void on_alloc(Kokkos_Profiling_SpaceHandle, const char* label, const void*, uint64_t size) {
  ++g_kokkos.allocations;
  g_kokkos.allocated_bytes += double(size);
  if (std::getenv("DRUMSEG_BENCH_ALLOCATIONS")) std::printf("  allocation: %s, %.0f B\n", label, double(size));
}
void count_kokkos(bool on) {
  namespace E = Kokkos::Tools::Experimental;
  E::set_begin_parallel_for_callback(on ? on_kernel : nullptr);
  E::set_begin_parallel_reduce_callback(on ? on_kernel : nullptr);
  E::set_begin_parallel_scan_callback(on ? on_kernel : nullptr);
  E::set_end_parallel_for_callback(on ? on_kernel_end : nullptr);
  E::set_end_parallel_reduce_callback(on ? on_kernel_end : nullptr);
  E::set_end_parallel_scan_callback(on ? on_kernel_end : nullptr);
  E::set_begin_fence_callback(on ? on_fence : nullptr);
  E::set_begin_deep_copy_callback(on ? on_copy : nullptr);
  E::set_allocate_data_callback(on ? on_alloc : nullptr);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

// Relative L2 and max differences of the face velocities of two states.
void compare_velocity(const Problem& a, const Problem& b) {
  auto ua = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.velocity_x);
  auto wa = Kokkos::create_mirror_view_and_copy(HostSpace(), a.fields.velocity_z);
  auto ub = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.velocity_x);
  auto wb = Kokkos::create_mirror_view_and_copy(HostSpace(), b.fields.velocity_z);
  double d2 = 0, n2 = 0, dmax = 0, vmax = 0;
  auto add = [&](double x, double y) {
    d2 += (x - y) * (x - y), n2 += y * y;
    dmax = std::max(dmax, std::fabs(x - y)), vmax = std::max(vmax, std::fabs(y));
  };
  for (size_t j = 0; j < ua.extent(0); ++j)
    for (size_t i = 0; i < ua.extent(1); ++i) add(ua(j, i), ub(j, i));
  for (size_t j = 0; j < wa.extent(0); ++j)
    for (size_t i = 0; i < wa.extent(1); ++i) add(wa(j, i), wb(j, i));
  std::printf("velocity against the reference: relative L2 difference %.3e, max |du| %.3e m/s "
              "(%.3e of max |u|)\n",
              n2 > 0 ? std::sqrt(d2 / n2) : 0.0, dmax, vmax > 0 ? dmax / vmax : 0.0);
}

}  // namespace

int bench_state_command(const BenchOptions& opt) {
  std::printf("drumseg %s (git %s), Kokkos %s %s, concurrency %d; host loops: %s\n",
              version().c_str(), git_hash().c_str(), kokkos_version().c_str(), backend().c_str(),
              concurrency(), host_loops().c_str());
  const double triad = stream_triad_gbs(size_t(1) << 25, 5);
  std::printf("STREAM-like triad (3 x 2^25 doubles): %.2f GB/s\n", triad);
  // The state's configuration with this version's defaults for the keys it
  // predates (not how its run went on, as a restart would) and for the
  // solvers' settings, unless --set gives them: the state fixes the case,
  // the grid and the time, and the benchmark measures this version's step
  // from there.
  std::vector<std::string> overrides;
  const Config defaults;
  for (const char* key : {"numerics.viscous_preconditioner", "numerics.viscous_initial_guess",
                          "numerics.viscous_tolerance", "numerics.pressure_tolerance",
                          "numerics.viscous_smoothing", "numerics.coarsest_cells",
                          "numerics.coarse_cycle",
                          "numerics.viscous_deflation", "numerics.viscous_deflation_harvest",
                          "numerics.viscous_deflation_threshold",
                          "numerics.viscous_interface_solve",
                          "numerics.viscous_interface_contrast", "numerics.viscous_cycle",
                          "numerics.solver_checks",
                          "numerics.preconditioner_precision"}) {
    const std::string k = std::string(key) + "=";
    if (std::none_of(opt.overrides.begin(), opt.overrides.end(),
                     [&](const std::string& o) { return o.rfind(k, 0) == 0; }))
      overrides.push_back(k + config_value(defaults, key));
  }
  overrides.insert(overrides.end(), opt.overrides.begin(), opt.overrides.end());
  const Config cfg = parse_config_string(read_checkpoint_config(opt.state), opt.state, overrides);
  if (cfg.problem != ProblemKind::Drum)
    throw InputError("--state", opt.state, "the drum benchmark needs a drum run's checkpoint");
  Problem p = make_problem(cfg);
  Simulation sim(p);
  SolverMemory memory;  // a deflated run's space W: the steps go on as the run would
  RunCounters c = read_checkpoint(opt.state, p, sim.flow_state_x(), sim.flow_state_z(), &memory);
  sim.set_solver_memory(memory);
  sim.set_reference_mass(c.mass0);
  const auto& r = p.grid.range;
  const double cells = double(r.nx) * r.nz;
  std::printf("state: %s, t = %.6g s, step %ld; grid %d x %d (dx = %.4g m), %d steps\n\n",
              opt.state.c_str(), c.t, c.step, r.nx, r.nz, p.grid.dx, opt.steps);

  Profile& prof = profile();
  prof.timing = true;
  g_kernel_times = opt.kernels > 0;
  std::printf("%5s %9s %8s | %8s %8s %8s %8s %8s %8s | %5s %5s %4s | %6s %6s %6s %6s %6s %6s | %10s\n",
              "step", "t_s", "dt_ms", "mat_ms", "adv_ms", "visc_ms", "pres_ms", "trans_ms",
              "check_ms", "visc", "pres", "sub", "loops", "kernel", "fences", "copies", "reads",
              "allocs", "cell-upd/s");
  std::vector<double> rate, stage_total(kStages, 0.0);
  double loops = 0, kernels = 0, fences = 0, copies = 0, reads = 0, visc = 0, pres = 0, sub = 0;
  double air_sub = 0;
  double allocs = 0, alloc_bytes = 0;
  double wall_total = 0;
  std::string limit;
  for (int s = 0; s < opt.steps; ++s) {
    const double dt = sim.stable_dt(limit);
    prof.reset_counts();
    g_kokkos = KokkosCounts{};
    count_kokkos(true);
    Kokkos::fence();
    const auto t0 = Clock::now();
    const StepResult res = sim.advance(c.t, dt, limit, c.step + 1);
    Kokkos::fence();
    const double wall = since(t0);
    count_kokkos(false);
    c.t += res.dt;
    ++c.step;
    const double* st = prof.seconds;
    rate.push_back(cells / wall);
    wall_total += wall;
    for (int k = 0; k < kStages; ++k) stage_total[k] += st[k];
    loops += prof.loops, kernels += g_kokkos.kernels, fences += g_kokkos.fences;
    copies += g_kokkos.copies, reads += prof.host_reads;
    allocs += g_kokkos.allocations, alloc_bytes += g_kokkos.allocated_bytes;
    visc += res.flow.viscous.iterations, pres += res.flow.pressure.iterations;
    sub += res.transport.substeps;
    air_sub += res.transport.air_substeps;
    std::printf("%5ld %9.5f %8.4f | %8.1f %8.1f %8.1f %8.1f %8.1f %8.1f | %5d %5d %4d | %6ld %6ld "
                "%6ld %6ld %6ld %6ld | %10.4g\n",
                c.step, c.t, res.dt * 1e3, st[0] * 1e3, st[1] * 1e3, st[2] * 1e3, st[3] * 1e3,
                st[4] * 1e3, st[5] * 1e3, res.flow.viscous.iterations,
                res.flow.pressure.iterations, res.transport.substeps, prof.loops,
                g_kokkos.kernels, g_kokkos.fences, g_kokkos.copies, prof.host_reads,
                g_kokkos.allocations, cells / wall);
    std::fflush(stdout);
  }
  prof.timing = false;
  const double n = opt.steps;
  std::printf("\nper step (mean of %d):", opt.steps);
  for (int k = 0; k < kStages; ++k)
    std::printf(" %s %.1f ms (%.0f %%)%s", stage_name(Stage(k)), stage_total[k] / n * 1e3,
                100 * stage_total[k] / wall_total, k + 1 < kStages ? "," : "\n");
  std::printf("iterations per step: viscous %.1f, pressure %.1f; transport substeps %.1f",
              visc / n, pres / n, sub / n);
  if (air_sub > 0) std::printf(" (and %.1f of the split air expulsion)", air_sub / n);
  std::printf("\n");
  std::printf("per step: %.0f loops (kernel launches on a device), %.0f Kokkos kernels, %.0f "
              "fences, %.0f deep copies, %.0f host read-backs, %.0f allocations (%.3g MB)\n",
              loops / n, kernels / n, fences / n, copies / n, reads / n, allocs / n,
              alloc_bytes / n / 1e6);
  std::printf("cell-updates/s: median %.4g, min %.4g, max %.4g, overall %.4g (%.0f cells, %.3f s "
              "per step)\n",
              median(rate), *std::min_element(rate.begin(), rate.end()),
              *std::max_element(rate.begin(), rate.end()), cells * n / wall_total, cells,
              wall_total / n);

  if (opt.kernels > 0) {
    std::vector<std::pair<std::string, KernelTime>> rows(g_kernel_table.begin(), g_kernel_table.end());
    std::sort(rows.begin(), rows.end(),
              [](const auto& a, const auto& b) { return a.second.seconds > b.second.seconds; });
    double total = 0;
    for (const auto& row : rows) total += row.second.seconds;
    std::printf("\nkernels by time per step (%zu named kernels, %.1f ms per step in kernels%s):\n",
                rows.size(), total / n * 1e3,
                kHostKernels ? "" : "; each fenced, so the step ran slower than above");
    std::printf("  %-36s %9s %7s %9s %6s\n", "kernel", "ms/step", "calls", "us/call", "share");
    for (size_t k = 0; k < rows.size() && int(k) < opt.kernels; ++k) {
      const KernelTime& t = rows[k].second;
      std::printf("  %-36s %9.2f %7.1f %9.1f %5.1f%%\n", rows[k].first.c_str(), t.seconds / n * 1e3,
                  t.calls / n, t.calls ? t.seconds / t.calls * 1e6 : 0.0, 100 * t.seconds / total);
    }
  }

  // One cycle of each solver on this state's operators: cycle() runs one
  // (after a first, untimed), `passes` is the traffic model's array passes
  // of 8 B per fine cell inside the drum (the loops visit the drum's row
  // spans, not the box), ×4/3 for the coarser levels of a V-cycle (×5/3 for
  // a W-cycle at the finest level, which visits them twice).
  const double inside = [&] {
    auto kappa = Kokkos::create_mirror_view_and_copy(HostSpace(), p.cut.volume_fraction);
    const IndexRange& r = p.grid.range;
    double n = 0;
    for (int j = r.js; j <= r.je; ++j)
      for (int i = r.is; i <= r.ie; ++i) n += kappa(j, i) > 0 ? 1 : 0;
    return n;
  }();
  auto time_cycle = [&](const char* what, int levels, double passes, bool w, const auto& cycle) {
    const double fine = inside;
    cycle();
    const int repeat = 10;
    Kokkos::fence();
    const auto t0 = Clock::now();
    for (int k = 0; k < repeat; ++k) cycle();
    Kokkos::fence();
    const double s = since(t0) / repeat;
    const double bytes = passes * (w ? 5.0 : 4.0) / 3.0 * sizeof(Real) * fine;
    std::printf("%c-cycle, %s: %.3f ms, %d levels, %.3g MB modelled traffic = %.2f GB/s = %.2f of "
                "the triad\n",
                w ? 'W' : 'V', what, s * 1e3, levels, bytes / 1e6, bytes / s / 1e9,
                bytes / s / 1e9 / triad);
  };
  auto time_vcycle = [&](Multigrid& mg, const char* what) {
    RealArray2D b = mg_array(mg.fine(), "bench_b"), x = mg_array(mg.fine(), "bench_x");
    Kokkos::deep_copy(b, 1.0);
    // Fine level: 2+2 red–black sweeps (2 passes of 7 arrays each), residual
    // (7), restriction and prolongation (5 each) = 45 array passes.
    time_cycle(what, mg.levels(), 45, false, [&] { mg.vcycle(b, x); });
  };
  if (ViscousMultigrid* vmg = sim.flow()->viscous().coupled_multigrid()) {
    const ViscousLevel& f = vmg->level(0);
    RealArray2D bu("bench_bu", f.open_u.extent(0), f.open_u.extent(1)),
        bw("bench_bw", f.open_w.extent(0), f.open_w.extent(1));
    RealArray2D xu("bench_xu", bu.extent(0), bu.extent(1)), xw("bench_xw", bw.extent(0), bw.extent(1));
    Kokkos::deep_copy(bu, 1.0);
    Kokkos::deep_copy(bw, 1.0);
    // Fine level, per component: a sweep reads the 10-point stencil, the
    // right-hand side and the solution once and writes it (13 array passes);
    // 2ν sweeps, the residual (13), restriction and prolongation (2 each).
    const int nu = sim.problem().config.numerics.viscous_smoothing;
    const std::string what =
        vmg->interface_points() > 0
            ? "viscous coupled (u, w), in the interface solve of " +
                  std::to_string(vmg->interface_points()) + " points"
            : std::string("viscous coupled (u, w)");
    time_cycle(what.c_str(), vmg->levels(), 2 * (13.0 * 2 * nu + 17), vmg->w_cycle(),
               [&] { vmg->vcycle(bu, bw, xu, xw); });
  } else {
    time_vcycle(sim.flow()->viscous().multigrid_u(), "viscous u-block");
  }
  time_vcycle(sim.flow()->projection().multigrid(), "pressure");

  if (!opt.save_state.empty()) {
    write_checkpoint(opt.save_state, p, c, sim.flow_state_x(), sim.flow_state_z(), to_toml(cfg),
                     sim.solver_memory());
    std::printf("wrote %s\n", opt.save_state.c_str());
  }
  if (!opt.reference.empty()) {
    Problem ref = make_problem(cfg);
    RealArray2D vx("ref_vx", sim.flow_state_x().extent(0), sim.flow_state_x().extent(1));
    RealArray2D vz("ref_vz", sim.flow_state_z().extent(0), sim.flow_state_z().extent(1));
    read_checkpoint(opt.reference, ref, vx, vz);
    compare_velocity(p, ref);
  }
  return 0;
}

}  // namespace drumseg
