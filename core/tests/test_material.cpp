// Hencky elasticity against linear elasticity (small strain) and the tensile split's limits.
#include <gtest/gtest.h>

#include "otm/material.hpp"

using otm::Material;
using otm::StressState;

namespace {
Material concrete() {
  Material m;
  m.density = 2368;
  m.youngs_modulus = 31e9;
  m.poisson_ratio = 0.2;
  return m;
}
}  // namespace

TEST(Hencky, SmallStrainIsHookesLaw) {
  // sigma = lambda tr(eps) I + 2 mu eps for |eps| ~ 1e-6: the finite-strain terms are O(eps^2),
  // so the relative difference must be below ~1e-5.
  const Material m = concrete();
  Eigen::Matrix3d eps;
  eps << 1.0, 0.3, -0.2, 0.3, -0.5, 0.1, -0.2, 0.1, 0.7;
  eps *= 1e-6;
  const Eigen::Matrix3d F = Eigen::Matrix3d::Identity() + eps;  // symmetric: no rotation
  StressState s;
  ASSERT_TRUE(otm::hencky_stress(F, m, s));
  const Eigen::Matrix3d hooke =
      m.lame_lambda() * eps.trace() * Eigen::Matrix3d::Identity() + 2.0 * m.shear_modulus() * eps;
  EXPECT_LT((s.cauchy - hooke).norm(), 1e-5 * hooke.norm());
  const double w = 0.5 * (hooke.array() * eps.array()).sum();
  EXPECT_NEAR(s.energy, w, 1e-5 * w);
}

TEST(Hencky, RotationLeavesEnergyAndRotatesStress) {
  // Frame indifference: F -> R F gives the same energy and sigma -> R sigma R^T (round-off level).
  const Material m = concrete();
  Eigen::Matrix3d U;
  U << 1.01, 0.002, 0, 0.002, 0.995, 0.001, 0, 0.001, 1.003;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  StressState a, b;
  ASSERT_TRUE(otm::hencky_stress(U, m, a));
  ASSERT_TRUE(otm::hencky_stress(R * U, m, b));
  EXPECT_NEAR(a.energy, b.energy, 1e-10 * a.energy);
  EXPECT_LT((R * a.cauchy * R.transpose() - b.cauchy).norm(), 1e-9 * a.cauchy.norm());
}

TEST(Hencky, TensileEnergyVanishesInCompressionAndIsWholeInUniaxialTension) {
  Material m = concrete();
  StressState s;
  // Uniaxial compression (lateral Poisson expansion included): no principal stress is tensile.
  const double e = 1e-3;
  Eigen::Matrix3d F = Eigen::Vector3d(1 + m.poisson_ratio * e, 1 + m.poisson_ratio * e, 1 - e).asDiagonal();
  ASSERT_TRUE(otm::hencky_stress(F, m, s));
  EXPECT_EQ(s.tensile_energy, 0.0);
  // nu = 0, uniaxial tension: the one principal stress is tensile, all of W is tensile.
  m.poisson_ratio = 0.0;
  F = Eigen::Vector3d(1, 1, 1 + e).asDiagonal();
  ASSERT_TRUE(otm::hencky_stress(F, m, s));
  EXPECT_NEAR(s.tensile_energy, s.energy, 1e-12 * s.energy);
  EXPECT_GT(s.energy, 0.0);
}

TEST(Hencky, InvertedGradientIsRejected) {
  const Material m = concrete();
  StressState s;
  EXPECT_FALSE(otm::hencky_stress(Eigen::Vector3d(1, 1, -0.1).asDiagonal() * Eigen::Matrix3d::Identity(), m, s));
}
