// Eigen-erosion neighbourhoods with several bodies (otm/erosion.hpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "otm/erosion.hpp"

namespace {
// G_p / G_c by Eq. (9) as written: the mass-weighted mean of w over every point within eps of point i
// (failed ones in the mass only), summed in index order, times C eps, over G_c. The reference the
// evaluator is compared with.
double plain_ratio(const std::vector<double>& x, const std::vector<double>& mass, const std::vector<double>& w,
                   const std::vector<std::int8_t>& failed, int i, double eps, double c, double gc) {
  double m = 0.0, mw = 0.0;
  for (std::size_t j = 0; j < mass.size(); ++j) {
    const double d0 = x[3 * j] - x[3 * i], d1 = x[3 * j + 1] - x[3 * i + 1], d2 = x[3 * j + 2] - x[3 * i + 2];
    if (d0 * d0 + d1 * d1 + d2 * d2 > eps * eps) continue;
    m += mass[j];
    if (!failed[j]) mw += mass[j] * w[j];
  }
  return c * eps * mw / m / gc;
}
}  // namespace

TEST(EigenErosion, NeighbourhoodsStayWithinABody) {
  // Two candidates 1 mm apart, eps = 10 mm, equal masses: p0 carries w, p1 none. C eps w / G_c = 1.5,
  // so p0 fails when its neighbourhood is itself (1.5 >= 1) and survives when p1 dilutes it to the
  // mean 0.75. With p0 and p1 in different bodies p1 is not p0's neighbour: p0 fails; in one body
  // it does not. p1 never fails (0.75 or 0).
  const std::vector<double> x = {0.0, 0.0, 0.0, 0.001, 0.0, 0.0};
  const std::vector<double> mass = {1.0, 1.0};
  const double eps = 0.01, c = 1.0, gc = 100.0;
  const std::vector<double> w = {1.5 * gc / (c * eps), 0.0};
  const std::vector<std::int8_t> failed = {0, 0};
  for (bool two_bodies : {true, false}) {
    otm::EigenErosion e;
    e.configure({0, 1}, {eps, eps}, {c, c}, {gc, gc}, two_bodies ? std::vector<int>{0, 1} : std::vector<int>{});
    std::vector<int> out;
    e.evaluate(x.data(), mass.data(), w.data(), failed.data(), nullptr, out);
    if (two_bodies) {
      EXPECT_EQ(out, std::vector<int>{0});
      EXPECT_DOUBLE_EQ(e.last_max_release_rate(), 1.5);
    } else {
      EXPECT_TRUE(out.empty());
      EXPECT_DOUBLE_EQ(e.last_max_release_rate(), 0.75);
    }
  }
}

TEST(EigenErosion, DecidesAsThePlainSumsInIndexOrder) {
  // evaluate() clears most points by an upper bound (C eps times the largest w in the cells about
  // them) and sums the rest over neighbour lists kept from step to step. Compared: its failures and,
  // when some point reaches G_c, its largest G / G_c against the plain O(n^2) mass-weighted sums of
  // Eq. (9) over all points in index order, which the lists are sorted to reproduce: the same
  // operations in the same order, so equal to the bit. The energy is a bump about one spot and spikes,
  // scaled so that about 40 points fail and many lie within ten percent of G_c on either side, where
  // a wrong skip would show. Then the points move (a rigid drift plus a random jitter) and the same
  // evaluator decides again: moves below half the lists' skin keep the lists, a neighbour that came
  // into the ball must still be in them; a move of several eps makes new ones.
  const int n = 4000;
  for (const double eps : {0.012, 0.04}) {
  SCOPED_TRACE("eps " + std::to_string(eps));
  const double c = 1.0, gc = 141.0;
  std::vector<double> x(3 * n), mass(n), w(n);
  std::uint64_t state = 12345;
  auto uniform = [&state]() {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * (1.0 / 9007199254740992.0);
  };
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) x[3 * i + d] = 0.1 * uniform();
    mass[i] = 0.5 + uniform();
    // A smooth bump plus isolated spikes: a spike lifts the ratio of points up to eps away, in
    // cells other than its own, which a bound that missed a cell would clear wrongly.
    const double r2 = std::pow(x[3 * i] - 0.05, 2) + std::pow(x[3 * i + 1] - 0.05, 2) + std::pow(x[3 * i + 2] - 0.05, 2);
    w[i] = std::exp(-r2 / (2.0 * 0.01 * 0.01)) * (0.3 + 1.4 * uniform()) + (i % 150 == 7 ? 40.0 * uniform() : 0.0);
  }
  std::vector<std::int8_t> failed(n, 0);
  for (int i = 0; i < n; i += 97) failed[i] = 1;  // failed points weigh in the mass only
  auto brute_ratio = [&](int i) { return plain_ratio(x, mass, w, failed, i, eps, c, gc); };
  // Scaled so that G_c falls between the 40th and 41st largest ratios: about 40 points fail and
  // their neighbours in rank lie just below.
  std::vector<double> ranked;
  for (int i = 0; i < n; ++i)
    if (!failed[i]) ranked.push_back(brute_ratio(i));
  std::sort(ranked.rbegin(), ranked.rend());
  const double scale = 2.0 / (ranked[39] + ranked[40]);
  for (double& v : w) v *= scale;
  std::vector<int> all(n);
  for (int i = 0; i < n; ++i) all[i] = i;
  otm::EigenErosion e;
  e.configure(all, std::vector<double>(n, eps), std::vector<double>(n, c), std::vector<double>(n, gc));
  auto check = [&](const char* stage, bool probe_threshold) {
    SCOPED_TRACE(stage);
    std::vector<int> expected;
    double expected_max = 0.0;
    int near_one = 0;
    for (int i = 0; i < n; ++i) {
      if (failed[i]) continue;
      const double r = brute_ratio(i);
      expected_max = std::max(expected_max, r);
      if (r >= 1.0) expected.push_back(i);
      if (std::abs(r - 1.0) < 0.1) ++near_one;
    }
    if (probe_threshold) ASSERT_GT(near_one, 5);  // the test probes the threshold
    ASSERT_FALSE(expected.empty());
    ASSERT_LT(static_cast<int>(expected.size()), n / 10);  // most points are cleared by the bound
    std::vector<int> out;
    e.evaluate(x.data(), mass.data(), w.data(), failed.data(), nullptr, out);
    std::sort(out.begin(), out.end());
    EXPECT_EQ(out, expected);
    EXPECT_EQ(e.last_max_release_rate(), expected_max);
  };
  check("first evaluation", true);
  // Within the lists' validity: in three random moves of at most u per coordinate every point moves
  // by at most 3 sqrt(3) u = 0.47 skin < skin / 2, and pairs up to 0.94 skin apart at the ball's edge
  // come in and go out (with lists of radius eps instead of eps + skin the sums miss them).
  const double skin = otm::EigenErosion::list_skin_fraction * eps, u = skin / 11.0;
  for (int step = 0; step < 3; ++step) {
    for (int k = 0; k < 3 * n; ++k) x[k] += u * (2.0 * uniform() - 1.0);
    check("small moves", false);
  }
  // Past it: new lists.
  for (int k = 0; k < 3 * n; ++k) x[k] += 0.5 * eps * (2.0 * uniform() - 1.0);
  check("large move", false);
  }
}

TEST(EigenErosion, AsksTheContactZoneOnlyOfPointsTheBoundCannotClear) {
  // A row of 200 candidates 1 mm apart, eps 1.5 mm (a neighbourhood: the point and its two
  // neighbours), equal masses; only 101-103 carry energy, so that G / G_c is 1.5 at 102, 1.2 at 101
  // and 103, 0.3 at 100 and 104 and 0 elsewhere. An exempt point (in a contact zone) may not fail and
  // counts nowhere, not even in the largest ratio: with 102 exempt, 101 and 103 fail and the largest
  // ratio is 1.2. The test of the zone (a geometric test against every rigid body) is asked only of
  // the points the bound cannot clear, the few near the energy, and of bound-cleared points only when
  // their bound would raise the largest ratio: far fewer than the candidates.
  const int n = 200;
  const double eps = 0.0015, c = 1.0, gc = 100.0, unit = gc / (c * eps);
  std::vector<double> x(3 * n, 0.0), mass(n, 1.0), w(n, 0.0);
  for (int i = 0; i < n; ++i) x[3 * i] = 0.001 * i;
  w[101] = w[103] = 0.9 * unit;
  w[102] = 2.7 * unit;
  const std::vector<std::int8_t> failed(n, 0);
  std::vector<int> all(n);
  for (int i = 0; i < n; ++i) all[i] = i;
  otm::EigenErosion free_run, exempt_run;
  free_run.configure(all, std::vector<double>(n, eps), std::vector<double>(n, c), std::vector<double>(n, gc));
  exempt_run.configure(all, std::vector<double>(n, eps), std::vector<double>(n, c), std::vector<double>(n, gc));
  std::vector<int> out_free, out_exempt;
  free_run.evaluate(x.data(), mass.data(), w.data(), failed.data(), nullptr, out_free);
  EXPECT_EQ(out_free, (std::vector<int>{101, 102, 103}));
  EXPECT_NEAR(free_run.last_max_release_rate(), 1.5, 1e-12);
  std::atomic<int> asked{0};
  exempt_run.evaluate(x.data(), mass.data(), w.data(), failed.data(),
                      [&](int p) {
                        ++asked;
                        return p == 102;
                      },
                      out_exempt);
  EXPECT_EQ(out_exempt, (std::vector<int>{101, 103}));
  EXPECT_NEAR(exempt_run.last_max_release_rate(), 1.2, 1e-12);
  EXPECT_GT(asked.load(), 0);
  EXPECT_LT(asked.load(), n / 10);
}

TEST(EigenErosion, TheSumBoundCountsOnlyTheMassStillInsideTheBall) {
  // The bound by sums (evaluate) divides by the mass certainly inside a point's ball: the mass within
  // eps - 2 d at the lists' reference positions, d the largest move since. Here heavy, energy-free
  // neighbours sit just inside the centre point's ball (0.99 eps) and then move out to 1.01 eps, a
  // move of 0.02 eps that keeps the lists (below half their skin). Inside, they hold the centre's
  // mass-weighted mean of w far below G_c; once out, its mean is that of the light points about it,
  // 1.5 G_c: it must fail. Counting the mass within eps at the reference (the heavy points' 600
  // against the light ones' 7) would clear it by the bound. Compared against the plain sums.
  const double eps = 1.0, c = 1.0, gc = 1.0, w_light = 1.5;
  std::vector<double> x = {0, 0, 0};
  std::vector<double> mass = {1.0}, w = {w_light};
  for (int axis = 0; axis < 3; ++axis)
    for (const double sign : {-1.0, 1.0}) {
      double p[3] = {0, 0, 0};
      p[axis] = 0.3 * sign;
      x.insert(x.end(), p, p + 3);
      mass.push_back(1.0);
      w.push_back(w_light);
    }
  const int first_heavy = static_cast<int>(mass.size());
  for (int axis = 0; axis < 3; ++axis)
    for (const double sign : {-1.0, 1.0}) {
      double p[3] = {0, 0, 0};
      p[axis] = 0.99 * eps * sign;
      x.insert(x.end(), p, p + 3);
      mass.push_back(100.0);
      w.push_back(0.0);
    }
  const int n = static_cast<int>(mass.size());
  std::vector<std::int8_t> failed(n, 0);
  auto brute_failures = [&]() {
    std::vector<int> out;
    for (int i = 0; i < n; ++i)
      if (plain_ratio(x, mass, w, failed, i, eps, c, gc) >= 1.0) out.push_back(i);
    return out;
  };
  std::vector<int> all(n);
  for (int i = 0; i < n; ++i) all[i] = i;
  otm::EigenErosion e;
  e.configure(all, std::vector<double>(n, eps), std::vector<double>(n, c), std::vector<double>(n, gc));
  std::vector<int> out;
  e.evaluate(x.data(), mass.data(), w.data(), failed.data(), nullptr, out);
  EXPECT_TRUE(out.empty());
  EXPECT_TRUE(brute_failures().empty());
  ASSERT_LT(0.02 * eps, 0.5 * otm::EigenErosion::list_skin_fraction * eps);  // the lists are kept
  for (int i = first_heavy; i < n; ++i)
    for (int d = 0; d < 3; ++d) x[3 * i + d] *= 1.01 / 0.99;
  out.clear();
  e.evaluate(x.data(), mass.data(), w.data(), failed.data(), nullptr, out);
  EXPECT_EQ(brute_failures(), std::vector<int>{0});
  EXPECT_EQ(out, std::vector<int>{0});
}
