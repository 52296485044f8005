// Local maximum-entropy (LME) shape functions, Arroyo & Ortiz (2006):
//   N_a(x) = exp(-beta |x - x_a|^2 + lambda* . (x - x_a)) / Z(x, lambda*),
//   lambda* = argmin log Z,   beta = gamma / h^2,
//   grad N_a = -N_a J^-1 (x - x_a),   J = d r / d lambda,   r = sum_a N_a (x - x_a).
// See docs/lme.md for the method, the safeguards and the measured cost.
#pragma once

#include <cstdint>

namespace otm {

// Most nodes one point may have inside its support radius. The solver keeps its
// work arrays on the stack (no heap allocation per call); a point with more
// supporting nodes fails with LmeStatus::too_many_nodes. 512 covers gamma = 0.8
// with support_tolerance = 1e-6 on a cubic lattice (about 300 nodes).
constexpr int lme_max_support = 512;

struct LmeSettings {
  double gamma = 1.8;               // beta = gamma / h^2
  double support_tolerance = 1e-6;  // support truncated where exp(-beta r^2) < tolerance
  double newton_tolerance = 1e-12;  // on |r| / h, r = sum_a N_a (x - x_a)
  int max_iterations = 50;
  // false: N only, for points that carry mass and momentum but no stress (failed points), whose
  // gradients nothing reads: grad N written as zeros, no gradient norms, and no factor of J at the
  // final iterate (which only the gradients use), so a converged solve reports converged whatever
  // J's conditioning. N, lambda, the iterations and the residual are those of the full solve.
  bool gradients = true;
};

// Radius beyond which exp(-beta r^2) < support_tolerance: sqrt(-ln(tol) / beta).
// Returns NaN when beta <= 0 or the tolerance is not in (0, 1).
double lme_support_radius(double beta, double support_tolerance);

enum class LmeStatus : std::int8_t {
  converged = 0,       // |r| / h < newton_tolerance and J positive definite
  not_converged = 1,   // max_iterations reached, or the line search stalled (e.g. x outside the hull)
  singular = 2,        // |r| small but J (numerically) singular: the support nodes are coplanar
  no_support = 3,      // no candidate node within the support radius
  too_many_nodes = 4,  // more than lme_max_support nodes within the support radius
  bad_input = 5,       // K < 0, h not finite and > 0, or settings out of range
};

const char* lme_status_name(LmeStatus status);

struct LmeResult {
  int iterations = 0;       // Newton steps taken
  bool converged = false;
  double residual = 0.0;    // |r| / h at the returned lambda (finite; +inf only for bad_input/no_support)
  int support_count = 0;    // candidates inside the support radius (those with N_a computed)
  LmeStatus status = LmeStatus::bad_input;
  double grad2_max = 0.0;   // max_a |grad N_a|^2 over the candidates written
  int written = 0;          // support entries lme_evaluate_support wrote (0 when nothing was computed)
  double grad_norm_sum = 0.0;  // sum of |grad N_a| over the written entries in order (when grad_norm is asked for)
};

// dx: K rows (x - x_a) row-major for K candidate nodes; h: the nodal spacing at x (beta = gamma/h^2);
// lambda[3]: in = warm start, out = solution (1/m). Writes N[K] and dN[3K] (row-major, grad N_a).
// Candidates outside the support radius get N = dN = 0. Never returns converged = true unless
// |r|/h < newton_tolerance; a point outside the convex hull of its support gives converged = false
// with finite N, dN and lambda (the last iterate; dN then uses the regularised J).
// stride: doubles from one candidate's N (and grad N) to the next's; 0 means the packed rows above
// (N[a], dN[3a..3a+2]). With stride 4 and dN = N + 1 the output is interleaved (N, grad N) per node.
// grad_norm (K, may be null): |grad N_a| per candidate, written in the same pass.
// Thread-safe, no heap allocation, no exceptions.
LmeResult lme_evaluate(const double* dx, int K, double h, const LmeSettings& s,
                       double* lambda, double* N, double* dN, int stride = 0,
                       double* grad_norm = nullptr);

// The same solve, writing only the support (the candidates inside the support radius), in candidate
// order: for i < result.written, support[i] is the candidate's position in dx (ascending), out[stride i]
// its N, out[stride i + 1 .. + 3] its grad N and grad_norm[i] (may be null) |grad N|. stride >= 4;
// out, support and grad_norm hold room for min(K, lme_max_support) entries. What the solver keeps:
// the passes over a point's nodes then run over the nodes that carry something, without a test per
// candidate (in the paper's scene about 7 % of the candidates lie in the skin, outside the radius,
// and a few are blocked by the crack).
LmeResult lme_evaluate_support(const double* dx, int K, double h, const LmeSettings& s, double* lambda,
                               double* out, int stride, int* support, double* grad_norm = nullptr);

// The same as lme_evaluate_support for the point x and the candidate nodes node_x[3 * candidates[j]]
// (j < K), with the offsets x - x_a taken here (the same bits as passing them): candidate j with
// left_out[j] != 0 (left_out may be null) is not in the solve, and support[i] is the node's index
// candidates[j] instead of a position. What the solver calls: no offset rows to write and read back.
LmeResult lme_evaluate_nodes(const double* x, const double* node_x, const int* candidates,
                             const std::uint8_t* left_out, int K, double h, const LmeSettings& s, double* lambda,
                             double* out, int stride, int* support, double* grad_norm = nullptr);

// The sums over the support run in this many interleaved partial sums (entry i adds to partial sum
// i % lme_sum_lanes; they are combined as (0 + 1) + (2 + 3)), so that the bits of the shape functions
// do not depend on the vector instructions the CPU has (lme.cpp).
constexpr int lme_sum_lanes = 4;
// The exponential the weights use: exp(d) within 2 ulp of std::exp for -300 < d <= 0, and 0 for
// d <= -300 (weights below 5e-131 of the largest are dropped, lme.cpp) (for tests that rebuild the
// weights bit for bit).
double lme_exp_nonpositive(double d);

}  // namespace otm
