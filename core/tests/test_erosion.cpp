// Eigen-erosion neighbourhoods with several bodies (otm/erosion.hpp).
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "otm/erosion.hpp"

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
