// Tests of the local max-ent shape functions (otm/lme.hpp).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "otm/lme.hpp"

namespace {

constexpr double kH = 0.01;  // nodal spacing, m (a realistic OTM spacing, not 1, to test scaling)
const double kOrigin[3] = {0.3, -0.1, 0.05};  // off the origin, so absolute coordinates matter

// n^3 cubic lattice of spacing kH. With jitter > 0 every coordinate is perturbed by up to
// jitter*kH, except along the axes where the node sits on the boundary: boundary nodes only
// slide within their face (edge nodes along their edge, corners stay), so the convex hull
// stays the box [0, (n-1) h]^3 and "0.05 h inside a face" is well defined.
std::vector<double> lattice(int n, double jitter, unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-jitter, jitter);
  std::vector<double> x;
  x.reserve(3 * n * n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k) {
        const int ijk[3] = {i, j, k};
        for (int d = 0; d < 3; ++d) {
          const bool boundary = ijk[d] == 0 || ijk[d] == n - 1;
          const double jit = (jitter > 0.0 && !boundary) ? u(rng) : 0.0;
          x.push_back(kOrigin[d] + kH * (ijk[d] + jit));
        }
      }
  return x;
}

// Position given in lattice units (multiples of h from the first node).
std::vector<double> at(double a, double b, double c) {
  return {kOrigin[0] + kH * a, kOrigin[1] + kH * b, kOrigin[2] + kH * c};
}

std::vector<double> offsets_to(const std::vector<double>& nodes, const std::vector<double>& x) {
  std::vector<double> dx(nodes.size());
  for (size_t a = 0; a < nodes.size() / 3; ++a)
    for (int d = 0; d < 3; ++d) dx[3 * a + d] = x[d] - nodes[3 * a + d];
  return dx;
}

struct Eval {
  otm::LmeResult res;
  std::vector<double> N, dN;
  double lambda[3];
};

Eval evaluate(const std::vector<double>& nodes, const std::vector<double>& x,
              const otm::LmeSettings& s, const double* lambda0 = nullptr) {
  Eval e;
  const std::vector<double> dx = offsets_to(nodes, x);
  const int K = static_cast<int>(nodes.size() / 3);
  e.N.assign(K, -1.0);
  e.dN.assign(3 * K, -1.0);
  for (int d = 0; d < 3; ++d) e.lambda[d] = lambda0 ? lambda0[d] : 0.0;
  e.res = otm::lme_evaluate(dx.data(), K, kH, s, e.lambda, e.N.data(), e.dN.data());
  return e;
}

bool all_finite(const Eval& e) {
  for (double v : e.N)
    if (!std::isfinite(v)) return false;
  for (double v : e.dN)
    if (!std::isfinite(v)) return false;
  return std::isfinite(e.lambda[0]) && std::isfinite(e.lambda[1]) && std::isfinite(e.lambda[2]) &&
         std::isfinite(e.res.residual);
}

// The 11^3 lattice spans 10 h: gamma = 0.8 has a support radius of 4.16 h, so the "deep"
// point at 5.3 h sees an untruncated ball and the face/edge/corner points see only the hull.
struct Location {
  const char* name;
  double a, b, c;
};
const Location kLocations[] = {
    {"deep", 5.3, 4.9, 5.15},
    {"face", 0.05, 5.3, 4.8},
    {"edge", 0.05, 0.05, 5.2},
    {"corner", 0.05, 0.05, 0.05},
    {"corner_far", 9.95, 9.95, 0.05},
};

TEST(LmeShape, ConsistencyOnLatticesNearTheHull) {
  for (double jitter : {0.0, 0.2}) {
    const std::vector<double> nodes = lattice(11, jitter);
    for (double gamma : {0.8, 1.8, 3.0, 4.0}) {
      otm::LmeSettings s;
      s.gamma = gamma;
      for (const Location& loc : kLocations) {
        SCOPED_TRACE("jitter " + std::to_string(jitter) + " gamma " + std::to_string(gamma) +
                     " at " + loc.name);
        const std::vector<double> x = at(loc.a, loc.b, loc.c);
        const Eval e = evaluate(nodes, x, s);
        ASSERT_TRUE(e.res.converged) << otm::lme_status_name(e.res.status);
        ASSERT_TRUE(all_finite(e));
        double sum = 0.0, rep[3] = {0, 0, 0}, gsum[3] = {0, 0, 0};
        double G[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
        const int K = static_cast<int>(e.N.size());
        for (int a = 0; a < K; ++a) {
          sum += e.N[a];
          for (int i = 0; i < 3; ++i) {
            const double xa = nodes[3 * a + i] - x[i];  // node relative to x
            rep[i] += e.N[a] * xa;
            gsum[i] += e.dN[3 * a + i];
            for (int j = 0; j < 3; ++j) G[i][j] += xa * e.dN[3 * a + j];
          }
        }
        // Partition of unity: N = w / sum(w) exactly, so only the rounding of the ~300-term
        // sum remains (<= K eps ~ 1e-13): 1e-12 is the brief's tolerance.
        EXPECT_NEAR(sum, 1.0, 1e-12);
        // Linear reproduction |sum N_a x_a - x| / h is the Newton residual, < 1e-12 by the
        // convergence test; re-summing here in another order adds ~1e-14, hence 2e-12.
        const double rep_norm = std::sqrt(rep[0] * rep[0] + rep[1] * rep[1] + rep[2] * rep[2]) / kH;
        EXPECT_LT(rep_norm, 2e-12);
        // sum_a (x_a - x) (x) grad N_a = I + r (J^-1 r)^T and h sum_a grad N_a = -J^-1 r / h:
        // both O(|r| / lambda_min(J)) with |r| < 1e-12 h: 1e-10 (the brief's bound) leaves room
        // for lambda_min(J) down to 0.01 h^2. Measured worst over all cases: 2.0e-11 (face),
        // with PU error 9e-16 and reproduction 9.6e-13.
        for (int i = 0; i < 3; ++i) {
          EXPECT_NEAR(gsum[i] * kH, 0.0, 1e-10) << "component " << i;
          for (int j = 0; j < 3; ++j)
            EXPECT_NEAR(G[i][j], i == j ? 1.0 : 0.0, 1e-10) << "entry " << i << j;
        }
      }
    }
  }
}

TEST(LmeShape, TruncationZeroesFarCandidatesAndIgnoresThem) {
  const std::vector<double> nodes = lattice(11, 0.2);
  otm::LmeSettings s;
  const std::vector<double> x = at(0.7, 5.1, 4.3);
  const Eval all = evaluate(nodes, x, s);
  ASSERT_TRUE(all.res.converged);
  const double R = otm::lme_support_radius(s.gamma / (kH * kH), s.support_tolerance);
  std::vector<double> inside;
  std::vector<int> map;
  int n_zero_far = 0;
  for (size_t a = 0; a < nodes.size() / 3; ++a) {
    double d2 = 0.0;
    for (int d = 0; d < 3; ++d) d2 += (x[d] - nodes[3 * a + d]) * (x[d] - nodes[3 * a + d]);
    if (d2 <= R * R) {
      inside.insert(inside.end(), &nodes[3 * a], &nodes[3 * a] + 3);
      map.push_back(static_cast<int>(a));
    } else {
      // Outside the support radius: exactly zero value and gradient.
      EXPECT_EQ(all.N[a], 0.0);
      EXPECT_EQ(all.dN[3 * a], 0.0);
      n_zero_far += all.N[a] == 0.0;
    }
  }
  EXPECT_GT(n_zero_far, 500);  // the test is not vacuous: most of the 1331 nodes are far
  EXPECT_EQ(all.res.support_count, static_cast<int>(map.size()));
  const Eval sub = evaluate(inside, x, s);
  ASSERT_TRUE(sub.res.converged);
  // Same nodes in the same order: the arithmetic is identical, so the values agree to the
  // last bit; 1e-15 only guards against a compiler reordering between the two calls.
  for (size_t i = 0; i < map.size(); ++i) {
    EXPECT_NEAR(sub.N[i], all.N[map[i]], 1e-15);
    for (int d = 0; d < 3; ++d) EXPECT_NEAR(sub.dN[3 * i + d] * kH, all.dN[3 * map[i] + d] * kH, 1e-13);
  }
}

// Largest relative difference between e.N and the closed form exp(-beta |x - x_a|^2 + lambda . (x - x_a)) / Z
// with std::exp at e's own lambda (and N = 0 outside the support radius: a nonzero there counts as 1).
double worst_against_closed_form(const std::vector<double>& nodes, const std::vector<double>& x,
                                 const otm::LmeSettings& s, const Eval& e) {
  const double beta = s.gamma / (kH * kH);
  const double R = otm::lme_support_radius(beta, s.support_tolerance);
  const int K = static_cast<int>(nodes.size() / 3);
  std::vector<double> f(K, 0.0);
  double fmax = -1e300;
  for (int a = 0; a < K; ++a) {
    double d2 = 0.0, ld = 0.0;
    for (int d = 0; d < 3; ++d) {
      const double dx = x[d] - nodes[3 * a + d];
      d2 += dx * dx;
      ld += e.lambda[d] * dx;
    }
    f[a] = d2 <= R * R ? -beta * d2 + ld : -1e300;
    fmax = std::max(fmax, f[a]);
  }
  double z = 0.0;
  for (int a = 0; a < K; ++a) z += f[a] > -1e299 ? std::exp(f[a] - fmax) : 0.0;
  double worst = 0.0;
  for (int a = 0; a < K; ++a) {
    const double exact = f[a] > -1e299 ? std::exp(f[a] - fmax) / z : 0.0;
    if (exact > 0.0) worst = std::max(worst, std::fabs(e.N[a] - exact) / exact);
    else if (e.N[a] != 0.0) worst = 1.0;
  }
  return worst;
}

// The solver's own vectorised exp (lme.cpp) must give the closed form of the shape functions:
// at the returned lambda, N_a = exp(-beta |dx_a|^2 + lambda . dx_a) / sum_b exp(...) with
// std::exp. Partition of unity and linear reproduction would hold for any self-consistent
// weights, so only this comparison catches a wrong exp. Tolerance 1e-14 relative: the exp is
// within 2 ulp (4.4e-16), the exponents are O(10) and rounded differently (lambda . dx summed in
// another order: ~10 ulp of 10 -> ~2e-14 absolute in the exponent, at most ~1e-14 after the
// normalisation cancels the common part). Checked: changing the r^7 coefficient of that exp by 1%
// (1/5040 -> 1/5000) makes this test fail with 5e-10 to 1.3e-9, while every other test passes.
TEST(LmeShape, WeightsMatchTheClosedFormWithStdExp) {
  const std::vector<double> nodes = lattice(11, 0.2);
  for (double gamma : {0.8, 1.8, 4.0}) {
    otm::LmeSettings s;
    s.gamma = gamma;
    for (const Location& loc : kLocations) {
      const std::vector<double> x = at(loc.a, loc.b, loc.c);
      const Eval e = evaluate(nodes, x, s);
      ASSERT_TRUE(e.res.converged) << loc.name << " gamma " << gamma;
      EXPECT_LT(worst_against_closed_form(nodes, x, s, e), 1e-14) << loc.name << " gamma " << gamma;
    }
  }
}

TEST(LmeShape, SmallNewtonStepsUpdateTheWeightsToTheClosedForm) {
  // A Newton step that moves every exponent by at most 1e-3 (lme.cpp kSmallStep) multiplies the
  // weights by a degree-four Taylor polynomial of exp instead of taking exp afresh. Started at the
  // solution moved by 5e-4 / y_max in units of 1/h, the first step is that large (a wrong quadratic
  // or cubic coefficient would move N by ~1e-7 or ~2e-11) and the next ones are smaller; the
  // result must be the closed form at the returned lambda as closely as a cold solve's is (1e-14).
  const std::vector<double> nodes = lattice(11, 0.2);
  for (double gamma : {1.8, 4.0}) {
    otm::LmeSettings s;
    s.gamma = gamma;
    const double y_max = std::sqrt(-std::log(s.support_tolerance) / gamma);  // the support radius / h
    for (const Location& loc : kLocations) {
      const std::vector<double> x = at(loc.a, loc.b, loc.c);
      const Eval cold = evaluate(nodes, x, s);
      ASSERT_TRUE(cold.res.converged) << loc.name;
      const double shift = 5e-4 / y_max / std::sqrt(3.0) / kH;  // per component, 1/m
      const double start[3] = {cold.lambda[0] + shift, cold.lambda[1] - shift, cold.lambda[2] + shift};
      const Eval e = evaluate(nodes, x, s, start);
      ASSERT_TRUE(e.res.converged) << loc.name << " gamma " << gamma;
      EXPECT_GE(e.res.iterations, 1) << loc.name;
      EXPECT_LT(worst_against_closed_form(nodes, x, s, e), 1e-14) << loc.name << " gamma " << gamma;
      for (int d = 0; d < 3; ++d) EXPECT_NEAR(e.lambda[d], cold.lambda[d], 1e-9 / kH) << loc.name;
    }
  }
}

TEST(LmeShape, GradientMatchesCentralDifferences) {
  // 6^3 jittered nodes, all inside the support (tolerance 1e-300): no candidate enters or
  // leaves the support between x - eps and x + eps, so N is smooth there.
  const std::vector<double> nodes = lattice(6, 0.2, 11);
  otm::LmeSettings s;
  s.support_tolerance = 1e-300;
  s.newton_tolerance = 1e-14;
  const double eps = 1e-4 * kH;
  for (double gamma : {0.8, 1.8, 4.0}) {
    s.gamma = gamma;
    for (const auto& p : {at(2.4, 2.6, 2.3), at(0.05, 2.5, 1.7), at(0.3, 0.2, 4.8)}) {
      const Eval e = evaluate(nodes, p, s);
      ASSERT_TRUE(e.res.converged);
      double worst = 0.0;
      for (int i = 0; i < 3; ++i) {
        std::vector<double> xp = p, xm = p;
        xp[i] += eps;
        xm[i] -= eps;
        const Eval ep = evaluate(nodes, xp, s, e.lambda);
        const Eval em = evaluate(nodes, xm, s, e.lambda);
        ASSERT_TRUE(ep.res.converged && em.res.converged);
        for (size_t a = 0; a < e.N.size(); ++a) {
          const double fd = (ep.N[a] - em.N[a]) / (2.0 * eps);
          worst = std::max(worst, std::fabs(fd - e.dN[3 * a + i]) * kH);
        }
      }
      // h dN_a is O(1). Central differences err by eps^2 |N'''| / 6 ~ 1e-8 |h^3 N'''| and
      // by rounding ~1e-16 / 1e-4; the Newton residual 1e-14 moves N by ~1e-13. Measured
      // worst 5e-10 .. 1.6e-8 (largest 0.05 h inside a face); 1e-7 separates a correct gradient from, e.g., a wrong sign or a missing
      // r r^T term (errors of order 0.1).
      EXPECT_LT(worst, 1e-7) << "gamma " << gamma;
    }
  }
}

// Walks along x from `from` to 0.05 h inside the face x = 0 in steps of `step` (units of h);
// returns the total Newton iterations from zero and from the previous point's lambda.
void walk_iterations(double gamma, double from, double step, long& cold, long& warm, int& n) {
  const std::vector<double> nodes = lattice(11, 0.2, 3);
  otm::LmeSettings s;
  s.gamma = gamma;
  cold = warm = 0;
  n = 0;
  double lam[3] = {0, 0, 0};
  for (double a = from; a > 0.05 - 1e-9; a -= step, ++n) {
    const std::vector<double> x = at(a, 4.7, 5.2);
    const Eval c = evaluate(nodes, x, s);
    const Eval w = evaluate(nodes, x, s, lam);
    EXPECT_TRUE(c.res.converged && w.res.converged) << "at a = " << a;
    // Both converge to the unique minimiser of log Z: same shape functions to the tolerance.
    for (size_t i = 0; i < c.N.size(); ++i) ASSERT_NEAR(c.N[i], w.N[i], 1e-11);
    cold += c.res.iterations;
    warm += w.res.iterations;
    for (int d = 0; d < 3; ++d) lam[d] = w.lambda[d];
  }
}

TEST(LmeShape, WarmStartNeedsFewerIterations) {
  for (double gamma : {1.8, 4.0}) {
    long cold, warm;
    int n;
    // Neighbouring points 0.05 h apart (106 points from the interior to the face): Newton
    // from zero already converges in 3-5 steps, the neighbour's lambda saves about one.
    // Compared: total iterations over the same points.
    walk_iterations(gamma, 5.3, 0.05, cold, warm, n);
    std::printf("gamma %.1f: %d points, mean iterations cold %.2f warm %.2f\n", gamma, n, double(cold) / n, double(warm) / n);
    EXPECT_LT(warm, cold) << "gamma " << gamma;
    // A point moving by 0.002 h per call (the motion of one explicit time step, warm start
    // from its previous lambda) near the face, where lambda is largest: the initial residual
    // is then ~0.002 and Newton needs 2-3 steps instead of 4-5 (measured means: gamma 1.8
    // 2.38 vs 3.96, gamma 4 2.88 vs 4.89); 0.8 x cold is a margin below the measured 0.6.
    walk_iterations(gamma, 0.45, 0.002, cold, warm, n);
    std::printf("gamma %.1f: %d points, mean iterations cold %.2f warm %.2f\n", gamma, n, double(cold) / n, double(warm) / n);
    EXPECT_LT(static_cast<double>(warm), 0.8 * static_cast<double>(cold)) << "gamma " << gamma;
    EXPECT_LT(warm, cold) << "gamma " << gamma;
  }
}

TEST(LmeShape, OutsideTheHullIsNotConvergedAndFinite) {
  const std::vector<double> nodes = lattice(11, 0.2);
  otm::LmeSettings s;
  for (double gamma : {0.8, 1.8, 4.0}) {
    s.gamma = gamma;
    for (const auto& x : {at(-0.5, 5.0, 5.0), at(-0.01, 5.0, 5.0), at(-0.3, -0.3, -0.3)}) {
      const Eval e = evaluate(nodes, x, s);
      EXPECT_FALSE(e.res.converged);
      EXPECT_EQ(e.res.status, otm::LmeStatus::not_converged);
      EXPECT_TRUE(all_finite(e));
      // |r| / h >= dist(x, hull) / h >= 0.01 for these points.
      EXPECT_GE(e.res.residual, 0.009);
      double sum = 0.0;
      for (double v : e.N) sum += v;
      EXPECT_NEAR(sum, 1.0, 1e-12);  // still a normalised (if useless) weight set
    }
  }
}

TEST(LmeShape, FailureModesAreReported) {
  const std::vector<double> nodes = lattice(11, 0.0);
  otm::LmeSettings s;
  const std::vector<double> x = at(5.2, 5.1, 5.3);
  // A point 100 h away from every node has nothing in its support.
  Eval far = evaluate(nodes, at(100.0, 5.0, 5.0), s);
  EXPECT_EQ(far.res.status, otm::LmeStatus::no_support);
  EXPECT_FALSE(far.res.converged);
  EXPECT_EQ(far.N[0], 0.0);
  // gamma 0.8 with tolerance 1e-12: radius 5.9 h holds ~850 lattice nodes > lme_max_support.
  s.gamma = 0.8;
  s.support_tolerance = 1e-12;
  Eval big = evaluate(nodes, x, s);
  EXPECT_EQ(big.res.status, otm::LmeStatus::too_many_nodes);
  EXPECT_GT(big.res.support_count, otm::lme_max_support);
  EXPECT_EQ(*std::max_element(big.N.begin(), big.N.end()), 0.0);  // zeroed, not left stale
  // Bad settings and h.
  s = otm::LmeSettings{};
  s.gamma = -1.0;
  EXPECT_EQ(evaluate(nodes, x, s).res.status, otm::LmeStatus::bad_input);
  s = otm::LmeSettings{};
  s.support_tolerance = 1.5;
  EXPECT_EQ(evaluate(nodes, x, s).res.status, otm::LmeStatus::bad_input);
  s = otm::LmeSettings{};
  const std::vector<double> dx = offsets_to(nodes, x);
  const int K = static_cast<int>(nodes.size() / 3);
  std::vector<double> N(K), dN(3 * K);
  double lam[3] = {0, 0, 0};
  EXPECT_EQ(otm::lme_evaluate(dx.data(), K, 0.0, s, lam, N.data(), dN.data()).status,
            otm::LmeStatus::bad_input);
  EXPECT_EQ(otm::lme_evaluate(dx.data(), K, std::nan(""), s, lam, N.data(), dN.data()).status,
            otm::LmeStatus::bad_input);
  // A non-finite warm start is replaced by zero rather than poisoning the result.
  double bad_lam[3] = {std::nan(""), 0.0, 0.0};
  const otm::LmeResult r = otm::lme_evaluate(dx.data(), K, kH, s, bad_lam, N.data(), dN.data());
  EXPECT_TRUE(r.converged);
  // Coplanar support (a single layer of nodes, x in its plane): r can vanish but J is
  // singular in the normal direction, so the gradient does not exist: not converged.
  std::vector<double> layer;
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j) {
      const std::vector<double> p = at(i, j, 0.0);
      layer.insert(layer.end(), p.begin(), p.end());
    }
  const Eval flat = evaluate(layer, at(3.2, 2.9, 0.0), s);
  EXPECT_FALSE(flat.res.converged);
  EXPECT_EQ(flat.res.status, otm::LmeStatus::singular);
  EXPECT_TRUE(all_finite(flat));
}

// A point next to a face of a jittered 7^3 lattice, gamma 3, tolerance 1e-4 (its candidates include
// nodes outside the support radius), its offsets and its zero-filled shape functions.
struct NearFace {
  std::vector<double> nodes = lattice(7, 0.2);
  std::vector<double> x = at(0.05, 3.1, 2.9);
  otm::LmeSettings s = [] {
    otm::LmeSettings t;
    t.gamma = 3.0;
    t.support_tolerance = 1e-4;
    return t;
  }();
  Eval full = evaluate(nodes, x, s);
  std::vector<double> dx = offsets_to(nodes, x);
  int K = static_cast<int>(nodes.size() / 3);
};

TEST(LmeShape, InterleavedOutputHasTheSameBits) {
  // The solver asks for N and grad N interleaved (stride 4, dN = N + 1). Only where the values are
  // stored changes, not how they are computed, so they must equal the packed output bit for bit,
  // far candidates included (zeros), and lambda too. A bad stride is rejected as bad input.
  const NearFace c;
  ASSERT_TRUE(c.full.res.converged);
  std::vector<double> nd(4 * c.K, -1.0);
  double lam[3] = {0.0, 0.0, 0.0};
  const otm::LmeResult r = otm::lme_evaluate(c.dx.data(), c.K, kH, c.s, lam, nd.data(), nd.data() + 1, 4);
  ASSERT_TRUE(r.converged);
  EXPECT_EQ(r.iterations, c.full.res.iterations);
  int zeros = 0;
  for (int a = 0; a < c.K; ++a) {
    EXPECT_EQ(nd[4 * a], c.full.N[a]) << a;
    for (int d = 0; d < 3; ++d) EXPECT_EQ(nd[4 * a + 1 + d], c.full.dN[3 * a + d]) << a;
    zeros += c.full.N[a] == 0.0;
  }
  EXPECT_GT(zeros, 0);  // the comparison covered far candidates too
  for (int d = 0; d < 3; ++d) EXPECT_EQ(lam[d], c.full.lambda[d]);
  double lam2[3] = {0.0, 0.0, 0.0};
  EXPECT_EQ(otm::lme_evaluate(c.dx.data(), c.K, kH, c.s, lam2, nd.data(), nd.data() + 1, 2).status,
            otm::LmeStatus::bad_input);
}

TEST(LmeShape, ValuesOnlyGiveTheSameValuesAndNoGradients) {
  // A failed point asks for N alone (LmeSettings::gradients = false): the Newton solve is the same,
  // so N, lambda, the iterations and the residual must be the full evaluation's bit for bit (on the
  // jittered lattice's deep and face points, cold and warm-started); grad N comes back as zeros, the
  // gradient norms and max |grad N|^2 as zero. Any shortcut in the iterations would move N or lambda.
  // Converged, it reports converged without judging J's conditioning (the factor it skips).
  const NearFace c;
  for (const Location& where : {kLocations[0], kLocations[1]}) {
    const std::vector<double> x = at(where.a, where.b, where.c);
    for (const double start : {0.0, 0.3}) {
      const double lambda0[3] = {start, -start, 0.5 * start};
      const Eval full = evaluate(c.nodes, x, c.s, lambda0);
      otm::LmeSettings values_only = c.s;
      values_only.gradients = false;
      std::vector<double> grad_norm(c.K, -1.0);
      Eval v;
      v.N.assign(c.K, -1.0);
      v.dN.assign(3 * c.K, -1.0);
      for (int d = 0; d < 3; ++d) v.lambda[d] = lambda0[d];
      const std::vector<double> dx = offsets_to(c.nodes, x);
      v.res = otm::lme_evaluate(dx.data(), c.K, kH, values_only, v.lambda, v.N.data(), v.dN.data(), 0,
                                grad_norm.data());
      ASSERT_TRUE(full.res.converged) << where.name;
      EXPECT_TRUE(v.res.converged);
      EXPECT_EQ(v.res.iterations, full.res.iterations);
      EXPECT_EQ(v.res.residual, full.res.residual);
      EXPECT_GT(full.res.grad2_max, 0.0);
      EXPECT_EQ(v.res.grad2_max, 0.0);
      EXPECT_EQ(v.res.grad_norm_sum, 0.0);
      int nonzero = 0;
      for (int a = 0; a < c.K; ++a) {
        EXPECT_EQ(v.N[a], full.N[a]) << where.name << " " << a;
        for (int d = 0; d < 3; ++d) EXPECT_EQ(v.dN[3 * a + d], 0.0);
        EXPECT_EQ(grad_norm[a], 0.0);
        nonzero += full.N[a] > 0.0;
      }
      EXPECT_GT(nonzero, 10);
      for (int d = 0; d < 3; ++d) EXPECT_EQ(v.lambda[d], full.lambda[d]);
    }
  }
  // A coplanar support (one layer of nodes, x in its plane), as beside a crack: the full solve
  // reports singular (J has no normal direction, so grad N does not exist), the values alone are the
  // same N and converged.
  std::vector<double> layer;
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j) {
      const std::vector<double> p = at(i, j, 0.0);
      layer.insert(layer.end(), p.begin(), p.end());
    }
  otm::LmeSettings s;
  const std::vector<double> x = at(3.2, 2.9, 0.0);
  const Eval flat = evaluate(layer, x, s);
  ASSERT_EQ(flat.res.status, otm::LmeStatus::singular);
  s.gradients = false;
  const Eval flat_values = evaluate(layer, x, s);
  EXPECT_EQ(flat_values.res.status, otm::LmeStatus::converged);
  EXPECT_EQ(flat_values.res.iterations, flat.res.iterations);
  for (std::size_t a = 0; a < flat.N.size(); ++a) EXPECT_EQ(flat_values.N[a], flat.N[a]) << a;
  for (int d = 0; d < 3; ++d) EXPECT_EQ(flat_values.lambda[d], flat.lambda[d]);
}

TEST(LmeShape, SupportOutputListsExactlyTheCandidatesInsideTheRadius) {
  // lme_evaluate_support (what the solver keeps) writes only the candidates inside the support
  // radius, in candidate order. Compared with a radius test done here from the definition
  // (exp(-beta r^2) >= tolerance, beta = gamma / h^2) and with the zero-filled output, bit for bit:
  // where the values are stored changes, not how they are computed.
  const NearFace c;
  ASSERT_TRUE(c.full.res.converged);
  std::vector<int> inside;
  const double beta = c.s.gamma / (kH * kH);
  for (int a = 0; a < c.K; ++a) {
    const double r2 = c.dx[3 * a] * c.dx[3 * a] + c.dx[3 * a + 1] * c.dx[3 * a + 1] + c.dx[3 * a + 2] * c.dx[3 * a + 2];
    if (std::exp(-beta * r2) >= c.s.support_tolerance) inside.push_back(a);
  }
  ASSERT_GT(inside.size(), 10u);
  ASSERT_LT(inside.size(), static_cast<std::size_t>(c.K));  // some candidates are left out
  std::vector<double> out(5 * c.K, -1.0), norm(c.K, -1.0);
  std::vector<int> support(c.K, -1);
  double lam[3] = {0.0, 0.0, 0.0};
  const otm::LmeResult r = otm::lme_evaluate_support(c.dx.data(), c.K, kH, c.s, lam, out.data(), 5, support.data(), norm.data());
  ASSERT_TRUE(r.converged);
  ASSERT_EQ(r.written, static_cast<int>(inside.size()));
  EXPECT_EQ(r.support_count, r.written);
  for (int i = 0; i < r.written; ++i) {
    const int a = support[i];
    ASSERT_EQ(a, inside[i]) << i;
    EXPECT_EQ(out[5 * i], c.full.N[a]) << a;
    for (int d = 0; d < 3; ++d) EXPECT_EQ(out[5 * i + 1 + d], c.full.dN[3 * a + d]) << a;
    EXPECT_EQ(out[5 * i + 4], -1.0) << "stride 5 leaves the fifth double alone";
    EXPECT_EQ(norm[i], std::sqrt(c.full.dN[3 * a] * c.full.dN[3 * a] + c.full.dN[3 * a + 1] * c.full.dN[3 * a + 1] +
                                 c.full.dN[3 * a + 2] * c.full.dN[3 * a + 2])) << a;
  }
  EXPECT_EQ(support[r.written], -1);  // nothing beyond the support
  for (int d = 0; d < 3; ++d) EXPECT_EQ(lam[d], c.full.lambda[d]);
  // Nothing computed, nothing written: too few doubles per entry, and no node inside the radius.
  double lam2[3] = {0.0, 0.0, 0.0};
  EXPECT_EQ(otm::lme_evaluate_support(c.dx.data(), c.K, kH, c.s, lam2, out.data(), 3, support.data()).written, 0);
  std::vector<double> far(c.dx);
  for (double& v : far) v += 1.0;  // 100 h away
  const otm::LmeResult none = otm::lme_evaluate_support(far.data(), c.K, kH, c.s, lam2, out.data(), 4, support.data());
  EXPECT_EQ(none.status, otm::LmeStatus::no_support);
  EXPECT_EQ(none.written, 0);
}

TEST(LmeShape, SumsInFourLanesWhateverTheCpu) {
  // The kernel picks an AVX2 or a baseline build of its inner loop at run time; both must sum the
  // weights in the documented order (entry i into partial sum i % 4, combined (0 + 1) + (2 + 3)), or
  // a run's bits would depend on the machine. Rebuilt here from that order with the kernel's own
  // exponential, N at a fixed lambda (no Newton step) must match bit for bit; a plain sequential sum,
  // or lanes combined in another order, differs in the last bits for most of these points. Supports
  // of every size modulo 4 are covered, so the padding of the last partial block is checked too.
  const std::vector<double> nodes = lattice(7, 0.3, 11);
  otm::LmeSettings s;
  s.gamma = 3.0;
  s.support_tolerance = 1e-4;
  s.max_iterations = 0;
  const int K = static_cast<int>(nodes.size() / 3);
  const double radius2 = -std::log(s.support_tolerance) / s.gamma;
  bool size_class[4] = {false, false, false, false};
  int order_matters = 0;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(1.5, 4.5);
  for (int trial = 0; trial < 40; ++trial) {
    const std::vector<double> x = at(u(rng), u(rng), u(rng));
    const std::vector<double> dx = offsets_to(nodes, x);
    double lambda[3] = {0.3 / kH, -0.2 / kH, 0.1 / kH};
    const double mu[3] = {lambda[0] * kH, lambda[1] * kH, lambda[2] * kH};
    std::vector<double> N(K), dN(3 * K);
    otm::lme_evaluate(dx.data(), K, kH, s, lambda, N.data(), dN.data());
    const double inv_h = 1.0 / kH;
    std::vector<int> inside;
    std::vector<double> e;
    double shift = -1e300;
    for (int a = 0; a < K; ++a) {
      const double y[3] = {dx[3 * a] * inv_h, dx[3 * a + 1] * inv_h, dx[3 * a + 2] * inv_h};
      const double r2 = y[0] * y[0] + y[1] * y[1] + y[2] * y[2];
      if (r2 > radius2) continue;
      inside.push_back(a);
      e.push_back(-s.gamma * r2 + mu[0] * y[0] + mu[1] * y[1] + mu[2] * y[2]);
      shift = std::max(shift, e.back());
    }
    const int n = static_cast<int>(inside.size());
    ASSERT_GT(n, 4);
    size_class[n % 4] = true;
    double lanes[4] = {0.0, 0.0, 0.0, 0.0}, sequential = 0.0;
    std::vector<double> w(n);
    for (int i = 0; i < n; ++i) {
      w[i] = otm::lme_exp_nonpositive(e[i] - shift);
      lanes[i % 4] += w[i];
      sequential += w[i];
    }
    const double inv = 1.0 / ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3]));
    for (int i = 0; i < n; ++i) EXPECT_EQ(N[inside[i]], w[i] * inv) << "trial " << trial << " entry " << i;
    if (1.0 / sequential != inv) ++order_matters;
  }
  EXPECT_GT(order_matters, 10);  // the order is visible in the bits: the comparison can fail
  for (int c = 0; c < 4; ++c) EXPECT_TRUE(size_class[c]) << "no support with " << c << " nodes modulo 4";
}

// The solver's entry point takes the offsets x - x_a itself from the node positions and leaves out the
// candidates a crack blocks. Against lme_evaluate_support on the offsets of the candidates kept (taken
// here with the same subtraction), bit for bit, with the support reported as node indices. Candidates
// are listed shuffled and a few are left out, so a solve that ignored left_out, or reported positions
// instead of nodes, would differ.
TEST(LmeShape, NodeEntryPointMatchesTheOffsetsItTakes) {
  const NearFace c;
  std::vector<int> candidates(c.K);
  std::iota(candidates.begin(), candidates.end(), 0);
  std::mt19937 rng(3);
  std::shuffle(candidates.begin(), candidates.end(), rng);
  std::vector<std::uint8_t> left_out(c.K, 0);
  for (int j = 0; j < c.K; j += 9) left_out[j] = 1;
  std::vector<double> dx;
  std::vector<int> kept;
  for (int j = 0; j < c.K; ++j) {
    if (left_out[j]) continue;
    const double* xa = &c.nodes[3 * candidates[j]];
    for (int d = 0; d < 3; ++d) dx.push_back(c.x[d] - xa[d]);
    kept.push_back(candidates[j]);
  }
  std::vector<double> want(4 * c.K), got(4 * c.K), want_norm(c.K), got_norm(c.K);
  std::vector<int> want_support(c.K), got_support(c.K, -1);
  double lam_want[3] = {0.1 / kH, 0.0, 0.0}, lam_got[3] = {0.1 / kH, 0.0, 0.0};
  const otm::LmeResult a = otm::lme_evaluate_support(dx.data(), static_cast<int>(kept.size()), kH, c.s, lam_want,
                                                     want.data(), 4, want_support.data(), want_norm.data());
  const otm::LmeResult b = otm::lme_evaluate_nodes(c.x.data(), c.nodes.data(), candidates.data(), left_out.data(), c.K,
                                                   kH, c.s, lam_got, got.data(), 4, got_support.data(), got_norm.data());
  ASSERT_TRUE(a.converged);
  ASSERT_EQ(b.written, a.written);
  EXPECT_EQ(b.iterations, a.iterations);
  EXPECT_EQ(b.grad_norm_sum, a.grad_norm_sum);
  for (int i = 0; i < a.written; ++i) {
    EXPECT_EQ(got_support[i], kept[want_support[i]]) << i;
    for (int d = 0; d < 4; ++d) EXPECT_EQ(got[4 * i + d], want[4 * i + d]) << i;
    EXPECT_EQ(got_norm[i], want_norm[i]) << i;
  }
  for (int d = 0; d < 3; ++d) EXPECT_EQ(lam_got[d], lam_want[d]);
  // Everything left out: nothing inside the support.
  std::vector<std::uint8_t> all(c.K, 1);
  EXPECT_EQ(otm::lme_evaluate_nodes(c.x.data(), c.nodes.data(), candidates.data(), all.data(), c.K, kH, c.s, lam_got,
                                    got.data(), 4, got_support.data()).status,
            otm::LmeStatus::no_support);
}

// A failed point beside a crack may have a multiplier that ran off (|lambda h| ~ 1e5 in the broken
// paper beam): all its weights but a few are far below the largest. Those below exp(-300) of it are 0,
// so that N, grad N and everything the solver multiplies them with stay normal numbers (arithmetic on
// subnormals is some hundred times slower); the weights above are kept, and N still sums to one. With
// the former floor (weights clamped at exp(-708)) N came out at 1e-308 / sum, subnormal.
TEST(LmeShape, TinyWeightsAreZeroNotSubnormal) {
  EXPECT_EQ(otm::lme_exp_nonpositive(-300.0), 0.0);
  EXPECT_GT(otm::lme_exp_nonpositive(-299.5), std::numeric_limits<double>::min());
  EXPECT_NEAR(otm::lme_exp_nonpositive(-299.5) / std::exp(-299.5), 1.0, 1e-15);
  const std::vector<double> nodes = lattice(7, 0.3, 11);
  const int K = static_cast<int>(nodes.size() / 3);
  otm::LmeSettings s;
  s.gamma = 3.0;
  s.support_tolerance = 1e-4;
  s.max_iterations = 0;  // the shape functions at the multiplier given, as for a failed point's capped solve
  const std::vector<double> dx = offsets_to(nodes, at(3.1, 2.9, 3.2));
  for (double tilt : {2e2, 2e3, 2e5}) {
    double lambda[3] = {tilt / kH, 0.3 * tilt / kH, -0.2 * tilt / kH};
    std::vector<double> out(4 * otm::lme_max_support);
    std::vector<int> support(otm::lme_max_support);
    const otm::LmeResult r = otm::lme_evaluate_support(dx.data(), K, kH, s, lambda, out.data(), 4, support.data());
    ASSERT_GT(r.written, 10);
    int zeros = 0;
    double sum = 0.0;
    for (int i = 0; i < 4 * r.written; ++i) {
      EXPECT_NE(std::fpclassify(out[i]), FP_SUBNORMAL) << "tilt " << tilt << " value " << i << ": " << out[i];
      EXPECT_TRUE(std::isfinite(out[i]));
    }
    for (int i = 0; i < r.written; ++i) {
      zeros += out[4 * i] == 0.0;
      sum += out[4 * i];
    }
    EXPECT_NEAR(sum, 1.0, 1e-14) << "tilt " << tilt;
    if (tilt > 1e3) EXPECT_GT(zeros, 0) << "tilt " << tilt << ": the floor was not reached";
  }
}

TEST(LmeShape, SupportRadius) {
  // exp(-beta R^2) = tol by definition; rounding in sqrt/log: 1e-12 relative.
  const double beta = 1.8 / (kH * kH);
  const double R = otm::lme_support_radius(beta, 1e-6);
  EXPECT_NEAR(std::exp(-beta * R * R) / 1e-6, 1.0, 1e-12);
  EXPECT_TRUE(std::isnan(otm::lme_support_radius(-1.0, 1e-6)));
  EXPECT_TRUE(std::isnan(otm::lme_support_radius(beta, 0.0)));
  EXPECT_TRUE(std::isnan(otm::lme_support_radius(beta, 1.0)));
}

// Micro-benchmark (not a test): run with
//   build/helper-lme/core/otmcore_tests --gtest_also_run_disabled_tests --gtest_filter='*LmeBenchmark*'
TEST(LmeBenchmark, DISABLED_TimePerEvaluation) {
  const std::vector<double> nodes = lattice(13, 0.2, 5);
  for (double gamma : {3.0, 1.8}) {
    otm::LmeSettings s;
    s.gamma = gamma;
    const double R = otm::lme_support_radius(gamma / (kH * kH), s.support_tolerance);
    // Points on a line through the interior, 0.01 h apart, each with its candidates
    // (the nodes within R, as the support lists would give) gathered beforehand.
    const int n_points = 2000;
    std::vector<std::vector<double>> dxs(n_points);
    for (int p = 0; p < n_points; ++p) {
      const std::vector<double> x = at(3.0 + 6.0 * p / n_points, 5.7, 6.2);
      for (size_t a = 0; a < nodes.size() / 3; ++a) {
        double d[3], d2 = 0.0;
        for (int k = 0; k < 3; ++k) {
          d[k] = x[k] - nodes[3 * a + k];
          d2 += d[k] * d[k];
        }
        if (d2 <= R * R) dxs[p].insert(dxs[p].end(), d, d + 3);
      }
    }
    // The solver's call: the support only, N and grad N interleaved.
    std::vector<double> out(4 * otm::lme_max_support);
    std::vector<int> support(otm::lme_max_support);
    for (int warm = 0; warm < 2; ++warm) {
      // The machine is shared: each of 15 sweeps is timed alone and the fastest (least disturbed)
      // and the median are reported.
      long iters = 0, cands = 0;
      double lam[3] = {0, 0, 0};
      std::vector<double> sweep_s;
      for (int rep = 0; rep < 15; ++rep) {
        const auto t0 = std::chrono::steady_clock::now();
        for (int p = 0; p < n_points; ++p) {
          if (!warm) lam[0] = lam[1] = lam[2] = 0.0;
          const int K = static_cast<int>(dxs[p].size() / 3);
          const otm::LmeResult r = otm::lme_evaluate_support(dxs[p].data(), K, kH, s, lam, out.data(), 4, support.data());
          iters += r.iterations;
          cands += K;
        }
        sweep_s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      }
      std::sort(sweep_s.begin(), sweep_s.end());
      const double evals = 15.0 * n_points;
      std::printf("gamma %.1f  K mean %.1f  %s start: %.2f Newton iterations/point, %.3f us/evaluation "
                  "(fastest sweep), %.3f (median)\n",
                  gamma, cands / evals, warm ? "warm" : "cold", iters / evals, 1e6 * sweep_s.front() / n_points,
                  1e6 * sweep_s[sweep_s.size() / 2] / n_points);
    }
  }
}

}  // namespace
