// Local max-ent shape functions: Newton on the convex dual log Z(lambda), in units of h.
//
// Everything inside works with y_a = (x - x_a) / h and mu = lambda * h, so the exponent is
// -gamma |y_a|^2 + mu . y_a and all tolerances are independent of the length scale.
#include "otm/lme.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

#include "four_lanes.hpp"

namespace otm {

namespace {

// The supporting nodes, compacted, in structure-of-arrays form so that the exponent,
// the exp and the moment sums run as SIMD loops.
struct Support {
  alignas(64) double yx[lme_max_support];
  alignas(64) double yy[lme_max_support];
  alignas(64) double yz[lme_max_support];
  alignas(64) double base[lme_max_support];  // -gamma |y|^2
  int index[lme_max_support];                // position in the caller's candidate list
  int n = 0;
};

// log Z, r = E_N[y] and J = Cov_N[y] (upper triangle: xx, xy, xz, yy, yz, zz) at one mu.
// The weights w are left unnormalised (N_a = w_a * inv_sum): only the final iterate needs N.
struct State {
  double mu[3];
  double shift;  // the weights are exp(exponent - shift)
  double log_z;
  double inv_sum;
  double r[3];
  double J[6];
  double residual;  // |r|
};

// Shifted exponents at or below this give the weight 0. exp(-300) = 5e-131 next to the largest weight,
// 1, is 115 orders of magnitude below what a sum of doubles resolves, so no sum moves; but a weight
// left at its true size (down to 1e-308) makes N, grad N and their products subnormal, and
// arithmetic on subnormals is some hundred times slower on x86: the points of a crack's faces (tilted
// far by lambda) and every pass over their entries ran at that speed (the broken beam's step 15 ms
// slower on two threads; docs/performance.md "Eighth part"). Squares of grad N >= 1e-131 / h stay
// normal too.
constexpr double kExpFloor = -300.0;

// The moment sums run in kLanes interleaved partial sums (entry i adds to lane i % kLanes), combined
// in one fixed order at the end. Written with explicit lanes rather than left to the vectoriser, the
// bits do not depend on the vector width the compiler picks: two SSE2 registers per sum, one AVX2
// register, or plain scalars give the same numbers. That is what lets evaluate_state be compiled
// twice and chosen at run time (below) without results that depend on the machine's CPU.
constexpr int kLanes = lme_sum_lanes;
static_assert(kLanes == 4, "combine() adds four partial sums");

// evaluate_state is also built for AVX2 where the CPU has it (OTM_AVX2_CLONES, four_lanes.hpp).
#ifdef OTM_FOUR_LANES
typedef lanes::Four Lanes;
typedef lanes::FourBits LaneBits;
#endif

// exp(d) for kExpFloor <= d <= 0 (the shifted exponents), elementwise on a double or on Lanes (the
// same operations, so the same bits): glibc's exp is a scalar call, and Eigen's packet exp is slower
// than that on SSE2 (it emulates floor). d = k ln2 + r, |r| <= ln2 / 2, with k rounded by the
// 1.5 * 2^52 trick and ln2 split in two (k ln2_hi exact for |k| < 2^11); then the degree-13 Taylor
// polynomial of exp(r) (truncation < 5e-18 relative) times 2^k built from the exponent bits. Measured
// against std::exp on 2^20 arguments in [-708, 0]: at most 2 ulp (4.4e-16 relative), far below every
// tolerance the shape functions are held to.
template <class T>
inline T exp_polynomial(T d, T& t) {
  constexpr double log2e = 1.4426950408889634;
  constexpr double ln2_hi = 0.693145751953125;          // 22 significant bits
  constexpr double ln2_lo = 1.4286068203094172321e-06;  // ln 2 - ln2_hi
  constexpr double round_magic = 6755399441055744.0;    // 1.5 * 2^52
  t = d * log2e + round_magic;
  const T k = t - round_magic;
  const T r = (d - k * ln2_hi) - k * ln2_lo;
  // Estrin's scheme: four levels of independent products instead of Horner's chain of 13, so the
  // SIMD units are not waiting on one another (measured 16% faster per state on SSE2).
  const T r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
  const T a0 = 1.0 + r;
  const T a1 = 1.0 / 2.0 + r * (1.0 / 6.0);
  const T a2 = 1.0 / 24.0 + r * (1.0 / 120.0);
  const T a3 = 1.0 / 720.0 + r * (1.0 / 5040.0);
  const T a4 = 1.0 / 40320.0 + r * (1.0 / 362880.0);
  const T a5 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0);
  const T a6 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0);
  const T b0 = a0 + r2 * a1, b1 = a2 + r2 * a3, b2 = a4 + r2 * a5;
  const T c0 = b0 + r4 * b1, c1 = b2 + r4 * a6;
  return c0 + r8 * c1;
}

inline double exp_nonpositive(double d) {
  double t;
  const double p = exp_polynomial(d, t);
  // The low bits of t hold k (two's complement); k + 1023 >= 1 because d >= kExpFloor. Unsigned: the
  // shift pushes the high bits out, which a signed shift may not do in C++17 (UBSan flagged it).
  std::uint64_t bits;
  std::memcpy(&bits, &t, sizeof bits);
  bits = (bits + 1023) << 52;
  double scale;
  std::memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

#ifdef OTM_FOUR_LANES
inline Lanes exp_nonpositive(Lanes d) {
  Lanes t;
  const Lanes p = exp_polynomial(d, t);
  // A cast between vector types of one size keeps the bits (GCC/Clang vector extensions).
  // Unsigned lanes for the same reason as the scalar version's.
  typedef unsigned long long UnsignedBits __attribute__((vector_size(sizeof(Lanes))));
  UnsignedBits bits = (UnsignedBits)t;
  bits = (bits + 1023) << 52;
  return p * (Lanes)bits;
}
#endif

// The ten sums of evaluate_state, each as kLanes partial sums.
struct MomentLanes {
  double s0[kLanes] = {}, sx[kLanes] = {}, sy[kLanes] = {}, sz[kLanes] = {}, sxx[kLanes] = {},
         sxy[kLanes] = {}, sxz[kLanes] = {}, syy[kLanes] = {}, syz[kLanes] = {}, szz[kLanes] = {};
};

inline double combine(const double (&s)[kLanes]) { return (s[0] + s[1]) + (s[2] + s[3]); }

// The weights and their zeroth, first and second moments in one pass over the support (padded to a
// multiple of kLanes; the pads have y = 0 and weight 0). weight(i, x, y, z) makes the weights of the
// entries i .. i + kLanes - 1 (a Lanes) or of entry i (a double), whose offsets are x, y, z; they are
// stored in w and summed entry i into lane i % kLanes, in the same order on either path.
template <class Weight>
inline void moments_of(const double* X, const double* Y, const double* Z, double* w, int n, Weight&& weight,
                       MomentLanes& m) {
  const int padded = (n + kLanes - 1) / kLanes * kLanes;
#ifdef OTM_FOUR_LANES
  Lanes s0 = {}, sx = {}, sy = {}, sz = {}, sxx = {}, sxy = {}, sxz = {}, syy = {}, syz = {}, szz = {};
  for (int i = 0; i < padded; i += kLanes) {
    Lanes x, y, z;
    std::memcpy(&x, X + i, sizeof x);
    std::memcpy(&y, Y + i, sizeof y);
    std::memcpy(&z, Z + i, sizeof z);
    const Lanes wi = weight(i, x, y, z);
    std::memcpy(w + i, &wi, sizeof wi);
    const Lanes wx = wi * x, wy = wi * y, wz = wi * z;
    s0 += wi;
    sx += wx;
    sy += wy;
    sz += wz;
    sxx += wx * x;
    sxy += wx * y;
    sxz += wx * z;
    syy += wy * y;
    syz += wy * z;
    szz += wz * z;
  }
  for (int l = 0; l < kLanes; ++l) {
    m.s0[l] = s0[l];
    m.sx[l] = sx[l];
    m.sy[l] = sy[l];
    m.sz[l] = sz[l];
    m.sxx[l] = sxx[l];
    m.sxy[l] = sxy[l];
    m.sxz[l] = sxz[l];
    m.syy[l] = syy[l];
    m.syz[l] = syz[l];
    m.szz[l] = szz[l];
  }
#else
  for (int i = 0; i < padded; ++i) {
    const int l = i % kLanes;
    const double wi = weight(i, X[i], Y[i], Z[i]);
    w[i] = wi;
    const double wx = wi * X[i], wy = wi * Y[i], wz = wi * Z[i];
    m.s0[l] += wi;
    m.sx[l] += wx;
    m.sy[l] += wy;
    m.sz[l] += wz;
    m.sxx[l] += wx * X[i];
    m.sxy[l] += wx * Y[i];
    m.sxz[l] += wx * Z[i];
    m.syy[l] += wy * Y[i];
    m.syz[l] += wy * Z[i];
    m.szz[l] += wz * Z[i];
  }
#endif
}

// w[0 .. n) holds the clamped shifted exponents on entry and the weights on return (pads: exponent
// kExpFloor, so weight 0).
inline void weights_and_moments(const double* X, const double* Y, const double* Z, double* w, int n,
                                MomentLanes& m) {
  moments_of(X, Y, Z, w, n, [w](int i, auto x, auto, auto) {
    using T = decltype(x);
    if constexpr (std::is_same_v<T, double>) {
      return w[i] > kExpFloor ? exp_nonpositive(w[i]) : 0.0;  // the floor and the pads: 0
    } else {
#ifdef OTM_FOUR_LANES
      T d;
      std::memcpy(&d, w + i, sizeof d);
      const T wi = exp_nonpositive(d);
      return (T)((LaneBits)wi & (d > kExpFloor));  // the floor and the pads: 0
#endif
    }
  }, m);
}

// The State from the moment sums of the weights exp(exponent - shift) at mu.
void finish_state(const MomentLanes& lanes, const double mu[3], double shift, State& st) {
  const double s0 = combine(lanes.s0), sx = combine(lanes.sx), sy = combine(lanes.sy),
               sz = combine(lanes.sz), sxx = combine(lanes.sxx), sxy = combine(lanes.sxy),
               sxz = combine(lanes.sxz), syy = combine(lanes.syy), syz = combine(lanes.syz),
               szz = combine(lanes.szz);
  const double inv = 1.0 / s0;
  st.mu[0] = mu[0];
  st.mu[1] = mu[1];
  st.mu[2] = mu[2];
  st.shift = shift;
  st.log_z = shift + std::log(s0);
  st.inv_sum = inv;
  const double rx = sx * inv, ry = sy * inv, rz = sz * inv;
  st.r[0] = rx;
  st.r[1] = ry;
  st.r[2] = rz;
  // Near convergence r -> 0, so subtracting r r^T loses nothing; far from it the
  // second moments are O(|y|^2) and the covariance keeps ~14 digits, enough for a search direction.
  st.J[0] = sxx * inv - rx * rx;
  st.J[1] = sxy * inv - rx * ry;
  st.J[2] = sxz * inv - rx * rz;
  st.J[3] = syy * inv - ry * ry;
  st.J[4] = syz * inv - ry * rz;
  st.J[5] = szz * inv - rz * rz;
  st.residual = std::sqrt(rx * rx + ry * ry + rz * rz);
}

OTM_AVX2_CLONES
void evaluate_state(const Support& sp, const double mu[3], double* w, State& st) {
  const int n = sp.n;
  const double* X = sp.yx;
  const double* Y = sp.yy;
  const double* Z = sp.yz;
  const double* B = sp.base;
  const double m0 = mu[0], m1 = mu[1], m2 = mu[2];
  // Shifting by the largest exponent keeps every exp in (0, 1]: no overflow whatever mu is,
  // and the largest weight is exactly 1, so the sum is >= 1 and log Z is well defined.
  double shift = -std::numeric_limits<double>::infinity();
#pragma omp simd reduction(max : shift)
  for (int i = 0; i < n; ++i) {
    const double e = B[i] + m0 * X[i] + m1 * Y[i] + m2 * Z[i];
    w[i] = e;
    shift = e > shift ? e : shift;
  }
  // A separate clamp loop: inside the exp loop GCC 12 refuses to if-convert it and the whole
  // loop stays scalar.
#pragma omp simd
  for (int i = 0; i < n; ++i) {
    const double d = w[i] - shift;
    w[i] = d > kExpFloor ? d : kExpFloor;
  }
  for (int i = n; i < (n + kLanes - 1) / kLanes * kLanes; ++i) w[i] = kExpFloor;
  // The exp and the zeroth, first and second moments in one pass (they used to take twelve).
  MomentLanes lanes;
  weights_and_moments(X, Y, Z, w, n, lanes);
  finish_state(lanes, mu, shift, st);
}

// A Newton step small enough that every weight changes by a factor exp(d_a), |d_a| <= kSmallStep, with
// d_a = step . y_a: the weights of mu + step are those of mu times that factor, from its Taylor
// polynomial of degree four (truncation below |d|^5 / 120 = 8.3e-18 relative, a tenth of an ulp),
// instead of a fresh exponential of every exponent. Near convergence that is every step after the
// predicted start (the start, ~1e-8 from the solution, moves mu by about that much). The shift stays
// that of the weights given (they then lie within exp(kSmallStep) of the largest, 1).
constexpr double kSmallStep = 1e-3;

template <class T>
inline T exp_small(T d) {
  return 1.0 + d * (1.0 + d * (1.0 / 2.0 + d * (1.0 / 6.0 + d * (1.0 / 24.0))));
}

OTM_AVX2_CLONES
void step_state(const Support& sp, const State& from, const double* w_from, const double step[3], double* w,
                State& st) {
  const int n = sp.n;
  const double* X = sp.yx;
  const double* Y = sp.yy;
  const double* Z = sp.yz;
  const double s0x = step[0], s0y = step[1], s0z = step[2];
  MomentLanes m;
  moments_of(X, Y, Z, w, n, [&](int i, auto x, auto y, auto z) {
    using T = decltype(x);
    T w0;
    std::memcpy(&w0, w_from + i, sizeof w0);
    const T d = s0x * x + s0y * y + s0z * z;
    return w0 * exp_small(d);  // the pads: weight 0 stays 0
  }, m);
  const double mu[3] = {from.mu[0] + s0x, from.mu[1] + s0y, from.mu[2] + s0z};
  finish_state(m, mu, from.shift, st);
}

// Cholesky factor of J + nu I (3x3, upper-triangle input): L lower (l00, l10, l11, l20, l21, l22) and
// the reciprocals of its diagonal, so that the solves and the inverse below multiply instead of
// divide (a division's latency is three to four multiplications', and a point's solves are one chain).
struct Factor {
  double L[6];
  double inv_diag[3];
};

// Fails when a pivot is below `floor`, i.e. when J + nu I is not safely positive definite.
bool cholesky3(const double J[6], double nu, double floor, Factor& f) {
  const double d0 = J[0] + nu;
  if (!(d0 > floor)) return false;
  const double l00 = std::sqrt(d0), i0 = 1.0 / l00;
  const double l10 = J[1] * i0;
  const double l20 = J[2] * i0;
  const double d1 = J[3] + nu - l10 * l10;
  if (!(d1 > floor)) return false;
  const double l11 = std::sqrt(d1), i1 = 1.0 / l11;
  const double l21 = (J[4] - l20 * l10) * i1;
  const double d2 = J[5] + nu - l20 * l20 - l21 * l21;
  if (!(d2 > floor)) return false;
  const double l22 = std::sqrt(d2);
  f.L[0] = l00;
  f.L[1] = l10;
  f.L[2] = l11;
  f.L[3] = l20;
  f.L[4] = l21;
  f.L[5] = l22;
  f.inv_diag[0] = i0;
  f.inv_diag[1] = i1;
  f.inv_diag[2] = 1.0 / l22;
  return true;
}

// Solves L L^T x = b.
void cholesky3_solve(const Factor& f, const double b[3], double x[3]) {
  const double* L = f.L;
  const double* i = f.inv_diag;
  const double z0 = b[0] * i[0];
  const double z1 = (b[1] - L[1] * z0) * i[1];
  const double z2 = (b[2] - L[3] * z0 - L[4] * z1) * i[2];
  x[2] = z2 * i[2];
  x[1] = (z1 - L[4] * x[2]) * i[1];
  x[0] = (z0 - L[1] * x[1] - L[3] * x[2]) * i[0];
}

// (L L^T)^-1 = M^T M with M = L^-1 (lower), upper triangle as J: symmetric by construction.
void cholesky3_inverse(const Factor& f, double G[6]) {
  const double* L = f.L;
  const double m00 = f.inv_diag[0], m11 = f.inv_diag[1], m22 = f.inv_diag[2];
  const double m10 = -L[1] * m00 * m11;
  const double m21 = -L[4] * m11 * m22;
  const double m20 = -(L[3] * m00 + L[4] * m10) * m22;
  G[0] = m00 * m00 + m10 * m10 + m20 * m20;
  G[1] = m10 * m11 + m20 * m21;
  G[2] = m20 * m22;
  G[3] = m11 * m11 + m21 * m21;
  G[4] = m21 * m22;
  G[5] = m22 * m22;
}

// Pivots below this fraction of trace(J) mean cond(J) > ~1e10: the Newton step and the
// gradient J^-1 (x - x_a) would carry few correct digits, so the step is regularised and
// the point is not reported converged.
constexpr double kPivotFraction = 1e-10;
// Levenberg shift, first try, as a fraction of trace(J); grown x100 until J + nu I factors.
constexpr double kLevenbergFraction = 1e-8;
// Trust radius on the Newton step in mu (units of 1/h). Converged multipliers of points
// inside the hull stay well below this; outside the hull log Z has no minimiser and the cap
// keeps the escaping iterates finite.
constexpr double kMaxStep = 50.0;
// Beyond this |mu| the iterate is escaping to infinity (no minimiser): stop.
constexpr double kMaxMu = 1e5;
constexpr double kArmijo = 1e-4;
constexpr int kMaxHalvings = 40;

// Factor J + nu I with the smallest nu >= 0 of the sequence 0, f tr, 100 f tr, ...
// Returns the nu used (0 means J itself is safely positive definite).
double regularised_cholesky(const double J[6], Factor& factor) {
  const double trace = J[0] + J[3] + J[5];
  const double scale = trace > 0.0 ? trace : 1.0;
  const double floor = kPivotFraction * scale;
  if (cholesky3(J, 0.0, floor, factor)) return 0.0;
  double nu = kLevenbergFraction * scale;
  for (int k = 0; k < 12; ++k, nu *= 100.0) {
    if (cholesky3(J, nu, floor, factor)) return nu;
  }
  // J is not finite; a multiple of the identity keeps the output finite.
  factor.L[0] = factor.L[2] = factor.L[5] = 1.0;
  factor.L[1] = factor.L[3] = factor.L[4] = 0.0;
  factor.inv_diag[0] = factor.inv_diag[1] = factor.inv_diag[2] = 1.0;
  return std::numeric_limits<double>::infinity();
}

LmeResult fail(LmeStatus status, int support_count) {
  LmeResult res;
  res.iterations = 0;
  res.converged = false;
  res.residual = std::numeric_limits<double>::infinity();
  res.support_count = support_count;
  res.status = status;
  return res;
}

}  // namespace

double lme_exp_nonpositive(double d) { return d > kExpFloor ? exp_nonpositive(d) : 0.0; }

double lme_support_radius(double beta, double support_tolerance) {
  if (!(beta > 0.0) || !std::isfinite(beta) || !(support_tolerance > 0.0) ||
      !(support_tolerance < 1.0)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return std::sqrt(-std::log(support_tolerance) / beta);
}

const char* lme_status_name(LmeStatus status) {
  switch (status) {
    case LmeStatus::converged: return "converged";
    case LmeStatus::not_converged: return "not converged (point outside the hull of its support?)";
    case LmeStatus::singular: return "singular J (coplanar support nodes)";
    case LmeStatus::no_support: return "no node within the support radius";
    case LmeStatus::too_many_nodes: return "more nodes within the support radius than lme_max_support";
    case LmeStatus::bad_input: return "bad input (K, h or LME settings)";
  }
  return "unknown";
}

LmeResult lme_evaluate(const double* dx, int K, double h, const LmeSettings& s,
                       double* lambda, double* N, double* dN, int stride, double* grad_norm) {
  if (stride < 0 || (stride > 0 && stride < 3)) return fail(LmeStatus::bad_input, 0);
  const int n_stride = stride > 0 ? stride : 1, dn_stride = stride > 0 ? stride : 3;
  if (K < 0 || (K > 0 && (dx == nullptr || N == nullptr || dN == nullptr))) return fail(LmeStatus::bad_input, 0);
  for (int a = 0; a < K; ++a) {  // zeros outside the support radius (and everywhere if nothing is computed)
    N[n_stride * a] = 0.0;
    dN[dn_stride * a] = dN[dn_stride * a + 1] = dN[dn_stride * a + 2] = 0.0;
    if (grad_norm) grad_norm[a] = 0.0;
  }
  constexpr int packed_stride = 4;
  alignas(64) double packed[packed_stride * lme_max_support];
  int support[lme_max_support];
  double norms[lme_max_support];
  const LmeResult r = lme_evaluate_support(dx, K, h, s, lambda, packed, packed_stride, support,
                                           grad_norm ? norms : nullptr);
  for (int i = 0; i < r.written; ++i) {
    const int a = support[i];
    N[n_stride * a] = packed[packed_stride * i];
    for (int d = 0; d < 3; ++d) dN[dn_stride * a + d] = packed[packed_stride * i + 1 + d];
    if (grad_norm) grad_norm[a] = norms[i];
  }
  return r;
}

namespace {

bool settings_ok(double h, const LmeSettings& s) {
  return h > 0.0 && std::isfinite(h) && s.gamma > 0.0 && std::isfinite(s.gamma) && s.support_tolerance > 0.0 &&
         s.support_tolerance < 1.0 && s.newton_tolerance > 0.0 && s.max_iterations >= 0;
}

// The squared support radius in units of h: exp(-gamma r^2) = support_tolerance.
double support_radius2(const LmeSettings& s) { return -std::log(s.support_tolerance) / s.gamma; }

// Gathers the candidates inside the support radius (radius2: its square in units of h, support_radius2)
// into sp, with sp.index = tag(a).
// offset(a, d) writes x - x_a of candidate a into d and returns false for a candidate to leave out.
// Returns bad_input for a non-finite offset, no_support / too_many_nodes, else converged (meaning:
// gathered). (A branch-free version, every candidate written and the slot kept only when inside, was
// 7 % slower in the paper's scene.)
template <class Offset, class Tag>
LmeStatus gather_support(int K, double h, const LmeSettings& s, double radius2, Offset&& offset, Tag&& tag,
                         Support& sp, double& y_max2, int& inside) {
  const double inv_h = 1.0 / h;
  y_max2 = 0.0;
  inside = 0;
  for (int a = 0; a < K; ++a) {
    double d[3];
    if (!offset(a, d)) continue;
    const double yx = d[0] * inv_h;
    const double yy = d[1] * inv_h;
    const double yz = d[2] * inv_h;
    const double r2 = yx * yx + yy * yy + yz * yz;
    if (!std::isfinite(r2)) return LmeStatus::bad_input;
    if (r2 > radius2) continue;
    if (inside < lme_max_support) {
      sp.yx[inside] = yx;
      sp.yy[inside] = yy;
      sp.yz[inside] = yz;
      sp.base[inside] = -s.gamma * r2;
      sp.index[inside] = tag(a);
      if (r2 > y_max2) y_max2 = r2;
    }
    ++inside;
  }
  if (inside == 0) return LmeStatus::no_support;
  if (inside > lme_max_support) return LmeStatus::too_many_nodes;
  sp.n = inside;
  for (int i = inside; i < (inside + kLanes - 1) / kLanes * kLanes; ++i)  // the lanes' pads (evaluate_state)
    sp.yx[i] = sp.yy[i] = sp.yz[i] = sp.base[i] = 0.0;
  return LmeStatus::converged;
}

// N_a = w_a / sum, grad N_a = -N_a G y_a / h with G = J^-1, into out (stride per entry), the support's
// tags, |grad N_a| and their sum (in entry order) and max |grad N_a|^2. Four entries at a time where
// the lanes exist: each lane does the scalar loop's operations in its order, the square root is
// correctly rounded in both, the maximum is exact and the sum still runs entry by entry, so the bits
// are those of the scalar loop (which had been most of solve_support's 11.6 % of a cracked step's
// samples: its square roots and their sum one long chain of latencies).
OTM_AVX2_CLONES
void write_shape_functions(const Support& sp, const double* w, double inv_sum, double inv_h, const double G[6],
                           double* out, int stride, int* support, double* grad_norm, double& grad2_max,
                           double& grad_norm_sum) {
  const int n = sp.n;
  int i = 0;
#ifdef OTM_FOUR_LANES
  // w and the Support arrays are padded to a multiple of kLanes (weight 0), so whole lanes are read;
  // only entries below n are written.
  Lanes max_lanes = {};
  for (; i < n; i += kLanes) {
    Lanes yx, yy, yz, wi;
    std::memcpy(&yx, sp.yx + i, sizeof yx);
    std::memcpy(&yy, sp.yy + i, sizeof yy);
    std::memcpy(&yz, sp.yz + i, sizeof yz);
    std::memcpy(&wi, w + i, sizeof wi);
    const Lanes Na = wi * inv_sum;
    const Lanes c = -Na * inv_h;
    const Lanes gx = c * (G[0] * yx + G[1] * yy + G[2] * yz);
    const Lanes gy = c * (G[1] * yx + G[3] * yy + G[4] * yz);
    const Lanes gz = c * (G[2] * yx + G[4] * yy + G[5] * yz);
    const Lanes gg = gx * gx + gy * gy + gz * gz;
    max_lanes = (Lanes)(((LaneBits)gg & (gg > max_lanes)) | ((LaneBits)max_lanes & ~(gg > max_lanes)));
    const int m = n - i < kLanes ? n - i : kLanes;
    for (int l = 0; l < m; ++l) {
      double* o = &out[static_cast<std::size_t>(stride) * (i + l)];
      o[0] = Na[l];
      o[1] = gx[l];
      o[2] = gy[l];
      o[3] = gz[l];
      support[i + l] = sp.index[i + l];
    }
    if (grad_norm) {
      for (int l = 0; l < m; ++l) {
        const double norm = std::sqrt(gg[l]);
        grad_norm[i + l] = norm;
        grad_norm_sum += norm;
      }
    }
  }
  for (int l = 0; l < kLanes; ++l) grad2_max = std::max(grad2_max, max_lanes[l]);
#else
  for (; i < n; ++i) {
    const double yx = sp.yx[i], yy = sp.yy[i], yz = sp.yz[i];
    const double Na = w[i] * inv_sum;
    const double c = -Na * inv_h;
    double* o = &out[static_cast<std::size_t>(stride) * i];
    o[0] = Na;
    o[1] = c * (G[0] * yx + G[1] * yy + G[2] * yz);
    o[2] = c * (G[1] * yx + G[3] * yy + G[4] * yz);
    o[3] = c * (G[2] * yx + G[4] * yy + G[5] * yz);
    const double gg = o[1] * o[1] + o[2] * o[2] + o[3] * o[3];
    grad2_max = std::max(grad2_max, gg);
    if (grad_norm) {
      grad_norm[i] = std::sqrt(gg);
      grad_norm_sum += grad_norm[i];
    }
    support[i] = sp.index[i];
  }
#endif
}

// N_a = w_a / sum (the expression of write_shape_functions), grad N_a = 0, and the tags.
void write_values(const Support& sp, const double* w, double inv_sum, double* out, int stride, int* support) {
  for (int i = 0; i < sp.n; ++i) {
    double* o = &out[static_cast<std::size_t>(stride) * i];
    o[0] = w[i] * inv_sum;
    o[1] = o[2] = o[3] = 0.0;
    support[i] = sp.index[i];
  }
}

LmeResult solve_support(Support& sp, double y_max2, double h, double radius2, const LmeSettings& s, double* lambda,
                        double* out, int stride, int* support, double* grad_norm) {
  const double inv_h = 1.0 / h;
  alignas(64) double w_a[lme_max_support];
  alignas(64) double w_b[lme_max_support];
  double* w = w_a;      // weights of the current iterate
  double* w_try = w_b;  // weights of the line-search trial

  double mu0[3] = {lambda[0] * h, lambda[1] * h, lambda[2] * h};
  if (!std::isfinite(mu0[0]) || !std::isfinite(mu0[1]) || !std::isfinite(mu0[2])) {
    mu0[0] = mu0[1] = mu0[2] = 0.0;
  }
  State cur;
  State trial;
  evaluate_state(sp, mu0, w, cur);

  // log Z is evaluated with an absolute rounding error of a few ulp of its largest term;
  // near the solution the decrease of a Newton step (~|r|^2) is below that, so the Armijo
  // test allows that much slack instead of stalling at |r| ~ 1e-8.
  const double y_max = std::sqrt(y_max2);
  LmeStatus status = LmeStatus::not_converged;
  int iterations = 0;
  Factor factor;
  double nu = 0.0;
  for (;;) {
    // Without gradients the last iterate's factor has no use: the exits that need none come first
    // (the same iterate either way). The solves of the failed points beside a crack factor a
    // near-singular J, with its Levenberg shifts, at 14,900 of 23,800 calls per step of the broken
    // paper beam.
    if (!s.gradients && cur.residual < s.newton_tolerance) {
      status = LmeStatus::converged;
      break;
    }
    if (!s.gradients && iterations >= s.max_iterations) break;
    nu = regularised_cholesky(cur.J, factor);
    if (cur.residual < s.newton_tolerance) {
      status = (nu == 0.0) ? LmeStatus::converged : LmeStatus::singular;
      break;
    }
    if (iterations >= s.max_iterations || !std::isfinite(nu)) break;

    double step[3];
    const double minus_r[3] = {-cur.r[0], -cur.r[1], -cur.r[2]};
    cholesky3_solve(factor, minus_r, step);
    const double step_norm =
        std::sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2]);
    if (step_norm > kMaxStep) {
      const double c = kMaxStep / step_norm;
      step[0] *= c;
      step[1] *= c;
      step[2] *= c;
    }
    const double slope = cur.r[0] * step[0] + cur.r[1] * step[1] + cur.r[2] * step[2];
    const double mu_abs = std::fabs(cur.mu[0]) + std::fabs(cur.mu[1]) + std::fabs(cur.mu[2]);
    const double slack = 1e-14 * (1.0 + s.gamma * radius2 + mu_abs * y_max);

    bool accepted = false;
    double t = 1.0;
    const bool small_step = step_norm * y_max <= kSmallStep;  // every exponent moves by at most that
    for (int k = 0; k < kMaxHalvings; ++k, t *= 0.5) {
      if (k == 0 && small_step) {
        step_state(sp, cur, w, step, w_try, trial);
      } else {
        const double mu_t[3] = {cur.mu[0] + t * step[0], cur.mu[1] + t * step[1], cur.mu[2] + t * step[2]};
        evaluate_state(sp, mu_t, w_try, trial);
      }
      if (trial.log_z <= cur.log_z + kArmijo * t * slope + slack) {
        accepted = true;
        break;
      }
    }
    if (!accepted) break;  // no descent left along the step: stalled
    cur = trial;
    double* tmp = w;
    w = w_try;
    w_try = tmp;
    ++iterations;
    if (std::fabs(cur.mu[0]) + std::fabs(cur.mu[1]) + std::fabs(cur.mu[2]) > kMaxMu) {
      if (s.gradients) nu = regularised_cholesky(cur.J, factor);
      break;  // escaping to infinity: log Z has no minimiser (x outside the hull)
    }
  }

  // Gradient: grad N_a = -N_a J^-1 y_a / h (in physical units J_phys = h^2 J, dx = h y).
  // J^-1 from the factor of the final iterate (regularised if J was not safely definite).
  double grad2_max = 0.0, grad_norm_sum = 0.0;
  if (s.gradients) {
    double G[6];
    cholesky3_inverse(factor, G);
    write_shape_functions(sp, w, cur.inv_sum, inv_h, G, out, stride, support, grad_norm, grad2_max, grad_norm_sum);
  } else {
    write_values(sp, w, cur.inv_sum, out, stride, support);
    if (grad_norm) std::fill(grad_norm, grad_norm + sp.n, 0.0);  // (no gradients, so no norms: zeros, not stale ones)
  }
  lambda[0] = cur.mu[0] * inv_h;
  lambda[1] = cur.mu[1] * inv_h;
  lambda[2] = cur.mu[2] * inv_h;

  LmeResult res;
  res.iterations = iterations;
  res.converged = (status == LmeStatus::converged);
  res.residual = cur.residual;
  res.support_count = sp.n;
  res.status = status;
  res.grad2_max = grad2_max;
  res.written = sp.n;
  res.grad_norm_sum = grad_norm_sum;
  return res;
}


// The gather and the solve: the support from offset and tag (see gather_support), then its solve.
template <class Offset, class Tag>
LmeResult gather_and_solve(int K, double h, const LmeSettings& s, Offset&& offset, Tag&& tag, double* lambda,
                           double* out, int stride, int* support, double* grad_norm) {
  Support sp;
  double y_max2 = 0.0;
  int inside = 0;
  // One logarithm per point for both (two of them were 1 % of a cracked step).
  const double radius2 = support_radius2(s);
  const LmeStatus gathered = gather_support(K, h, s, radius2, offset, tag, sp, y_max2, inside);
  if (gathered != LmeStatus::converged) return fail(gathered, gathered == LmeStatus::too_many_nodes ? inside : 0);
  return solve_support(sp, y_max2, h, radius2, s, lambda, out, stride, support, grad_norm);
}

}  // namespace

LmeResult lme_evaluate_support(const double* dx, int K, double h, const LmeSettings& s, double* lambda,
                               double* out, int stride, int* support, double* grad_norm) {
  if (stride < 4 || K < 0 || lambda == nullptr || (K > 0 && (dx == nullptr || out == nullptr || support == nullptr)) ||
      !settings_ok(h, s)) {
    return fail(LmeStatus::bad_input, 0);
  }
  return gather_and_solve(
      K, h, s,
      [dx](int a, double d[3]) {
        d[0] = dx[3 * a];
        d[1] = dx[3 * a + 1];
        d[2] = dx[3 * a + 2];
        return true;
      },
      [](int a) { return a; }, lambda, out, stride, support, grad_norm);
}

LmeResult lme_evaluate_nodes(const double* x, const double* node_x, const int* candidates,
                             const std::uint8_t* left_out, int K, double h, const LmeSettings& s, double* lambda,
                             double* out, int stride, int* support, double* grad_norm) {
  if (stride < 4 || K < 0 || lambda == nullptr || x == nullptr ||
      (K > 0 && (node_x == nullptr || candidates == nullptr || out == nullptr || support == nullptr)) ||
      !settings_ok(h, s)) {
    return fail(LmeStatus::bad_input, 0);
  }
  const double x0 = x[0], x1 = x[1], x2 = x[2];
  return gather_and_solve(
      K, h, s,
      [=](int j, double d[3]) {
        if (left_out && left_out[j]) return false;
        const double* xa = &node_x[3 * static_cast<std::size_t>(candidates[j])];
        d[0] = x0 - xa[0];
        d[1] = x1 - xa[1];
        d[2] = x2 - xa[2];
        return true;
      },
      [candidates](int j) { return candidates[j]; }, lambda, out, stride, support, grad_norm);
}

}  // namespace otm
