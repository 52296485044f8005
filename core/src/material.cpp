#include "otm/material.hpp"

#include <algorithm>
#include <cmath>

namespace otm {

bool hencky_stress(const Eigen::Matrix3d& F, const Material& m, StressState& out) {
  const double J = F.determinant();
  if (!(J > 0.0)) return false;
  const Eigen::Matrix3d b = F * F.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(b);
  const Eigen::Vector3d b_i = eig.eigenvalues().cwiseMax(1e-300);
  const Eigen::Vector3d eps = 0.5 * b_i.array().log().matrix();
  const double mu = m.shear_modulus();
  const double lam = m.lame_lambda();
  const double tr = eps.sum();
  // Kirchhoff stress is coaxial with b for isotropic elasticity: tau_i = 2 mu eps_i + lambda tr eps.
  const Eigen::Vector3d tau = 2.0 * mu * eps + Eigen::Vector3d::Constant(lam * tr);
  out.cauchy = eig.eigenvectors() * (tau / J).asDiagonal() * eig.eigenvectors().transpose();
  out.energy = mu * eps.squaredNorm() + 0.5 * lam * tr * tr;
  // Spectral split (Miehe, Hofacker & Welschinger 2010, on the logarithmic strain): only positive
  // principal strains and positive volume change drive erosion, so the crushed zone under the tup,
  // which stores much energy in compression, does not erode.
  const Eigen::Vector3d eps_pos = eps.cwiseMax(0.0);
  const double tr_pos = std::max(tr, 0.0);
  out.tensile_energy = mu * eps_pos.squaredNorm() + 0.5 * lam * tr_pos * tr_pos;
  out.min_stretch = std::sqrt(b_i.minCoeff());
  return true;
}

}  // namespace otm
