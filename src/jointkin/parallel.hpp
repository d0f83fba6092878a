// jointkin: the one worker pool of the library and the CLI.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

#include "jointkin/error.hpp"
#include "jointkin/log.hpp"
#include "jointkin/profile.hpp"

namespace jointkin {

/// The number of workers for `requested` (0 = one per core), at most n.
inline unsigned workerCount(unsigned requested, std::size_t n) {
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  const unsigned w = requested > 0 ? requested : cores;
  return static_cast<unsigned>(std::max<std::size_t>(1, std::min<std::size_t>(w, n)));
}

/// Calls fn(i) for every i in [0, n) on `workers` threads (0 = one per core;
/// the calling thread is one of them). Indices are handed out in increasing
/// order, so results written to slot i do not depend on the thread count. An
/// exception thrown by fn(i) stops no other index; after all have run, the one
/// of the smallest i is rethrown. The caller's interrupt check (log.hpp)
/// reaches the workers: once it asks to stop (checked by the caller's own
/// work and, when that is done, every 50 ms while the others run), their
/// checks say so too and no new index starts (Python's Ctrl-C ran on only
/// the calling thread's window while the other went on for its 1000
/// iterations).
template <class Fn>
void parallelFor(std::size_t n, unsigned workers, Fn&& fn) {
  if (n == 0) return;
  const unsigned w = workerCount(workers, n);
  std::vector<std::exception_ptr> errors(n);
  std::atomic<std::size_t> next{0};
  std::atomic<bool> stop{false};
  unsigned running = w - 1;  // workers still at it (guarded by m)
  std::mutex m;
  std::condition_variable done;
  auto work = [&]() {
    for (std::size_t i; !stop && (i = next++) < n;) {
      try {
        fn(i);
      } catch (const Interrupted&) {
        stop = true;
        errors[i] = std::current_exception();
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(w - 1);
  StageProfile* const profile = currentProfile();  // the caller's run's (profile.hpp)
  for (unsigned t = 1; t < w; ++t) {
    pool.emplace_back([&, profile]() {
      setInterruptCheck([&stop]() { return stop.load(); });
      setCurrentProfile(profile);
      work();
      std::lock_guard<std::mutex> lock(m);
      if (--running == 0) done.notify_one();
    });
  }
  work();
  {
    std::unique_lock<std::mutex> lock(m);
    while (running > 0 && !stop) {
      if (done.wait_for(lock, std::chrono::milliseconds(50), [&] { return running == 0; })) break;
      lock.unlock();
      if (interruptRequested()) stop = true;
      lock.lock();
    }
  }
  for (auto& t : pool) t.join();
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  // Stopped between indices: some never ran.
  if (stop) throw Interrupted();
}

}  // namespace jointkin
