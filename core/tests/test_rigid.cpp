// Rigid-body geometry: penetration depth and clearance (the distance that decides the contact zone
// in which points do not erode) against distances worked out by hand.
#include <gtest/gtest.h>

#include <cmath>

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
