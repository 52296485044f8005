// The highest vibration frequency of the discrete system, for the check of the time step against
// the stability limit of the central-difference scheme (omega_max dt < 2).
//
// Power iteration on M^-1 K, with M the lumped nodal masses and K the stiffness of the linearised
// material at the current shape functions (at t = 0, F = I: linear isotropic elasticity with the
// material's lambda and mu, exactly the tangent of the Hencky law there). The Rayleigh quotient
// u^T K u / u^T M u never exceeds omega_max^2, whatever the number of iterations, so a step it
// finds too large is too large for certain; near the limit it may underestimate by a few per cent.
#include "otm/solver.hpp"

#include <algorithm>
#include <cmath>

namespace otm {

double Simulation::highest_frequency2(int iterations) const {
  const int* off = supports_.offsets();
  const int* end = shape_end_.data();
  const int* node = shape_node_.data();
  const int N = n_nodes_;
  auto free_dof = [&](int a, int d) { return nm_[a] > mass_floor_ && !(fixed_[a] & (1u << d)); };
  // A fixed pseudo-random start (reproducible) with a component along every mode.
  std::vector<double> u(3 * N, 0.0), ku(3 * N);
  unsigned state = 12345u;
  for (int a = 0; a < N; ++a)
    for (int d = 0; d < 3; ++d) {
      state = state * 1664525u + 1013904223u;
      if (free_dof(a, d)) u[3 * a + d] = double(state >> 8) / double(1u << 24) - 0.5;
    }
  double omega2 = 0.0;
  for (int it = 0; it < iterations; ++it) {
    double mnorm2 = 0.0;
    for (int a = 0; a < N; ++a)
      for (int d = 0; d < 3; ++d) mnorm2 += nm_[a] * u[3 * a + d] * u[3 * a + d];
    if (!(mnorm2 > 0.0)) return 0.0;
    const double scale = 1.0 / std::sqrt(mnorm2);
    for (double& v : u) v *= scale;
    std::fill(ku.begin(), ku.end(), 0.0);
    for (int p = 0; p < n_points_; ++p) {
      if (failed_[p]) continue;
      Eigen::Matrix3d grad = Eigen::Matrix3d::Zero();
      for (int e = off[p]; e < end[p]; ++e) {
        if (shape_value(e) == 0.0) continue;
        const double* g = &nd_[nd_stride * static_cast<std::size_t>(e) + 1];
        const double* v = &u[3 * node[e]];
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j) grad(i, j) += v[i] * g[j];
      }
      // A kept point's gradients are Q^T g_a for its stored g_a (keep_shape_functions).
      const bool mapped = maps_gradients(p);
      Eigen::Matrix3d Q = Eigen::Matrix3d::Identity();
      if (mapped)
        for (int i = 0; i < 9; ++i) Q(i / 3, i % 3) = gradient_map_[9 * static_cast<std::size_t>(p) + i];
      if (mapped) grad = grad * Q;
      const Material& m = materials_[pmat_[p]];
      const Eigen::Matrix3d eps = 0.5 * (grad + grad.transpose());
      Eigen::Matrix3d sigma =
          m.lame_lambda() * eps.trace() * Eigen::Matrix3d::Identity() + 2.0 * m.shear_modulus() * eps;
      if (mapped) sigma = sigma * Q.transpose();
      for (int e = off[p]; e < end[p]; ++e) {
        if (shape_value(e) == 0.0) continue;
        const Eigen::Vector3d f = pV_[p] * (sigma * Eigen::Map<const Eigen::Vector3d>(&nd_[nd_stride * static_cast<std::size_t>(e) + 1]));
        for (int i = 0; i < 3; ++i) ku[3 * node[e] + i] += f[i];
      }
    }
    double rayleigh = 0.0;  // u^T K u with u^T M u = 1
    for (int a = 0; a < N; ++a)
      for (int d = 0; d < 3; ++d) {
        const int i = 3 * a + d;
        if (!free_dof(a, d)) {
          u[i] = 0.0;
          continue;
        }
        rayleigh += u[i] * ku[i];
        u[i] = ku[i] / nm_[a];  // the next iterate: M^-1 K u
      }
    omega2 = std::max(omega2, rayleigh);
  }
  return omega2;
}

}  // namespace otm
