#pragma once
// Rigid bodies in frictionless contact with the nodes of the deformable bodies. They translate only:
// the hammer runs in guides, supports are fixed rollers (rotation of a roller is frictionless contact
// anyway).
#include <Eigen/Dense>
#include <string>

namespace otm {

enum class RigidShape { plane, cylinder };

struct RigidBody {
  std::string name;
  RigidShape shape = RigidShape::plane;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();      // plane: a point on it; cylinder: centre
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ(); // plane: normal, solid on the opposite side; cylinder: axis
  double radius = 0.0;
  double length = 0.0;
  double mass = 0.0;                                    // > 0 free; 0 kinematic
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();   // free: current; kinematic: prescribed

  bool is_free() const { return mass > 0.0; }
  // Penetration depth (> 0 inside the solid) of x, and the outward normal along which to push it.
  double penetration(const Eigen::Vector3d& x, Eigen::Vector3d& normal) const;
  // Distance from x to the solid (0 inside it).
  double clearance(const Eigen::Vector3d& x) const;
  // An axis-aligned box [lo, hi] that holds the solid, widened so that rounding cannot leave out a
  // point penetration() puts inside: a point outside it has no penetration. False for a plane (no box).
  bool bounding_box(double lo[3], double hi[3]) const;
};

}  // namespace otm
