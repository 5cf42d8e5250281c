#include "host_pool.hpp"

#include <pthread.h>
#include <sched.h>

#include <chrono>
#include <cstdlib>
#include <string>
#ifdef _OPENMP
#include <omp.h>
#endif
#if defined(__x86_64__) || defined(__SSE2__)
#include <immintrin.h>
#endif

namespace drumseg::detail {
namespace {

inline void spin_pause() {
#if defined(__x86_64__) || defined(__SSE2__)
  _mm_pause();
#elif defined(__aarch64__)
  __asm__ __volatile__("yield");
#else
  std::this_thread::yield();
#endif
}

// The loop a thread is running (a loop started inside it runs on its thread
// alone).
thread_local bool t_in_job = false;

// The CPUs each OpenMP thread may run on, so that worker t runs where
// OpenMP's thread t would (OMP_PROC_BIND, OMP_PLACES): a thread started by a
// bound caller would inherit the caller's single CPU.
std::vector<cpu_set_t> openmp_affinities(int threads) {
  std::vector<cpu_set_t> sets(threads);
  for (auto& s : sets) CPU_ZERO(&s);
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
  {
    const int t = omp_get_thread_num();
    if (t < threads) sched_getaffinity(0, sizeof(cpu_set_t), &sets[t]);
  }
#else
  for (auto& s : sets) sched_getaffinity(0, sizeof(cpu_set_t), &s);
#endif
  return sets;
}

bool pool_wanted() {
  const char* e = std::getenv("DRUMSEG_HOST_POOL");
  if (!e) return true;
  const std::string v(e);
  return !(v == "0" || v == "off" || v == "OFF" || v == "false" || v == "no");
}

}  // namespace

bool HostPool::in_job() {
  return t_in_job;
}
HostPool::JobScope::JobScope() {
  t_in_job = true;
}
HostPool::JobScope::~JobScope() {
  t_in_job = false;
}

HostPool& HostPool::get(int threads) {
  static HostPool pool(threads < 1 ? 1 : threads);
  return pool;
}

HostPool::HostPool(int threads) : threads_(threads), enabled_(pool_wanted()) {
  if (threads_ == 1 || !enabled_) return;
  const auto sets = openmp_affinities(threads_);
  // The CPUs of all the threads (the caller's own set may be one CPU when
  // OpenMP binds its threads).
  cpu_set_t all;
  CPU_ZERO(&all);
  for (const auto& c : sets) CPU_OR(&all, &all, &c);
  if (CPU_COUNT(&all) > 0 && CPU_COUNT(&all) < threads_) spin_seconds_ = 0;
#if defined(__x86_64__) || defined(__SSE2__)
  // The caller's floating-point mode (runtime.cpp: subnormals flushed to
  // zero), set explicitly rather than trusted to be inherited.
  const unsigned csr = _mm_getcsr();
#endif
  workers_.reserve(threads_ - 1);
  for (int t = 1; t < threads_; ++t) {
    workers_.emplace_back([this, t
#if defined(__x86_64__) || defined(__SSE2__)
                           ,
                           csr
#endif
    ] {
#if defined(__x86_64__) || defined(__SSE2__)
      _mm_setcsr(csr);
#endif
      work(t);
    });
    if (CPU_COUNT(&sets[t]) > 0)
      pthread_setaffinity_np(workers_.back().native_handle(), sizeof(cpu_set_t), &sets[t]);
  }
}

HostPool::~HostPool() {
  quit_.store(true, std::memory_order_seq_cst);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    wake_.notify_all();
  }
  for (auto& w : workers_) w.join();
}

void HostPool::run_erased(Job fn, const void* ctx) {
  if (threads_ == 1 || t_in_job) {
    JobScope in;
    fn(ctx, 0);
    return;
  }
  fn_ = fn, ctx_ = ctx;
  // Open the loop: a new generation, not closed, nobody in it (the last
  // loop's workers have all left). The store publishes fn_ and ctx_.
  const uint64_t gen = (state_.load(std::memory_order_relaxed) >> 32) + 1;
  state_.store(gen << 32, std::memory_order_seq_cst);
  // A worker that went to sleep checks the generation under the mutex after
  // counting itself (both seq_cst): it sees the new one, or it is counted here.
  if (sleepers_.load(std::memory_order_seq_cst) > 0) {
    std::lock_guard<std::mutex> lock(mutex_);
    wake_.notify_all();
  }
  // Close it, then wait for the workers that joined before that (also when
  // the caller's part throws: no worker may still run it afterwards).
  const auto close_and_wait = [this] {
    uint64_t s = state_.fetch_or(kClosed, std::memory_order_acq_rel);
    while ((s & kCount) != 0) {
      spin_pause();
      s = state_.load(std::memory_order_acquire);
    }
  };
  try {
    JobScope in;
    fn(ctx, 0);
  } catch (...) {
    close_and_wait();
    throw;
  }
  close_and_wait();
}

void HostPool::work(int t) {
  using Clock = std::chrono::steady_clock;
  uint64_t seen = 0;  // the last generation this worker has looked at
  auto idle_since = Clock::now();
  for (;;) {
    uint64_t s = state_.load(std::memory_order_acquire);
    for (unsigned polls = 0; (s >> 32) == seen; ++polls) {
      if (quit_.load(std::memory_order_relaxed)) return;
      spin_pause();
      if ((polls & 255u) == 255u &&
          std::chrono::duration<double>(Clock::now() - idle_since).count() > spin_seconds_) {
        sleepers_.fetch_add(1, std::memory_order_seq_cst);
        {
          std::unique_lock<std::mutex> lock(mutex_);
          wake_.wait(lock, [&] {
            return quit_.load(std::memory_order_seq_cst) ||
                   (state_.load(std::memory_order_seq_cst) >> 32) != seen;
          });
        }
        sleepers_.fetch_sub(1, std::memory_order_relaxed);
      }
      s = state_.load(std::memory_order_acquire);
    }
    if (quit_.load(std::memory_order_relaxed)) return;
    seen = s >> 32;
    // Join the loop while it is open (each join counted in the state).
    while ((s >> 32) == seen && !(s & kClosed)) {
      if (state_.compare_exchange_weak(s, s + 1, std::memory_order_acq_rel,
                                       std::memory_order_acquire)) {
        {
          JobScope in;
          fn_(ctx_, t);
        }
        state_.fetch_sub(1, std::memory_order_release);
        break;
      }
    }
    idle_since = Clock::now();
  }
}

}  // namespace drumseg::detail
