// The host threads of the loop layer's host loops (parallel.hpp's host_rows),
// kept by drumseg instead of an OpenMP parallel region per loop.
//
// Why: on the project's 2-core VM an empty OpenMP region costs 2.8–3.0 µs
// (libgomp's fork and join, also with its threads spinning), a hand-off to a
// spinning thread and back 0.53 µs; a step of the 1 mm drum runs ≈ 1 600
// loops. docs/performance.md gives the measurements.
//
// How: the calling thread and threads() − 1 workers. A loop publishes its
// work by bumping a generation counter; each worker that sees it joins the
// loop, runs its part and leaves. The caller runs its own part, then closes
// the loop (a worker that comes later does not join) and waits only for
// the workers that joined. So a worker that the hypervisor or the kernel has
// not scheduled, or that sleeps, never delays a loop: host_rows' sharing lets
// the caller (and the other workers) take the rows of a thread that does not
// come. A worker spins for kSpinSeconds after its last loop, then sleeps on a
// condition variable until the next one (long host-only phases: output,
// factorisations). DRUMSEG_HOST_POOL=0 in the environment turns it off.
//
// Results do not depend on which thread runs what (host_rows: every row's
// work is independent, sums are added in row order afterwards).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

namespace drumseg::detail {

class HostPool {
 public:
  // The pool of the process, with `threads` threads in all (the caller
  // included; 1: no workers). Created at its first use; the count is that
  // of the first call (the execution space's concurrency).
  static HostPool& get(int threads);

  int threads() const { return threads_; }
  // False when the environment sets DRUMSEG_HOST_POOL=0 (or off): then the
  // pool starts no threads and host_rows runs an OpenMP region per loop
  // through Kokkos, as before the pool (for comparison, and as a way out
  // where spinning threads do harm).
  bool enabled() const { return enabled_; }

  // job(t) on thread t for t in [0, threads()): the caller runs job(0), each
  // worker that joins the loop before the caller has finished its part runs
  // its own t. Returns when every job that started has returned. A worker
  // that does not join leaves its t unrun: job must be written so that any
  // thread's call does the others' work that is left (host_rows' sharing).
  // Called from inside a job (a loop in a loop), it runs job(0) alone.
  template <class F>
  void run(const F& job) {
    run_erased([](const void* f, int t) { (*static_cast<const F*>(f))(t); }, &job);
  }

  // Whether the calling thread is running a job of the pool (a loop inside a
  // loop's row).
  static bool in_job();
  // Marks the calling thread as running a job for its scope (the pool's own
  // jobs, and those that run without it, DRUMSEG_HOST_POOL=0).
  struct JobScope {
    JobScope();
    ~JobScope();
    JobScope(const JobScope&) = delete;
    JobScope& operator=(const JobScope&) = delete;
  };

  HostPool(const HostPool&) = delete;
  HostPool& operator=(const HostPool&) = delete;
  ~HostPool();

  // A worker spins this long after a loop before it sleeps (not at all when
  // the pool has more threads than the process has CPUs: a spinning worker
  // would take the CPU of one with work).
  static constexpr double kSpinSeconds = 2e-3;

 private:
  explicit HostPool(int threads);
  using Job = void (*)(const void*, int);
  void run_erased(Job fn, const void* ctx);
  void work(int t);

  int threads_;
  bool enabled_;
  double spin_seconds_ = kSpinSeconds;
  std::vector<std::thread> workers_;
  // state_: (generation << 32) | closed bit (1 << 31) | workers in the loop.
  static constexpr uint64_t kClosed = uint64_t(1) << 31;
  static constexpr uint64_t kCount = kClosed - 1;
  alignas(64) std::atomic<uint64_t> state_{0};
  Job fn_ = nullptr;
  const void* ctx_ = nullptr;
  alignas(64) std::atomic<int> sleepers_{0};
  std::atomic<bool> quit_{false};
  std::mutex mutex_;
  std::condition_variable wake_;
};

}  // namespace drumseg::detail
