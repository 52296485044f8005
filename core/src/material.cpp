#include "otm/material.hpp"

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
  // Tensile part: the work of the tensile principal stresses on the stretching principal strains,
  // 1/2 sum_i <tau_i>+ <eps_i>+. It equals W in uniaxial tension and vanishes wherever no principal
  // stress is tensile: the triaxially compressed zones under the tup and over the rollers do not
  // erode. (The spectral strain split of Miehe et al. 2010 does not give that: Poisson expansion
  // under a 100 MPa contact pressure alone would exceed the erosion threshold.)
  // Where the volume is compressed (ln J <= 0) nothing erodes: concrete does not crack under
  // confinement, and the impact wave under the tup would otherwise spall the top face.
  double tensile = 0.0;
  if (tr > 0.0)
    for (int i = 0; i < 3; ++i)
      if (tau[i] > 0.0 && eps[i] > 0.0) tensile += 0.5 * tau[i] * eps[i];
  out.tensile_energy = tensile;
  out.min_stretch = std::sqrt(b_i.minCoeff());
  return true;
}

}  // namespace otm
