#pragma once
// Isotropic Hencky (logarithmic-strain) elasticity: W = mu |eps|^2 + lambda/2 (tr eps)^2 with
// eps = 1/2 ln(F F^T). At small strain it is linear elasticity with the given E and nu; at finite
// strain it is frame-indifferent. Its principal form makes the tension/compression split of the
// stored energy that eigen-erosion needs exact and cheap (see tensile_energy below).
#include <Eigen/Dense>

namespace otm {

struct Material {
  double density = 0.0;          // kg/m^3, reference
  double youngs_modulus = 0.0;   // Pa
  double poisson_ratio = 0.0;
  bool fracture = false;         // eigen-erosion enabled for this material
  double fracture_energy = 0.0;  // G_c, J/m^2
  double epsilon = 0.0;          // m, eigen-erosion neighbourhood radius
  double erosion_constant = 1.0; // C of Eq. (9)

  double shear_modulus() const { return youngs_modulus / (2.0 * (1.0 + poisson_ratio)); }
  double lame_lambda() const {
    return youngs_modulus * poisson_ratio / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio));
  }
  double p_wave_modulus() const { return lame_lambda() + 2.0 * shear_modulus(); }
};

struct StressState {
  Eigen::Matrix3d cauchy;     // Pa
  double energy;              // J per unit reference volume
  double tensile_energy;      // J per unit reference volume, driven by tensile principal stresses
  double min_stretch;         // smallest principal stretch, for the time-step estimate
};

// Returns false when det F <= 0 (no meaningful state). Where |F F^T - I|_F <= 0.05 (everywhere in
// concrete short of failure) eps comes from the power series of the matrix logarithm and only its
// eigenvalues from the characteristic cubic; beyond, from the spectral decomposition.
bool hencky_stress(const Eigen::Matrix3d& F, const Material& m, StressState& out);
// The same state from the spectral decomposition of F F^T at any strain (the reference form).
bool hencky_stress_spectral(const Eigen::Matrix3d& F, const Material& m, StressState& out);

}  // namespace otm
