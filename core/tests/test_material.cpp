// Hencky elasticity against linear elasticity (small strain) and the tensile split's limits.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>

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

// Random deformation gradients R (I + E): |E| entries of 10^(lowest + decades u), u uniform in [0, 1],
// times a uniform in [-1, 1], and a rotation by up to a radian about a random axis (a fixed linear
// congruential sequence, so that every run tests the same gradients).
struct RandomGradients {
  std::uint64_t state;
  double uniform() {  // in [-1, 1)
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<double>(state >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
  }
  Eigen::Matrix3d rotation() {
    return Eigen::AngleAxisd(uniform(), Eigen::Vector3d(uniform(), uniform(), uniform() + 2.0).normalized())
        .toRotationMatrix();
  }
  Eigen::Matrix3d next(double lowest, double decades) {
    const double scale = std::pow(10.0, lowest + decades * (0.5 + 0.5 * uniform()));
    Eigen::Matrix3d E;
    for (int i = 0; i < 9; ++i) E.data()[i] = scale * uniform();
    const Eigen::Matrix3d R = rotation();
    return R * (Eigen::Matrix3d::Identity() + E);
  }
};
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

TEST(Hencky, SeriesFormIsTheLogarithmOfAStretch) {
  // A pure stretch F = diag(1 + a_i): b = diag((1 + a_i)^2) and eps_i = ln(1 + a_i) exactly, so the
  // stress, W and the tensile part follow in closed form from std::log1p, independently of both
  // forms of hencky_stress. Strains 1e-6 to 2e-2 (|b - I| up to 0.04, the series' side of its
  // limit). eps is found to a few ulp of b - I's entries (~1e-16 absolute), so the stress to
  // 50 ulp of E, the energy to 50 ulp of E |eps|.
  const Material m = concrete();
  const double mu = m.shear_modulus(), lam = m.lame_lambda(), ulp = 2.2e-16;
  for (const double scale : {1e-6, 1e-4, 1e-3, 2e-2}) {
    const Eigen::Vector3d a = scale * Eigen::Vector3d(1.0, -0.35, 0.6);
    StressState s;
    ASSERT_TRUE(otm::hencky_stress(Eigen::Matrix3d(a.array().matrix().asDiagonal()) + Eigen::Matrix3d::Identity(), m, s));
    const Eigen::Vector3d eps(std::log1p(a[0]), std::log1p(a[1]), std::log1p(a[2]));
    const double tr = eps.sum(), J = (1 + a[0]) * (1 + a[1]) * (1 + a[2]);
    double tensile = 0.0;
    for (int i = 0; i < 3; ++i) {
      const double tau = 2 * mu * eps[i] + lam * tr;
      EXPECT_NEAR(s.cauchy(i, i), tau / J, 50 * ulp * m.youngs_modulus);
      if (tr > 0 && tau > 0 && eps[i] > 0) tensile += 0.5 * tau * eps[i];
    }
    EXPECT_NEAR(s.cauchy(0, 1), 0.0, 50 * ulp * m.youngs_modulus);
    const double w = mu * eps.squaredNorm() + 0.5 * lam * tr * tr;
    EXPECT_NEAR(s.energy, w, 50 * ulp * m.youngs_modulus * eps.norm());
    EXPECT_NEAR(s.tensile_energy, tensile, 50 * ulp * m.youngs_modulus * eps.norm());
    EXPECT_NEAR(s.min_stretch, 1 + a.minCoeff(), 4 * ulp);
  }
}

TEST(Hencky, SeriesAndSpectralFormsAgree) {
  // Below |b - I| = 0.05 hencky_stress takes eps from the power series and the eigenvalues of the
  // cubic, beyond it from the decomposition (hencky_stress_spectral). On 2,000 random gradients
  // (rotation by up to about a radian times a stretch of 1e-6 to 2e-2) both must give the same state
  // to the rounding of b - I (~1e-16 absolute in eps, which neither form can beat): stress within
  // 100 ulp of E, energies within 100 ulp of E |eps|, smallest stretch within 10 ulp. (An error in
  // a series term or an eigenvalue branch moves them by orders of magnitude more.)
  const Material m = concrete();
  const double ulp = 2.2e-16;
  RandomGradients random{7};
  int series_side = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Matrix3d F = random.next(-6.0, 4.3);
    StressState a, b;
    ASSERT_TRUE(otm::hencky_stress(F, m, a));
    ASSERT_TRUE(otm::hencky_stress_spectral(F, m, b));
    if ((F * F.transpose() - Eigen::Matrix3d::Identity()).norm() <= 0.05) ++series_side;
    const double eps_scale = std::sqrt(b.energy / m.shear_modulus()) + 1e-300;
    EXPECT_LT((a.cauchy - b.cauchy).norm(), 100 * ulp * m.youngs_modulus);
    EXPECT_NEAR(a.energy, b.energy, 100 * ulp * m.youngs_modulus * eps_scale);
    EXPECT_NEAR(a.tensile_energy, b.tensile_energy, 100 * ulp * m.youngs_modulus * eps_scale);
    EXPECT_NEAR(a.min_stretch, b.min_stretch, 10 * ulp);
  }
  EXPECT_GT(series_side, 1500);  // the series' side is what is compared
}

TEST(Hencky, LeftOutPrincipalStrainsChangeNothingRead) {
  // update_stress asks for the principal strains only where the tensile energy is read and may be
  // positive, or where the stretch could set the step (PrincipalNeeds). Without them the stress and W
  // must be the very same numbers (bit for bit: the same series gives them), the tensile energy 0
  // exactly where the full state's is 0 or not asked for, and the smallest stretch bracketed by the
  // bounds, which must hold for every gradient (not to a tolerance: spacing_step relies on it). The
  // strains span compression and tension, 1e-7 to 1e-2 (the series' side), at random rotations; a
  // bound off by the missing exponential's curvature or a sign would fail within the first hundred.
  const Material m = concrete();
  RandomGradients random{11};
  int bounded = 0, compressed = 0;
  double widest = 0.0;
  for (int k = 0; k < 4000; ++k) {
    const Eigen::Matrix3d F = random.next(-7.0, 5.0);
    StressState full, tensile_only, neither;
    ASSERT_TRUE(otm::hencky_stress(F, m, full));
    ASSERT_TRUE(full.principal_known);
    otm::PrincipalNeeds tensile;
    tensile.stretch_below = 0.0;  // any lower bound is above: the stretch alone never asks
    otm::PrincipalNeeds none = tensile;
    none.tensile = false;
    ASSERT_TRUE(otm::hencky_stress(F, m, tensile_only, tensile));
    ASSERT_TRUE(otm::hencky_stress(F, m, neither, none));
    for (const StressState* s : {&tensile_only, &neither}) {
      for (int i = 0; i < 9; ++i) ASSERT_EQ(s->cauchy.data()[i], full.cauchy.data()[i]);
      ASSERT_EQ(s->energy, full.energy);
      if (s->principal_known) {
        ASSERT_EQ(s->min_stretch, full.min_stretch);
        ASSERT_EQ(s->tensile_energy, full.tensile_energy);
        continue;
      }
      ++bounded;
      ASSERT_LE(s->min_stretch, full.min_stretch);
      ASSERT_GE(s->stretch_upper, full.min_stretch);
      widest = std::max(widest, s->stretch_upper - s->min_stretch);
    }
    // Asked for the tensile energy, it is exact whether or not the eigenvalues were needed for it.
    ASSERT_EQ(tensile_only.tensile_energy, full.tensile_energy);
    if (!tensile_only.principal_known) ++compressed;
    ASSERT_EQ(neither.principal_known ? neither.tensile_energy : 0.0, neither.tensile_energy);
  }
  // Near a zero trace, where the left-out eigenvalues' sum could round to either side: volume
  // changes ln J of 1e-10 to 1e-3 of the strain, both signs, on a shear of 1e-3.
  for (int k = 0; k < 400; ++k) {
    const double shear = 1e-3, volume = (k % 2 ? 1.0 : -1.0) * shear * std::pow(10.0, -10.0 + 7.0 * k / 400.0);
    const Eigen::Vector3d stretches(1.0 + shear, 1.0 - shear, std::exp(volume) / ((1.0 + shear) * (1.0 - shear)));
    const Eigen::Matrix3d F = random.rotation() * stretches.asDiagonal();
    StressState full, tensile_only;
    otm::PrincipalNeeds tensile;
    tensile.stretch_below = 0.0;
    ASSERT_TRUE(otm::hencky_stress(F, m, full));
    ASSERT_TRUE(otm::hencky_stress(F, m, tensile_only, tensile));
    ASSERT_EQ(tensile_only.tensile_energy, full.tensile_energy) << "ln J " << volume;
    if (volume > 0.0) ASSERT_GT(full.tensile_energy, 0.0);
  }
  EXPECT_GT(compressed, 1000);  // about half the strains have a negative trace
  EXPECT_GT(bounded, 5000);
  EXPECT_LT(widest, 0.1);       // bounds, not the whole line: |eps| < 0.03 here
  // Asked for the stretch (a lower bound below stretch_below), the eigenvalues come back.
  StressState s;
  otm::PrincipalNeeds need_stretch;
  need_stretch.tensile = false;
  need_stretch.stretch_below = 2.0;
  ASSERT_TRUE(otm::hencky_stress(Eigen::Vector3d(1.001, 0.999, 1.0).asDiagonal() * Eigen::Matrix3d::Identity(), m, s,
                                 need_stretch));
  EXPECT_TRUE(s.principal_known);
  EXPECT_NEAR(s.min_stretch, 0.999, 1e-15);
}
