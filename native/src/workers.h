// A fixed set of worker threads for one call of a native entry point (no global pool): the
// threads start once and serve every parallel loop of the call, instead of a thread start
// per loop. The calling thread works too. (What each choice here cost or saved, measured:
// docs/benchmarks.md, "DispC1".)
//
// Waiting is spin-then-sleep: a helper that finished a loop polls for the next one for a
// short while (kSpinHelper) before it sleeps on a futex, and the caller polls for the
// helpers' last items (kSpinCaller) before it sleeps: a futex wake-up of an idle vCPU is
// paid at both ends of every loop, and a short call runs a dozen loops. The polls use the
// CPU's pause hint, so a spinning thread takes little from a sibling hyperthread doing the
// serial work in between. A call never has more threads than the CPUs the process may run
// on: more gain nothing, and a spinning thread would burn the time slice another of the
// call's threads needs; `threads` 100000 is 2 threads on a 2-CPU machine, same output.
//
// parallel_for gives each thread its own contiguous part of the items (the caller the first,
// helper k the (k+1)-th), taken in chunks from the front; a thread that finished its part
// takes chunks from the back of the others'. So loops over the same items run mostly on the
// same thread, and the data one loop wrote is in that core's cache for the next (a shared
// counter interleaving chunks made every loop after the first pull half its cache lines
// across cores: twice the time per item on two threads). Which thread runs an item still
// depends on timing: callers write each item's results to its own slot and decide anything
// order-dependent afterwards, in item order.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <system_error>
#include <thread>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <sched.h>
#endif

namespace microbake::detail {

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  _mm_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

// CPUs this process may run on (its affinity mask on Linux).
inline uint32_t available_cpus() {
#if defined(__linux__)
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0) return uint32_t(std::max(1, CPU_COUNT(&set)));
#endif
  return std::max(1u, std::thread::hardware_concurrency());
}

// Polls done() until it holds or `limit` has passed; true when it held.
template <class Done>
bool spin_until(Done&& done, std::chrono::microseconds limit) {
  const auto until = std::chrono::steady_clock::now() + limit;
  for (;;) {
    for (int i = 0; i < 32; ++i) {
      if (done()) return true;
      cpu_relax();
    }
    if (std::chrono::steady_clock::now() >= until) return done();
  }
}

class Workers {
 public:
  static constexpr std::chrono::microseconds kSpinHelper{200};   // serial gaps between loops
  static constexpr std::chrono::microseconds kSpinCaller{2000};  // the helpers' last chunks

  // At most available_cpus() threads. Throws std::system_error when a helper cannot start,
  // after stopping the ones that did.
  explicit Workers(uint32_t threads) : threads_(std::clamp<uint32_t>(threads, 1, available_cpus())) {
    try {
      helpers_.reserve(threads_ - 1);
      for (uint32_t i = 1; i < threads_; ++i) helpers_.emplace_back([this, i] { serve(i); });
    } catch (const std::system_error& e) {
      stop_helpers();
      throw std::system_error(e.code(), "could not start " + std::to_string(threads_ - 1) + " worker thread(s)");
    } catch (...) {
      stop_helpers();
      throw;
    }
  }
  Workers(const Workers&) = delete;
  Workers& operator=(const Workers&) = delete;
  ~Workers() { stop_helpers(); }

  uint32_t threads() const { return threads_; }

  // fn(i) for i in 0..count-1. The first exception an item throws is rethrown here, after
  // every thread has left the loop. Loops of fewer than `grain` items per thread run on the
  // calling thread alone (for cheap items, waking the others would cost more). `chunk`
  // items are handed out at a time (0: up to 64, for cheap items; 1 for items of very
  // different cost).
  template <class Fn>
  void parallel_for(uint32_t count, Fn&& fn, uint32_t grain = 1, uint32_t chunk = 0) {
    if (threads_ == 1 || count < 2 || uint64_t(count) < uint64_t(grain) * threads_) {
      for (uint32_t i = 0; i < count; ++i) fn(i);
      return;
    }
    // Chunks of consecutive items keep the counters and the output cache lines quiet.
    chunk_ = chunk ? chunk : std::max<uint32_t>(1, std::min<uint32_t>(64, count / (threads_ * 8)));
    for (uint32_t k = 0; k < threads_; ++k)
      parts_[k].span.store(
          pack(uint32_t(uint64_t(count) * k / threads_), uint32_t(uint64_t(count) * (k + 1) / threads_)),
          std::memory_order_relaxed);
    call_ = [](void* f, uint32_t i) { (*static_cast<std::remove_reference_t<Fn>*>(f))(i); };
    fn_ = const_cast<std::remove_const_t<std::remove_reference_t<Fn>>*>(&fn);
    error_ = nullptr;
    busy_.store(uint32_t(helpers_.size()));
    generation_.fetch_add(1);  // seq_cst: pairs with a helper's sleepers_ / generation_ (below)
    if (sleepers_.load()) {
      std::lock_guard<std::mutex> lock(mutex_);  // a helper between its check and its wait
    }
    if (sleepers_.load()) wake_.notify_all();
    work(0);
    if (!spin_until([this] { return busy_.load(std::memory_order_acquire) == 0; }, kSpinCaller)) {
      std::unique_lock<std::mutex> lock(mutex_);
      caller_sleeping_.store(true);
      done_.wait(lock, [this] { return busy_.load() == 0; });
      caller_sleeping_.store(false);
    }
    if (error_) std::rethrow_exception(error_);
  }

 private:
  static uint64_t pack(uint32_t front, uint32_t back) { return uint64_t(back) << 32 | front; }

  void stop_helpers() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_.store(true);
    }
    wake_.notify_all();
    for (auto& h : helpers_) h.join();
  }

  // Takes up to chunk_ items from the front (own part) or the back (another's) of part p:
  // [first, last), empty when the part is done.
  std::pair<uint32_t, uint32_t> take(uint32_t p, bool front) {
    std::atomic<uint64_t>& span = parts_[p].span;
    uint64_t s = span.load(std::memory_order_relaxed);
    for (;;) {
      const uint32_t f = uint32_t(s), b = uint32_t(s >> 32);
      if (f >= b) return {0, 0};
      const uint32_t n = std::min(chunk_, b - f);
      const uint64_t next = front ? pack(f + n, b) : pack(f, b - n);
      if (span.compare_exchange_weak(s, next, std::memory_order_relaxed))
        return front ? std::pair{f, f + n} : std::pair{b - n, b};
    }
  }

  void work(uint32_t slot) {
    try {
      for (uint32_t k = 0; k < threads_; ++k) {
        const uint32_t p = (slot + k) % threads_;
        for (auto [i, e] = take(p, k == 0); i < e; std::tie(i, e) = take(p, k == 0))
          for (; i < e; ++i) call_(fn_, i);
      }
    } catch (...) {
      for (uint32_t k = 0; k < threads_; ++k) parts_[k].span.store(0, std::memory_order_relaxed);  // the others stop
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
    }
  }

  void serve(uint32_t slot) {
    uint64_t seen = 0;
    for (;;) {
      auto fresh = [&] { return stop_.load(std::memory_order_acquire) || generation_.load() != seen; };
      if (!spin_until(fresh, kSpinHelper)) {
        std::unique_lock<std::mutex> lock(mutex_);
        sleepers_.fetch_add(1);  // seq_cst, then generation_ is read again by the predicate
        wake_.wait(lock, fresh);
        sleepers_.fetch_sub(1);
      }
      if (stop_.load()) return;
      seen = generation_.load();
      work(slot);
      if (busy_.fetch_sub(1) == 1 && caller_sleeping_.load()) {
        std::lock_guard<std::mutex> lock(mutex_);  // the caller is in its wait or before it
        done_.notify_one();
      }
    }
  }

  const uint32_t threads_;
  std::vector<std::thread> helpers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  std::atomic<uint64_t> generation_{0};
  std::atomic<uint32_t> busy_{0}, sleepers_{0};
  std::atomic<bool> stop_{false}, caller_sleeping_{false};
  // the loop being run (written before generation_ is bumped)
  void (*call_)(void*, uint32_t) = nullptr;
  void* fn_ = nullptr;
  uint32_t chunk_ = 1;
  struct alignas(64) Part {
    std::atomic<uint64_t> span{0};  // front | back << 32: the items still to take
  };
  std::unique_ptr<Part[]> parts_{new Part[threads_]};
  std::exception_ptr error_;
};

}  // namespace microbake::detail
