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
