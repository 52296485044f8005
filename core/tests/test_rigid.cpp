// Rigid-body geometry: penetration depth and clearance (the distance that decides the contact zone
// in which points do not erode) against distances worked out by hand.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "otm/rigid.hpp"

using otm::RigidBody;
using otm::RigidShape;

namespace {
RigidBody tup() {
  // The drop-weight tup: a cylinder of radius 25 mm and length 120 mm along y, centred at z = 125 mm.
  RigidBody b;
  b.shape = RigidShape::cylinder;
  b.point = Eigen::Vector3d(0.0, 0.0, 0.125);
  b.direction = Eigen::Vector3d::UnitY();
  b.radius = 0.025;
  b.length = 0.12;
  return b;
}
}  // namespace

TEST(RigidClearance, PlaneIsTheSignedDistanceClippedAtZero) {
  RigidBody floor;  // solid below z = 0
  floor.point = Eigen::Vector3d::Zero();
  floor.direction = Eigen::Vector3d::UnitZ();
  EXPECT_DOUBLE_EQ(floor.clearance(Eigen::Vector3d(0.3, -2.0, 0.04)), 0.04);
  EXPECT_DOUBLE_EQ(floor.clearance(Eigen::Vector3d(0.0, 0.0, -0.01)), 0.0);
}

TEST(RigidClearance, CylinderMantleEndCapAndRim) {
  const RigidBody b = tup();
  // Straight below the axis on the beam's top face: 125 - 25 - 100 = 0 mm, and 10 mm lower: 10 mm.
  EXPECT_NEAR(b.clearance(Eigen::Vector3d(0.0, 0.01, 0.100)), 0.0, 1e-15);
  EXPECT_NEAR(b.clearance(Eigen::Vector3d(0.0, 0.01, 0.090)), 0.010, 1e-15);
  // Off to the side at x = 30 mm, z = 100 mm: sqrt(30^2 + 25^2) - 25 mm from the mantle.
  EXPECT_NEAR(b.clearance(Eigen::Vector3d(0.030, 0.0, 0.100)), std::hypot(0.030, 0.025) - 0.025, 1e-15);
  // Beyond the end cap along the axis: 70 mm - 60 mm.
  EXPECT_NEAR(b.clearance(Eigen::Vector3d(0.0, 0.070, 0.125)), 0.010, 1e-15);
  // Past the rim: radial 5 mm and axial 10 mm outside, so the distance to the rim circle.
  EXPECT_NEAR(b.clearance(Eigen::Vector3d(0.0, 0.070, 0.095)), std::hypot(0.005, 0.010), 1e-15);
  // Inside: zero, and penetration positive there.
  Eigen::Vector3d n;
  EXPECT_EQ(b.clearance(Eigen::Vector3d(0.0, 0.0, 0.110)), 0.0);
  EXPECT_GT(b.penetration(Eigen::Vector3d(0.0, 0.0, 0.110), n), 0.0);
}

TEST(RigidBoundingBox, HoldsEveryPenetratedPointAndTouchesTheSolid) {
  // The contact pass skips the nodes outside a cylinder's box, so the box must hold every point that
  // penetration() puts inside (else a contact would be lost), and it should be the solid's own box
  // (else it prunes nothing): for a tilted cylinder, the extent along axis k is
  // length / 2 |d_k| + radius sqrt(1 - d_k^2), reached by points of its rims.
  RigidBody b = tup();
  b.direction = Eigen::Vector3d(0.3, 0.8, -0.52).normalized();
  double lo[3], hi[3];
  ASSERT_TRUE(b.bounding_box(lo, hi));
  // Points spread over a cube 20 % larger than the box: every penetrated one lies inside it.
  std::uint64_t state = 12345;
  auto uniform = [&state]() {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * (1.0 / 9007199254740992.0);
  };
  int inside = 0;
  for (int i = 0; i < 200000; ++i) {
    Eigen::Vector3d x;
    for (int k = 0; k < 3; ++k) {
      const double c = 0.5 * (lo[k] + hi[k]), half = 0.6 * (hi[k] - lo[k]);
      x[k] = c + half * (2.0 * uniform() - 1.0);
    }
    Eigen::Vector3d n;
    if (b.penetration(x, n) <= 0.0) continue;
    ++inside;
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(x[k], lo[k]);
      EXPECT_LE(x[k], hi[k]);
    }
  }
  EXPECT_GT(inside, 1000);  // (the test saw the solid)
  // Each face of the box is touched by a rim point: the largest coordinate over 3,600 rim points
  // comes within 1e-6 of the face (the padding is 1e-9 relative).
  const Eigen::Vector3d e1 = b.direction.unitOrthogonal(), e2 = b.direction.cross(e1);
  for (int k = 0; k < 3; ++k) {
    double top = -1e300, bottom = 1e300;
    for (int side = -1; side <= 1; side += 2)
      for (int j = 0; j < 1800; ++j) {
        const double phi = 2.0 * M_PI * j / 1800.0;
        const Eigen::Vector3d x = b.point + side * 0.5 * b.length * b.direction +
                                  b.radius * (std::cos(phi) * e1 + std::sin(phi) * e2);
        top = std::max(top, x[k]);
        bottom = std::min(bottom, x[k]);
      }
    EXPECT_NEAR(hi[k], top, 1e-6);
    EXPECT_NEAR(lo[k], bottom, 1e-6);
  }
  // A plane has no box.
  RigidBody floor;
  EXPECT_FALSE(floor.bounding_box(lo, hi));
}
