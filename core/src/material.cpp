#include "otm/material.hpp"

#include <algorithm>
#include <cmath>

namespace otm {

namespace {

// Below this Frobenius norm of b - I the logarithm comes from its power series (at most 12 terms),
// above it from the spectral decomposition. Concrete stays far below it everywhere but in the points
// a crack is about to fail.
constexpr double series_limit = 0.05;

// A symmetric 3x3 matrix by its upper triangle.
struct Sym3 {
  double xx, yy, zz, xy, yz, xz;
};

// a b for symmetric a and b that commute (polynomials in one matrix): the product is symmetric, so
// its upper triangle is all there is to compute.
inline Sym3 commuting_product(const Sym3& a, const Sym3& b) {
  return {a.xx * b.xx + a.xy * b.xy + a.xz * b.xz, a.xy * b.xy + a.yy * b.yy + a.yz * b.yz,
          a.xz * b.xz + a.yz * b.yz + a.zz * b.zz, a.xx * b.xy + a.xy * b.yy + a.xz * b.yz,
          a.xy * b.xz + a.yy * b.yz + a.yz * b.zz, a.xx * b.xz + a.xy * b.yz + a.xz * b.zz};
}

// ln(I + X) = sum_k (-1)^(k+1) X^k / k for |X| < 1, in Horner form, with as many terms as make the
// first one left out, |X|^(n+1) / (n+1), smaller than an ulp of the first, |X| (x_norm = |X|_F).
Sym3 log_one_plus(const Sym3& X, double x_norm) {
  int n = 1;
  for (double power = x_norm; power > 1.1e-16 * (n + 1) && n < 40; power *= x_norm) ++n;
  const double c_n = (n % 2 ? 1.0 : -1.0) / n;
  Sym3 P{c_n, c_n, c_n, 0.0, 0.0, 0.0};
  for (int k = n - 1; k >= 1; --k) {
    const Sym3 XP = commuting_product(X, P);
    const double c = (k % 2 ? 1.0 : -1.0) / k;
    P = {XP.xx + c, XP.yy + c, XP.zz + c, XP.xy, XP.yz, XP.xz};
  }
  return commuting_product(X, P);
}

// The eigenvalues of a symmetric 3x3 matrix, ascending, from the trigonometric solution of its
// characteristic cubic (Smith 1961, Commun. ACM 4(4):168; with atan2 instead of acos, as Eigen's
// computeDirect does, so that the angle keeps its digits near a double eigenvalue).
Eigen::Vector3d symmetric_eigenvalues(const Sym3& a) {
  const double q = (a.xx + a.yy + a.zz) / 3.0;
  const double dx = a.xx - q, dy = a.yy - q, dz = a.zz - q;
  const double off2 = a.xy * a.xy + a.yz * a.yz + a.xz * a.xz;
  const double p2 = (dx * dx + dy * dy + dz * dz + 2.0 * off2) / 6.0;
  if (!(p2 > 0.0)) return Eigen::Vector3d::Constant(q);
  const double p = std::sqrt(p2);
  // det((A - q I) / p) / 2, in [-1, 1] up to rounding
  const double det = dx * (dy * dz - a.yz * a.yz) - a.xy * (a.xy * dz - a.yz * a.xz) + a.xz * (a.xy * a.yz - dy * a.xz);
  const double r = std::clamp(det / (2.0 * p2 * p), -1.0, 1.0);
  const double phi = std::atan2(std::sqrt(std::max(0.0, 1.0 - r * r)), r) / 3.0;
  const double c = std::cos(phi), s = std::sin(phi), root3 = std::sqrt(3.0);
  return {q - p * (c + root3 * s), q - p * (c - root3 * s), q + 2.0 * p * c};
}

// The stress from the principal logarithmic strains eps_i and the frame; and the scalars of the state.
void principal_state(const Eigen::Vector3d& eps, const Material& m, StressState& out) {
  const double mu = m.shear_modulus(), lam = m.lame_lambda();
  const double tr = eps.sum();
  const Eigen::Vector3d tau = 2.0 * mu * eps + Eigen::Vector3d::Constant(lam * tr);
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
  out.min_stretch = out.stretch_upper = std::exp(eps.minCoeff());
  out.principal_known = true;
}

// Absolute slack on the bounds of the smallest eigenvalue of eps: covers the rounding of the cubic's
// solution (a few ulp of |eps| <= 0.03 on the series' side) and of the exponential (an ulp of 1).
constexpr double principal_slack = 1e-12;

// Whether the principal strains' sum, as the cubic's solution rounds it, can be positive: the exact
// sum is tr eps, and the eigenvalues carry a few ulp of |eps|_F each.
inline bool trace_may_be_positive(double tr, double e_norm) { return tr > -1e-12 * e_norm; }

// The smallest stretch exp(lambda_min(eps)) bounded without the eigenvalues: Gershgorin's circles
// below (exp x >= 1 + x), the smallest diagonal element above (a Rayleigh quotient;
// exp x <= 1 / (1 - x) for x < 1).
void bound_min_stretch(double xx, double yy, double zz, double xy, double yz, double xz, StressState& out) {
  const double lower = std::min({xx - std::abs(xy) - std::abs(xz), yy - std::abs(xy) - std::abs(yz),
                                 zz - std::abs(xz) - std::abs(yz)});
  const double upper = std::min({xx, yy, zz});
  out.min_stretch = 1.0 + (lower - principal_slack);
  out.stretch_upper = 1.0 / (1.0 - (upper + principal_slack));
  out.principal_known = false;
}

// The state from the spectral decomposition of b = F F^T (J = det F > 0), at any strain.
void spectral_state(const Eigen::Matrix3d& b, double J, const Material& m, StressState& out) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
  eig.computeDirect(b);
  const Eigen::Vector3d b_i = eig.eigenvalues().cwiseMax(1e-300);
  const Eigen::Vector3d eps = 0.5 * b_i.array().log().matrix();
  const double mu = m.shear_modulus(), lam = m.lame_lambda();
  const double tr = eps.sum();
  // Kirchhoff stress is coaxial with b for isotropic elasticity: tau_i = 2 mu eps_i + lambda tr eps.
  const Eigen::Vector3d tau = 2.0 * mu * eps + Eigen::Vector3d::Constant(lam * tr);
  out.cauchy = eig.eigenvectors() * (tau / J).asDiagonal() * eig.eigenvectors().transpose();
  out.energy = mu * eps.squaredNorm() + 0.5 * lam * tr * tr;
  principal_state(eps, m, out);
}

}  // namespace

bool hencky_stress(const Eigen::Matrix3d& F, const Material& m, StressState& out, const PrincipalNeeds& needs) {
  const double J = F.determinant();
  if (!(J > 0.0)) return false;
  const Eigen::Matrix3d b = F * F.transpose();
  const double mu = m.shear_modulus();
  const double lam = m.lame_lambda();
  const Sym3 X{b(0, 0) - 1.0, b(1, 1) - 1.0, b(2, 2) - 1.0, b(0, 1), b(1, 2), b(0, 2)};
  const double x_norm =
      std::sqrt(X.xx * X.xx + X.yy * X.yy + X.zz * X.zz + 2.0 * (X.xy * X.xy + X.yz * X.yz + X.xz * X.xz));
  if (x_norm <= series_limit) {
    // eps = 1/2 ln b as a matrix, without the eigenvectors: tau = 2 mu eps + lambda tr(eps) I is a
    // polynomial in eps, and W, the tensile part and the smallest stretch need only eps's eigenvalues.
    // (230 against 325 ns per point on this machine's AMD EPYC, one thread, random F at strains of
    // 1e-4 to 1e-3; both give eps to the rounding of b - I.)
    const Sym3 L = log_one_plus(X, x_norm);
    const Sym3 e{0.5 * L.xx, 0.5 * L.yy, 0.5 * L.zz, 0.5 * L.xy, 0.5 * L.yz, 0.5 * L.xz};
    const double tr = e.xx + e.yy + e.zz;
    const double scale = 1.0 / J;
    const double d = lam * tr;
    out.cauchy << (2.0 * mu * e.xx + d) * scale, 2.0 * mu * e.xy * scale, 2.0 * mu * e.xz * scale,
        2.0 * mu * e.xy * scale, (2.0 * mu * e.yy + d) * scale, 2.0 * mu * e.yz * scale, 2.0 * mu * e.xz * scale,
        2.0 * mu * e.yz * scale, (2.0 * mu * e.zz + d) * scale;
    out.energy = mu * (e.xx * e.xx + e.yy * e.yy + e.zz * e.zz + 2.0 * (e.xy * e.xy + e.yz * e.yz + e.xz * e.xz)) +
                 0.5 * lam * tr * tr;
    // |eps|_F = |ln(I + X)|_F / 2, about |X|_F / 2 at these strains: the trace test's margin is
    // a thousand times the eigenvalues' rounding, so the approximation does not matter.
    const double e_norm = 0.5 * x_norm;
    if (needs.tensile && trace_may_be_positive(tr, e_norm)) {
      principal_state(symmetric_eigenvalues(e), m, out);
      return true;
    }
    out.tensile_energy = 0.0;
    bound_min_stretch(e.xx, e.yy, e.zz, e.xy, e.yz, e.xz, out);
    if (out.min_stretch < needs.stretch_below) principal_state(symmetric_eigenvalues(e), m, out);
    return true;
  }
  spectral_state(b, J, m, out);
  return true;
}

bool hencky_stress_spectral(const Eigen::Matrix3d& F, const Material& m, StressState& out) {
  const double J = F.determinant();
  if (!(J > 0.0)) return false;
  spectral_state(F * F.transpose(), J, m, out);
  return true;
}

}  // namespace otm
