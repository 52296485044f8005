#include "otm/parallel.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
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

namespace {
constexpr int kProbeLanes = 64;
constexpr int kProbeRounds = 200;
constexpr std::size_t kStreamSlice = 256 * 1024 / sizeof(double);
constexpr std::size_t kStreamSlices = 256;  // 64 MB in all: twice the largest last-level cache here

// 64 independent chains of x -> exp(-x) / 2 + 1 / 4, which stays in (1/4, 3/4): no overflow, no
// subnormals, and the compiler cannot shorten a chain of exponentials.
double arithmetic_unit(int u) {
  double x[kProbeLanes];
  for (int i = 0; i < kProbeLanes; ++i) x[i] = 0.25 + 1e-3 * ((i + u) % 97);
  for (int r = 0; r < kProbeRounds; ++r)
#pragma omp simd
    for (int i = 0; i < kProbeLanes; ++i) x[i] = 0.5 * std::exp(-x[i]) + 0.25;
  double sum = 0.0;
  for (int i = 0; i < kProbeLanes; ++i) sum += x[i];
  return sum;
}

double stream_unit(const double* buffer, int u) {
  const double* slice = buffer + kStreamSlice * (static_cast<std::size_t>(u) % kStreamSlices);
  double sum[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  for (std::size_t i = 0; i < kStreamSlice; i += 8)
#pragma omp simd
    for (int l = 0; l < 8; ++l) sum[l] += slice[i + l];
  return ((sum[0] + sum[1]) + (sum[2] + sum[3])) + ((sum[4] + sum[5]) + (sum[6] + sum[7]));
}
}  // namespace

ProbeResult parallel_probe(ProbeKind kind, int units, int threads) {
  using Clock = std::chrono::steady_clock;
  ProbeResult result;
  if (units < 1) return result;
  std::vector<double> buffer;
  if (kind == ProbeKind::stream) {
    buffer.resize(kStreamSlice * kStreamSlices);
    // Filled before the clock starts (the pages exist), with values whose sums are exact in any
    // order of the slices.
    for (std::size_t i = 0; i < buffer.size(); ++i) buffer[i] = static_cast<double>(i % 16);
  }
  std::vector<double> per_unit(units, 0.0);
  const Clock::time_point start = Clock::now();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 1) num_threads(std::max(1, threads))
#else
  (void)threads;
#endif
  for (int u = 0; u < units; ++u)
    per_unit[u] = kind == ProbeKind::arithmetic ? arithmetic_unit(u) : stream_unit(buffer.data(), u);
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  for (double v : per_unit) result.checksum += v;
  return result;
}

}  // namespace otm
