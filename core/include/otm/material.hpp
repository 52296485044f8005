#pragma once
// Isotropic Hencky (logarithmic-strain) elasticity: W = mu |eps|^2 + lambda/2 (tr eps)^2 with
// eps = 1/2 ln(F F^T). At small strain it is linear elasticity with the given E and nu; at finite
// strain it is frame-indifferent. Its principal form makes the tension/compression split of the
// stored energy that eigen-erosion needs exact and cheap (see tensile_energy below).
#include <Eigen/Dense>
#include <limits>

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
  // The smallest principal stretch, for the time-step estimate: exact when principal_known, else
  // min_stretch <= it <= stretch_upper (its value as the exact evaluation would round it).
  double min_stretch;
  double stretch_upper;
  bool principal_known;
};

// What a caller needs of the principal strains, whose eigenvalues (an atan2, a sine and a cosine)
// are half the cost of the small-strain state. Without them the stress and W are the same numbers;
// the tensile energy is then 0 where the strain's trace is certainly not positive (the value the
// principal form gives) or where tensile is false (a point that cannot fail: nothing reads it), and
// the smallest stretch is bounded (Gershgorin's circles and the diagonal) unless that lower bound is
// below stretch_below.
struct PrincipalNeeds {
  bool tensile = true;
  double stretch_below = std::numeric_limits<double>::infinity();
};

// Returns false when det F <= 0 (no meaningful state). Where |F F^T - I|_F <= 0.05 (everywhere in
// concrete short of failure) eps comes from the power series of the matrix logarithm and only its
// eigenvalues from the characteristic cubic, where needs asks for them; beyond, from the spectral
// decomposition (which gives them anyway).
bool hencky_stress(const Eigen::Matrix3d& F, const Material& m, StressState& out, const PrincipalNeeds& needs = {});
// The same state from the spectral decomposition of F F^T at any strain (the reference form).
bool hencky_stress_spectral(const Eigen::Matrix3d& F, const Material& m, StressState& out);

}  // namespace otm
