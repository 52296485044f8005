#include "otm/parallel.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <limits>
#include <vector>

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

namespace otm {

double thread_round_trip_ns(int round_trips, double max_seconds) {
  double result = std::numeric_limits<double>::quiet_NaN();
#ifdef OTM_HAVE_OPENMP
  using Clock = std::chrono::steady_clock;
  constexpr int batch = 1000, warmup = 1000;
  constexpr int stop = -1;
  // The word the two threads hand back and forth, alone on its cache line: 2i + 1 is the first
  // thread's i-th serve, 2i + 2 the second's return, stop ends the partner's loop.
  struct alignas(64) Word {
    std::atomic<int> value{0};
  };
  Word ball;
#pragma omp parallel num_threads(2)
  {
    if (omp_get_num_threads() == 2) {
      if (omp_get_thread_num() == 0) {
        std::vector<double> batches;
        const Clock::time_point start = Clock::now();
        Clock::time_point batch_start = start;
        const int total = warmup + std::max(batch, round_trips);
        int done = 0;
        for (int i = 0; i < total; ++i) {
          ball.value.store(2 * i + 1, std::memory_order_release);
          while (ball.value.load(std::memory_order_acquire) != 2 * i + 2) {
          }
          done = i + 1;
          if (done % 100 != 0) continue;
          const Clock::time_point now = Clock::now();
          const int timed = done - warmup;
          if (timed >= 0 && timed % batch == 0) {
            if (timed > 0) batches.push_back(std::chrono::duration<double, std::nano>(now - batch_start).count() / batch);
            batch_start = now;
          }
          if (std::chrono::duration<double>(now - start).count() > max_seconds) break;
        }
        ball.value.store(stop, std::memory_order_release);
        if (!batches.empty()) {
          std::nth_element(batches.begin(), batches.begin() + batches.size() / 2, batches.end());
          result = batches[batches.size() / 2];
        } else {  // stopped early (a slow machine): the mean over every round trip, the first ones included
          result = std::chrono::duration<double, std::nano>(Clock::now() - start).count() / std::max(1, done);
        }
      } else {
        for (int i = 0;; ++i) {
          int seen;
          while ((seen = ball.value.load(std::memory_order_acquire)) != 2 * i + 1 && seen != stop) {
          }
          if (seen == stop) break;
          ball.value.store(2 * i + 2, std::memory_order_release);
        }
      }
    }
  }
#else
  (void)round_trips;
  (void)max_seconds;
#endif
  return result;
}

}  // namespace otm
