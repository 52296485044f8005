#include <gtest/gtest.h>

#include <cmath>

#include "otm/parallel.hpp"

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

// What is compared: that two threads taking turns on one word come back with a time, a positive
// finite number of nanoseconds (a protocol that lost a turn would hang, one that never waited would
// give no batch: both fail here), and that the budget ends the measurement early with a time too.
// How long a round trip takes is the machine's, not the code's: benchmarks print it, no test asserts it.
TEST(ThreadRoundTrip, TwoThreadsGiveATime) {
#ifdef OTM_HAVE_OPENMP
  const double ns = otm::thread_round_trip_ns(5000, 2.0);
  EXPECT_TRUE(std::isfinite(ns));
  EXPECT_GT(ns, 0.0);
  const double early = otm::thread_round_trip_ns(1000000, 1e-9);  // stops at the first check
  EXPECT_TRUE(std::isfinite(early));
  EXPECT_GT(early, 0.0);
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

// Inside a parallel region (nesting off, the default) the probe's own region gets one thread: there
// is no second thread to hand the line to, and it must say so (NaN) rather than wait for one.
TEST(ThreadRoundTrip, OneThreadGivesNaN) {
#ifdef OTM_HAVE_OPENMP
  omp_set_max_active_levels(1);
  double inner = 0.0;
#pragma omp parallel num_threads(2)
  {
#pragma omp single
    inner = otm::thread_round_trip_ns(1000, 1.0);
  }
  EXPECT_TRUE(std::isnan(inner));
#endif
  EXPECT_TRUE(std::isnan(std::nan("")));  // (the build without OpenMP has nothing else to check)
}

// What is compared: parallel_probe's units added in unit order against values known without it. A
// stream unit sums 32,768 values i % 16 (2,048 x 120, exact in any order); an arithmetic unit iterates
// 64 lanes of x = exp(-x) / 2 + 1 / 4 to its fixed point (found here by bisection: the map's slope
// there is 0.29, so 200 iterations leave each lane within an ulp or two, which 1e-12 covers, while a
// unit lost or run twice moves the sum by 1 / units). On one, two and three threads the sums are the
// same bits: whichever thread takes a unit, it runs once. The times are the machine's, not asserted.
TEST(ParallelProbe, EveryUnitRunsOnceOnAnyTeam) {
  double lo = 0.25, hi = 0.75;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (mid - 0.5 * std::exp(-mid) - 0.25 < 0.0 ? lo : hi) = mid;
  }
  const double fixed_point = 0.5 * (lo + hi);
  const otm::ProbeResult arithmetic_one = otm::parallel_probe(otm::ProbeKind::arithmetic, 30, 1);
  EXPECT_NEAR(arithmetic_one.checksum, 30 * 64 * fixed_point, 1e-12 * 30 * 64 * fixed_point);
  for (int threads : {1, 2, 3}) {
    const otm::ProbeResult stream = otm::parallel_probe(otm::ProbeKind::stream, 260, threads);
    EXPECT_EQ(stream.checksum, 260.0 * 2048.0 * 120.0) << threads << " threads";
    EXPECT_TRUE(std::isfinite(stream.seconds) && stream.seconds > 0.0);
    const otm::ProbeResult arithmetic = otm::parallel_probe(otm::ProbeKind::arithmetic, 30, threads);
    EXPECT_EQ(arithmetic.checksum, arithmetic_one.checksum) << threads << " threads";
    EXPECT_TRUE(std::isfinite(arithmetic.seconds) && arithmetic.seconds > 0.0);
  }
  EXPECT_EQ(otm::parallel_probe(otm::ProbeKind::stream, 0, 2).checksum, 0.0);  // nothing to run
}
