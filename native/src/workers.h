// A fixed set of worker threads for one call of a native entry point (no global pool): the
// threads start once and serve every parallel loop of the call, instead of a thread start
// (about 40 us on this project's VMs) per loop. The calling thread works too.
//
// parallel_for hands out chunks of consecutive items from a shared counter, so which thread
// runs an item depends on timing: callers write each item's results to its own slot and
// decide anything order-dependent afterwards, in item order.
#pragma once

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <mutex>
#include <thread>
#include <type_traits>
#include <vector>

namespace microbake::detail {

class Workers {
 public:
  explicit Workers(uint32_t threads) : threads_(std::max<uint32_t>(1, threads)) {
    helpers_.reserve(threads_ - 1);
    for (uint32_t i = 1; i < threads_; ++i) helpers_.emplace_back([this] { serve(); });
  }
  Workers(const Workers&) = delete;
  Workers& operator=(const Workers&) = delete;
  ~Workers() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (auto& h : helpers_) h.join();
  }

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
    // Chunks of consecutive items keep the shared counter and the output cache lines quiet.
    chunk_ = chunk ? chunk : std::max<uint32_t>(1, std::min<uint32_t>(64, count / (threads_ * 8)));
    count_ = count;
    next_.store(0, std::memory_order_relaxed);
    call_ = [](void* f, uint32_t i) { (*static_cast<std::remove_reference_t<Fn>*>(f))(i); };
    fn_ = const_cast<std::remove_const_t<std::remove_reference_t<Fn>>*>(&fn);
    error_ = nullptr;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      busy_ = uint32_t(helpers_.size());
      ++generation_;
    }
    wake_.notify_all();
    work();
    std::unique_lock<std::mutex> lock(mutex_);
    done_.wait(lock, [this] { return busy_ == 0; });
    if (error_) std::rethrow_exception(error_);
  }

 private:
  void work() {
    try {
      for (uint32_t b; (b = next_.fetch_add(chunk_, std::memory_order_relaxed)) < count_;)
        for (uint32_t i = b, e = std::min(count_, b + chunk_); i < e; ++i) call_(fn_, i);
    } catch (...) {
      next_.store(count_, std::memory_order_relaxed);  // the others stop at their next chunk
      std::lock_guard<std::mutex> lock(mutex_);
      if (!error_) error_ = std::current_exception();
    }
  }

  void serve() {
    uint64_t seen = 0;
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
        if (stop_) return;
        seen = generation_;
      }
      work();
      bool last;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        last = --busy_ == 0;
      }
      if (last) done_.notify_one();
    }
  }

  const uint32_t threads_;
  std::vector<std::thread> helpers_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  uint64_t generation_ = 0;
  uint32_t busy_ = 0;
  bool stop_ = false;
  // the loop being run (written before generation_ is bumped under the mutex)
  void (*call_)(void*, uint32_t) = nullptr;
  void* fn_ = nullptr;
  uint32_t count_ = 0, chunk_ = 1;
  std::atomic<uint32_t> next_{0};
  std::exception_ptr error_;
};

}  // namespace microbake::detail
