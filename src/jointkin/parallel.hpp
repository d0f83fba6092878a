// jointkin: the one worker pool of the library and the CLI.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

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
/// of the smallest i is rethrown.
template <class Fn>
void parallelFor(std::size_t n, unsigned workers, Fn&& fn) {
  if (n == 0) return;
  const unsigned w = workerCount(workers, n);
  std::vector<std::exception_ptr> errors(n);
  std::atomic<std::size_t> next{0};
  auto work = [&]() {
    for (std::size_t i; (i = next++) < n;) {
      try {
        fn(i);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(w - 1);
  for (unsigned t = 1; t < w; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

}  // namespace jointkin
