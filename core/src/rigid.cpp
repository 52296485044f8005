#include "otm/rigid.hpp"

#include <algorithm>
#include <cmath>

namespace otm {

double RigidBody::penetration(const Eigen::Vector3d& x, Eigen::Vector3d& normal) const {
  if (shape == RigidShape::plane) {
    normal = direction;
    return -(x - point).dot(direction);
  }
  const Eigen::Vector3d d = x - point;
  const double s = d.dot(direction);
  const Eigen::Vector3d radial = d - s * direction;
  const double r = radial.norm();
  const double depth_radial = radius - r;
  const double depth_axial = 0.5 * length - std::abs(s);
  if (depth_radial <= 0.0 || depth_axial <= 0.0) return -1.0;
  // Push out through the nearer surface: the mantle or an end cap.
  if (depth_radial <= depth_axial && r > 0.0) {
    normal = radial / r;
    return depth_radial;
  }
  normal = (s >= 0.0 ? 1.0 : -1.0) * direction;
  return depth_axial;
}

bool RigidBody::bounding_box(double lo[3], double hi[3]) const {
  if (shape != RigidShape::cylinder) return false;
  for (int k = 0; k < 3; ++k) {
    // A point of the solid is centre + s direction + rho e with |s| <= length / 2, |rho| <= radius and
    // e a unit vector normal to the axis, whose component k is at most sqrt(1 - direction_k^2).
    const double along = std::abs(direction[k]);
    const double extent = 0.5 * length * along + radius * std::sqrt(std::max(0.0, 1.0 - along * along));
    const double pad = 1e-9 * (extent + std::abs(point[k])) + 1e-300;
    lo[k] = point[k] - extent - pad;
    hi[k] = point[k] + extent + pad;
  }
  return true;
}

double RigidBody::clearance(const Eigen::Vector3d& x) const {
  if (shape == RigidShape::plane) return std::max(0.0, (x - point).dot(direction));
  const Eigen::Vector3d d = x - point;
  const double s = d.dot(direction);
  const double radial = std::max(0.0, (d - s * direction).norm() - radius);
  const double axial = std::max(0.0, std::abs(s) - 0.5 * length);
  return std::hypot(radial, axial);
}

}  // namespace otm
