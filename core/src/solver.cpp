// The OTM explicit update of Li, Habbal & Ortiz (2010), with the seed paper's equations:
//   (1)-(6)  local max-ent shape functions and their gradients, recomputed on every new configuration;
//   (7)      mass lumped from the material points: m_a = sum_p m_p N_a(x_p);
//   (8)      the incremental map phi_{k->k+1}(x) = sum_a x_{a,k+1} N_{a,k}(x), which moves the points
//            and gives the incremental deformation gradient from the OLD configuration's shape functions;
//   (9)      eigen-erosion (erosion.cpp).
// Time integration is the discrete Euler-Lagrange equation of the OTM action with lumped mass:
//   l_a <- l_a + (dt_k + dt_{k+1})/2 f_{a,k},  x_{a,k+1} = x_{a,k} + dt_{k+1} l_a / m_{a,k},
// where l_a is the nodal linear momentum carried from step to step (so sum_a l_a changes exactly by the
// impulse of the external forces: momentum is conserved to round-off). dt_0 = 0 makes the first step a
// Taylor step from the initial velocity.
#include "otm/solver.hpp"

#include "otm/parallel.hpp"
#include "four_lanes.hpp"

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>

namespace otm {

const char* const phase_names[n_phases] = {"search", "shape_functions", "gather", "stress", "scatter",
                                           "update", "contact", "erosion", "time_step"};

namespace {

using Clock = std::chrono::steady_clock;

// Gradient growth (squared) past which a point next to a crack counts as cut off: 10x in |grad N|.
constexpr double isolation_gradient_ratio2 = 100.0;
// Fraction of the stability limit 2 / omega_S that a cracked body may take, omega_S from the
// mass-scaled Gershgorin bound (gershgorin_omega2). The bound is an upper bound of the linearised
// system's omega_max (contact springs included), so the fraction only covers what linearisation
// leaves out: the stiffening in compression and the state changing within the step. The bound is
// loose besides: 2 / omega_S is 0.50-0.53 of the critical step power iteration measures at t = 0
// and 0.6-0.9 of it on cracked states (docs/stability.md), so a step at 0.8 of it stays below
// about 0.7 of the critical one.
constexpr double crack_step_fraction = 0.8;
// Radius of the sphere around a failed point that cuts supports, in units of the nodal spacing.
constexpr double crack_blocker_fraction = 0.65;
// failed_ values: a point eroded by Eq. (9) (or given as failed) cuts the supports across it; a
// point cut off by the crack fails without cutting more.
constexpr std::int8_t failed_cutting = 1, failed_isolated = 2;

// The dashpot's normal force 2 zeta sqrt(k m) (-v_n) (v_n > 0: separating), limited so that spring
// and dashpot together never pull the node back (contact pushes only). Its power -f_d v_n is >= 0:
// when unlimited it is 2 zeta sqrt(k m) v_n^2; when limited, f_d = -f_spring and v_n > 0.
double damping_force(double zeta, double k, double m, double vn, double spring_force) {
  return std::max(-2.0 * zeta * std::sqrt(k * m) * vn, -spring_force);
}
// Fraction of its mass below which a node counts as stripped by a crack in one step.
constexpr double abrupt_mass_loss = 0.5;
// Fraction of its initial mass below which a node, once a crack runs, stands for no material wherever
// it is (add_crack_mass): a node left in an opening crack keeps one intact point at the edge of its
// reach after the faces and the failed points have moved out of its lists. Measured: the
// paper-resolution half model at 0.65 ms, a node at 4e-4 of its initial mass whose row set the step
// of the whole beam to 1.6e-8 s, an eighth of the spacing's, to the end of the run; the default
// study's 10 mm beam at 1.76 m/s, one at 3.6 % that held the step at 0.41 of the spacing's from
// 0.2 ms on. Inside an intact body the points move little against the nodes, which keep most of
// their mass.
constexpr double stranded_mass_fraction = 0.1;
// Up to this fraction of its initial mass, a node counts as stranded too when at most
// stranded_intact_points intact points hold a shape function at it. The paper-resolution full model
// had one on the side face at 0.100 of its mass with one intact point that held the step at 0.58 of
// the spacing's from 0.128 to 0.196 ms. In the paper scene's states at 0.12-0.5 ms (half and full
// model) the nodes that support no failed point were either stranded (0-4 intact points in their
// support, at most 0.26 of their mass at t = 0) or held by 88 intact points or more (a node inside
// the material carries 100-200) with at least 0.5 of it; the point count keeps intact nodes that
// lost mass out of it whatever the scene. At coarse h such nodes decide late failures: the default
// study's 15 mm beam at 0.881 m/s dissipated 130 / 145 / 229 J/m^2 (G_c 141) in three runs 1e-4
// apart in the speed, against 226 / 239 / 228 with the fraction 0.1 alone (docs/performance.md
// "Twenty-first part").
constexpr double stranded_support_fraction = 0.4;
constexpr int stranded_intact_points = 8;
// Depth of the contact zone that does not erode, in nodal spacings from the rigid body's surface.
constexpr double contact_exempt_spacings = 1.0;
// A point counts as supported by a node in contact with another deformable body when that node's
// shape function there exceeds this (the whole support).
constexpr double body_contact_exempt_weight = 1e-9;
// Absolute slack in a kept point's bound 1 / (1 - 2 strain) on |F_since^-T|^2 (keep_shape_functions):
// C = F^T F is rounded by a few ulp of 1, far below this.
constexpr double gradient_bound_margin = 1e-12;
// Relative margin on the lagged bound of the post-failure step (estimate_time_step): far above the
// rounding of its sums (about 1e-14), far below anything that would make it skip less.
constexpr double lagged_bound_margin = 1e-12;
// A node whose 1 / sqrt(m) grew by more than this since the step before has its points' rows summed
// exactly in the lagged bound; the others' are scaled by it (the bound is then at most this much
// looser than the exact one, where the post-failure step has a margin of 20-30 % after the crack).
constexpr double lagged_mass_ratio_allowance = 1.05;
// Beyond this many nodes whose lagged rows refuse the step, their exact rows (each node's 100-300
// points' sums, on one thread) would cost about what the full pass over the entries costs on two.
constexpr int few_exact_rows_limit = 64;
// Power iterations for omega_max in the time-step check (check_time_step): within 0.3 % of the
// converged value on the drop-weight beam, 0.5 s at 3,800 points on one thread.
constexpr int stability_iterations = 100;
// Newton iterations per step for the shape functions of a failed point (see evaluate_shape_functions).
constexpr int failed_point_max_iterations = 4;

struct PhaseTimer {
  std::array<double, n_phases>& acc;
  Phase phase;
  Clock::time_point start = Clock::now();
  ~PhaseTimer() { acc[phase] += std::chrono::duration<double>(Clock::now() - start).count(); }
};

// How far ahead (in entries) the point-major passes ask for nd_: the hardware prefetcher of the
// machines measured here left the plain sequential loads waiting (docs/performance.md). 64 entries
// (2 KB) rather than 16: on session 25's machine (AMD EPYC family 26) 0.92-0.96 of the step from the
// saved states and 0.97-0.99 over the paper's 1 ms (on session 13's machine 64 had been
// inconclusive against 16); 32 was no better than 16, 96 no better than 64.
constexpr int nd_prefetch_entries = 64;

inline void prefetch(const void* p) {
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(p);
#else
  (void)p;
#endif
}

inline void prefetch_for_write(const void* p) {
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(p, 1);
#else
  (void)p;
#endif
}

// |grad N| of one entry (N, grad N): the expression the LME's cached norms use too (the same bits).
inline double entry_gradient_norm(const double* entry) {
  return std::sqrt(entry[1] * entry[1] + entry[2] * entry[2] + entry[3] * entry[3]);
}

// A point's displacement u_p = sum_a N_a u_a and its increment dF = I + sum_a u_a (x) grad N_a in one
// pass over its entries (N, grad N): row i of the result is (u_p,i, dF_i0, dF_i1, dF_i2), each row the
// sum of u_a,i times the entry, starting from (0, delta_i0, delta_i1, delta_i2). Every element adds
// the same products in the same order as one scalar sum per element would (the same bits); in four
// lanes one load and three multiply-adds of a row serve an entry. Compiled for AVX2 too and chosen when
// the module loads, without FMA, so both builds give the same bits (four_lanes.hpp).
static_assert(Simulation::nd_stride == 4, "displacement_rows reads an entry (N, grad N) as four doubles");

OTM_AVX2_CLONES
void displacement_rows(const double* nd, const int* node, int begin, int end, const double* ndx, double diagonal,
                       double rows[12]) {
#ifdef OTM_FOUR_LANES
  using Row = lanes::Four;
  Row r0 = {0.0, diagonal, 0.0, 0.0}, r1 = {0.0, 0.0, diagonal, 0.0}, r2 = {0.0, 0.0, 0.0, diagonal};
  for (int e = begin; e < end; ++e) {
    prefetch(&nd[4 * static_cast<std::size_t>(e + nd_prefetch_entries)]);
    Row w;
    std::memcpy(&w, &nd[4 * static_cast<std::size_t>(e)], sizeof w);
    const double* u = &ndx[3 * node[e]];
    r0 += u[0] * w;
    r1 += u[1] * w;
    r2 += u[2] * w;
  }
  std::memcpy(rows, &r0, sizeof r0);
  std::memcpy(rows + 4, &r1, sizeof r1);
  std::memcpy(rows + 8, &r2, sizeof r2);
#else
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j) rows[4 * i + j] = j == i + 1 ? diagonal : 0.0;
  for (int e = begin; e < end; ++e) {
    const double* w = &nd[4 * static_cast<std::size_t>(e)];
    const double* u = &ndx[3 * node[e]];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 4; ++j) rows[4 * i + j] += u[i] * w[j];
  }
#endif
}

// One point's terms of assemble_nodal, into the sums of its block (acc: node_acc_stride
// doubles per row, node a's row slot[a]: m, q, f, then the crack's Gershgorin row; lagged_row and
// by_crack by the same rows): m_p N, m_p N v_p, -V_p sigma_p grad N
// and, when crack_rows, |grad N| gsum_p (|grad N| from gnorm when the shape functions cached it,
// else from the entry, by entry_gradient_norm); by_crack (or null): 1 at the nodes of a failed point.
// c: the point's carry row. In lanes, the mass and momentum as
// m_p N (1, v_p) and the force as V_p times the columns of sigma combined with grad N: each element is
// the scalar expression of before, in its order (the same bits; lane 3 of the force adds an exact
// zero to the crack row, which is never -0).
static_assert(Simulation::node_acc_stride == 8, "scatter_point adds a node's sums as two rows of four");

OTM_AVX2_CLONES
void scatter_point(const double* nd, const int* node, const int* slot, int begin, int end, const double* c,
                   const double* gnorm, bool crack_rows, bool momentum, double* acc, double* lagged_row,
                   std::uint8_t* by_crack) {
  const double* sg = c + 5;
  const double v = c[4];
  // A failed point (no volume, no stress, no crack row) adds only its mass and momentum: its force
  // and row terms are zeros, so the force half of each node's sums is not touched (half of the paper
  // run's points once the beam has broken).
  const bool forces = v != 0.0 || c[14] != 0.0;
  // Its nodes are by the crack (add_crack_mass): marked here, where its entries pass anyway.
  const bool mark = by_crack && v == 0.0;
  const double v0 = momentum ? c[1] : 0.0, v1 = momentum ? c[2] : 0.0, v2 = momentum ? c[3] : 0.0;
#ifdef OTM_FOUR_LANES
  using Row = lanes::Four;
  const Row mv = {1.0, v0, v1, v2};
  const Row s0 = {sg[0], sg[3], sg[6], 0.0}, s1 = {sg[1], sg[4], sg[7], 0.0}, s2 = {sg[2], sg[5], sg[8], 0.0};
#endif
  for (int e = begin; e < end; ++e) {
    prefetch(&nd[4 * static_cast<std::size_t>(e + nd_prefetch_entries)]);
    const int a = slot[node[e]];
    if (mark) by_crack[a] = 1;
    const double* ne = &nd[4 * static_cast<std::size_t>(e)];
    const double w = c[0] * ne[0];
    double* sum = &acc[static_cast<std::size_t>(Simulation::node_acc_stride) * a];
#ifdef OTM_FOUR_LANES
    Row m;
    std::memcpy(&m, sum, sizeof m);
    m += w * mv;
    std::memcpy(sum, &m, sizeof m);
    if (!forces) continue;
    Row f;
    std::memcpy(&f, sum + 4, sizeof f);
    f -= v * (s0 * ne[1] + s1 * ne[2] + s2 * ne[3]);
    std::memcpy(sum + 4, &f, sizeof f);
#else
    sum[0] += w;
    sum[1] += w * v0;
    sum[2] += w * v1;
    sum[3] += w * v2;
    if (!forces) continue;
    const double* dn = ne + 1;
    sum[4] -= v * (sg[0] * dn[0] + sg[1] * dn[1] + sg[2] * dn[2]);
    sum[5] -= v * (sg[3] * dn[0] + sg[4] * dn[1] + sg[5] * dn[2]);
    sum[6] -= v * (sg[6] * dn[0] + sg[7] * dn[1] + sg[8] * dn[2]);
#endif
    if (crack_rows) sum[7] += (gnorm ? gnorm[e] : entry_gradient_norm(ne)) * c[14];
    if (lagged_row) lagged_row[a] += gnorm[e] * c[15];  // (only with the norms cached)
  }
}

// One point's momentum m_p N_ap v_p into the sums q_a (the first three of node_acc_stride doubles per
// row, node a's row slot[a]) of its block; mv = (m_p, v_p). In lanes as (q, spare) += w (v_p, 0): each of the three
// is the scalar sum of before, and the fourth lane, which the gather never reads, adds a zero.
OTM_AVX2_CLONES
void scatter_momentum(const double* nd, const int* node, const int* slot, int begin, int end, const double mv[4],
                      double* acc) {
#ifdef OTM_FOUR_LANES
  using Row = lanes::Four;
  const Row v = {mv[1], mv[2], mv[3], 0.0};
#endif
  for (int e = begin; e < end; ++e) {
    const int a = slot[node[e]];
    const double w = mv[0] * nd[Simulation::nd_stride * static_cast<std::size_t>(e)];
    double* q = &acc[static_cast<std::size_t>(Simulation::node_acc_stride) * a];
#ifdef OTM_FOUR_LANES
    Row sum;
    std::memcpy(&sum, q, sizeof sum);
    sum += w * v;
    std::memcpy(q, &sum, sizeof sum);
#else
    for (int d = 0; d < 3; ++d) q[d] += w * mv[1 + d];
#endif
  }
}

// Element i of a node's rows (stride doubles each) added in block order: the node's sum from its
// blocks' sums. A block that holds no row of the node would have added +0, which changes no sum
// (a block's sum starts from +0 and so is never -0); a node no block holds sums to +0.
inline double over_blocks(const double* acc, std::size_t stride, const int* rows, int n, int i) {
  if (n == 0) return 0.0;
  double sum = acc[stride * static_cast<std::size_t>(rows[0]) + i];
  for (int j = 1; j < n; ++j) sum += acc[stride * static_cast<std::size_t>(rows[j]) + i];
  return sum;
}

// Where run k of n items cut into `runs` runs of (nearly) equal length begins; k = runs gives n. The
// point blocks, the threads' runs of blocks and the energies' node ranges are all cut so.
inline int run_begin(int n, int k, int runs) { return static_cast<int>(static_cast<long>(n) * k / runs); }

// The calling thread's number in its OpenMP team and the team's size (0 and 1 outside a parallel
// region or without OpenMP).
inline void team_place(int& me, int& team) {
#ifdef OTM_HAVE_OPENMP
  me = omp_get_thread_num();
  team = omp_get_num_threads();
#else
  me = 0;
  team = 1;
#endif
}

// take_runs's claims for n units, all free (reallocated only when n changes).
void reset_claims(std::unique_ptr<std::atomic<std::uint8_t>[]>& claims, int& size, int n) {
  if (size != n) {
    claims.reset(new std::atomic<std::uint8_t>[n]);
    size = n;
  }
  for (int u = 0; u < n; ++u) claims[u].store(0, std::memory_order_relaxed);
}

// Units 0 .. run_first(team) - 1 among a team, each to the one thread that claims it first: the calling
// thread's own run run_first(me) .. run_first(me + 1) - 1 in order, then each other thread's run from
// its end back to the first unit already claimed (by its owner, which walks forward, or by another
// thread). body(u) runs for every unit this thread claims. claims[u] is 0 for a free unit; resetting
// them before the parallel region orders the resets before the claims.
template <class RunFirst, class Body>
void take_runs(std::atomic<std::uint8_t>* claims, RunFirst&& run_first, Body&& body) {
  auto take = [&](int u) { return claims[u].exchange(1, std::memory_order_relaxed) == 0; };
  int me, team;
  team_place(me, team);
  for (int u = run_first(me), last = run_first(me + 1); u < last; ++u)
    if (take(u)) body(u);
  for (int j = 1; j < team; ++j) {
    const int other = (me + j) % team;
    for (int u = run_first(other + 1) - 1, first = run_first(other); u >= first; --u) {
      if (!take(u)) break;
      body(u);
    }
  }
}

// The i < n for which listed(i) is true, ascending, into out: with `parallel`, each thread lists its
// static share (shares: one list per thread, kept between calls), and the shares follow the thread
// numbers, so their lists one after another are ascending: the list a serial scan makes, without a
// serial pass over every item. listed(i) may write item i's own data.
template <class Listed>
void list_ascending(int n, bool parallel, std::vector<std::vector<int>>& shares, std::vector<int>& out,
                    Listed listed) {
  int used = 1;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (parallel)
#endif
  {
    int me, team;
    team_place(me, team);
#ifdef OTM_HAVE_OPENMP
#pragma omp single
#endif
    {
      used = team;
      if (shares.size() < static_cast<std::size_t>(team)) shares.resize(team);
    }
    std::vector<int>& mine = shares[me];
    mine.clear();
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static)
#endif
    for (int i = 0; i < n; ++i)
      if (listed(i)) mine.push_back(i);
  }
  out.clear();
  for (int t = 0; t < used; ++t) out.insert(out.end(), shares[t].begin(), shares[t].end());
}

inline Eigen::Map<const Eigen::Vector3d> vec3(const double* p) { return Eigen::Map<const Eigen::Vector3d>(p); }
inline Eigen::Map<Eigen::Vector3d> vec3(double* p) { return Eigen::Map<Eigen::Vector3d>(p); }
inline Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> mat3(double* p) {
  return Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(p);
}
inline Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> mat3(const double* p) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(p);
}

// Closest point of the triangle (p0, p1, p2) to x and its barycentric weights w (Ericson,
// Real-Time Collision Detection, 5.1.5: the Voronoi region of x among vertices, edges and face).
Eigen::Vector3d closest_on_triangle(const Eigen::Vector3d& x, const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                                    const Eigen::Vector3d& p2, Eigen::Vector3d& w) {
  const Eigen::Vector3d e1 = p1 - p0, e2 = p2 - p0, r0 = x - p0;
  const double d1 = e1.dot(r0), d2 = e2.dot(r0);
  if (d1 <= 0.0 && d2 <= 0.0) { w = {1, 0, 0}; return p0; }
  const Eigen::Vector3d r1 = x - p1;
  const double d3 = e1.dot(r1), d4 = e2.dot(r1);
  if (d3 >= 0.0 && d4 <= d3) { w = {0, 1, 0}; return p1; }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double s = d1 / (d1 - d3);
    w = {1 - s, s, 0};
    return p0 + s * e1;
  }
  const Eigen::Vector3d r2 = x - p2;
  const double d5 = e1.dot(r2), d6 = e2.dot(r2);
  if (d6 >= 0.0 && d5 <= d6) { w = {0, 0, 1}; return p2; }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double s = d2 / (d2 - d6);
    w = {1 - s, 0, s};
    return p0 + s * e2;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    w = {0, 1 - s, s};
    return p1 + s * (p2 - p1);
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, u = vc * denom;
  w = {1 - v - u, v, u};
  return p0 + v * e1 + u * e2;
}

// The impulses accumulated per body as a flat array, the accumulators reset.
std::vector<double> drain(std::vector<Eigen::Vector3d>& acc) {
  std::vector<double> out(3 * acc.size());
  for (std::size_t k = 0; k < acc.size(); ++k) {
    for (int d = 0; d < 3; ++d) out[3 * k + d] = acc[k][d];
    acc[k].setZero();
  }
  return out;
}

}  // namespace

double Energies::largest() const {
  return std::max({std::abs(kinetic), std::abs(rigid_kinetic), std::abs(strain), std::abs(contact),
                   std::abs(fracture), std::abs(contact_dissipation), std::abs(remap),
                   std::abs(external_work)});
}

Simulation::Simulation(const double* node_x, const double* node_h, int n_nodes, const double* point_x,
                       const double* point_volume, const double* point_h, const int* point_material,
                       int n_points, std::vector<Material> materials, SolverSettings settings)
    : n_nodes_(n_nodes), n_points_(n_points), materials_(std::move(materials)), settings_(settings) {
  nX0_.assign(node_x, node_x + 3 * n_nodes);
  nh_.assign(node_h, node_h + n_nodes);
  pX0_.assign(point_x, point_x + 3 * n_points);
  pV0_.assign(point_volume, point_volume + n_points);
  ph_.assign(point_h, point_h + n_points);
  pmat_.assign(point_material, point_material + n_points);
  for (const Material& m : materials_) p_wave_moduli_.push_back(m.p_wave_modulus());
  nv_.assign(3 * n_nodes, 0.0);
  fixed_.assign(n_nodes, 0);
}

void Simulation::set_node_velocity(const double* v) { nv_.assign(v, v + 3 * n_nodes_); }

void Simulation::set_fixed(const std::uint8_t* flags) { fixed_.assign(flags, flags + n_nodes_); }

void Simulation::set_mirror_plane(int axis) {
  if (axis < -1 || axis > 2) throw std::invalid_argument("set_mirror_plane: axis must be -1, 0, 1 or 2");
  mirror_axis_ = axis;
}

int Simulation::add_rigid(const RigidBody& body) {
  RigidBody b = body;
  b.direction.normalize();
  rigid_.push_back(b);
  rigid_x_.push_back(b.point);
  rigid_x0_.push_back(b.point);
  rigid_force_.push_back(Eigen::Vector3d::Zero());
  rigid_impulse_.push_back(Eigen::Vector3d::Zero());
  return static_cast<int>(rigid_.size()) - 1;
}

void Simulation::set_fracture_region(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  has_region_ = true;
  region_lo_ = lo;
  region_hi_ = hi;
}

int Simulation::add_tracer(const Eigen::Vector3d& x) {
  for (int d = 0; d < 3; ++d) pX0_.push_back(x[d]);
  // A tracer takes the spacing of the nearest material point: it samples the same interpolation.
  int best = 0;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (int p = 0; p < n_points_; ++p) {
    const double d2 = (vec3(&pX0_[3 * p]) - x).squaredNorm();
    if (d2 < best_d2) { best_d2 = d2; best = p; }
  }
  ph_.push_back(ph_[best]);
  tracer_nearest_.push_back(best);  // and the body of that point
  return static_cast<int>(ph_.size()) - n_points_ - 1;
}

void Simulation::set_bodies(const int* node_body, const int* point_body, const std::vector<double>& body_spacing,
                            const int* triangles, int n_triangles) {
  nbody_.assign(node_body, node_body + n_nodes_);
  pbody_.assign(point_body, point_body + n_points_);
  n_bodies_ = static_cast<int>(body_spacing.size());
  const int n_pairs = n_bodies_ * (n_bodies_ - 1) / 2;
  // A node deeper than half a spacing behind the closest face has not crossed it in one step: it is
  // near the opposite face of a thin part, or inside from the start, and is not pushed.
  body_depth_.resize(n_bodies_);
  for (int b = 0; b < n_bodies_; ++b) body_depth_[b] = 0.5 * body_spacing[b];
  tri_.assign(triangles, triangles + 3 * n_triangles);
  std::vector<std::uint8_t> on_surface(n_nodes_, 0);
  for (int v : tri_) on_surface[v] = 1;
  surface_nodes_.clear();
  for (int a = 0; a < n_nodes_; ++a)
    if (on_surface[a]) surface_nodes_.push_back(a);
  pair_force_.assign(n_pairs, Eigen::Vector3d::Zero());
  pair_impulse_.assign(n_pairs, Eigen::Vector3d::Zero());
}

std::vector<std::pair<int, int>> Simulation::body_pairs() const {
  std::vector<std::pair<int, int>> out;
  for (int i = 0; i < n_bodies_; ++i)
    for (int j = i + 1; j < n_bodies_; ++j) out.emplace_back(i, j);
  return out;
}

bool Simulation::initialise(Instability& error) {
  n_all_ = static_cast<int>(ph_.size());
  nx_ = nX0_;
  px_ = pX0_;
  ndx_.assign(3 * n_nodes_, 0.0);
  nf_.assign(3 * n_nodes_, 0.0);
  nm_.assign(n_nodes_, 0.0);
  nl_.assign(3 * n_nodes_, 0.0);
  pF_.assign(9 * n_all_, 0.0);
  for (int p = 0; p < n_all_; ++p) pF_[9 * p] = pF_[9 * p + 4] = pF_[9 * p + 8] = 1.0;
  pV_ = pV0_;
  pm_.resize(n_points_);
  for (int p = 0; p < n_points_; ++p) pm_[p] = materials_[pmat_[p]].density * pV0_[p];
  lambda_.assign(3 * n_all_, 0.0);
  sigma_.assign(9 * n_points_, 0.0);
  w_.assign(n_points_, 0.0);
  wt_.assign(n_points_, 0.0);
  stretch_.assign(n_points_, 1.0);
  stretch_known_.assign(n_points_, 1);
  stretch_upper_.assign(n_points_, 1.0);
  last_spacing_step_ = std::numeric_limits<double>::infinity();
  carry_.assign(carry_stride * static_cast<std::size_t>(n_points_), 0.0);  // velocities 0 until the first step
  for (int p = 0; p < n_points_; ++p) carry_[carry_stride * static_cast<std::size_t>(p)] = pm_[p];
  grad2_.assign(n_points_, 0.0);
  grad2_0_.clear();
  if (keeps_shape_functions()) {
    F_solved_inverse_.assign(9 * static_cast<std::size_t>(n_points_), 0.0);
    lambda_solved_.assign(3 * static_cast<std::size_t>(n_points_), 0.0);
    gradient_map_.assign(9 * static_cast<std::size_t>(n_points_), 0.0);
    gradient_bound2_.assign(n_points_, 1.0);
    grad2_solved_.assign(n_points_, 0.0);
    must_solve_.assign(n_points_, 1);
    kept_.assign(n_points_, 0);
    norms_current_.assign(n_points_, 0);
    keep_predicted_.assign(n_points_, 0);
    momentum_left_out_.assign(n_points_, 0);
  }
  failed_.assign(n_all_, 0);
  debris_.assign(n_points_, 0);
  debris_points_.clear();
  radius_.resize(n_all_);
  double h_min = std::numeric_limits<double>::infinity();
  for (int p = 0; p < n_all_; ++p) {
    const double beta = settings_.lme.gamma / (ph_[p] * ph_[p]);
    radius_[p] = lme_support_radius(beta, settings_.lme.support_tolerance);
    h_min = std::min(h_min, ph_[p]);
  }
  skin_ = settings_.skin_fraction * h_min;
  supports_.set_reference(nX0_.data(), n_nodes_, pX0_.data(), n_all_);
  supports_.set_blockers(blockers_);
  if (n_bodies_ > 1) {
    pbody_.resize(n_points_);
    for (int t : tracer_nearest_) pbody_.push_back(pbody_[t]);
    supports_.set_groups(nbody_, pbody_);
  }

  // Eigen-erosion candidates: fracture materials, inside the region when one is given.
  std::vector<int> cand;
  std::vector<double> eps, cst, gc;
  std::vector<int> cand_body;
  for (int p = 0; p < n_points_; ++p) {
    const Material& m = materials_[pmat_[p]];
    if (!m.fracture) continue;
    if (has_region_) {
      const auto X = vec3(&pX0_[3 * p]);
      if ((X.array() < region_lo_.array()).any() || (X.array() > region_hi_.array()).any()) continue;
    }
    cand.push_back(p);
    if (n_bodies_ > 1) cand_body.push_back(pbody_[p]);
    eps.push_back(m.epsilon);
    cst.push_back(m.erosion_constant);
    gc.push_back(m.fracture_energy);
  }
  // Any point of a fracture material may be cut off by a crack, inside the region or not.
  can_isolate_.assign(n_all_, 0);
  for (int p = 0; p < n_points_; ++p) can_isolate_[p] = materials_[pmat_[p]].fracture ? 1 : 0;
  tensile_wanted_.assign(n_points_, 0);
  for (int p : cand) tensile_wanted_[p] = 1;
  erosion_.configure(std::move(cand), std::move(eps), std::move(cst), std::move(gc), std::move(cand_body));

  {
    PhaseTimer t{timers_, phase_search};
    supports_.update(nx_.data(), px_.data(), radius_.data(), skin_, true);
    ++layout_;
  }
  compute_shape_functions(false, error);
  if (error.happened) return false;
  lambda_prev_ = lambda_;
  lambda_prev_dt_ = 0.0;
  grad2_0_ = grad2_;
  if (!update_stress(error)) return false;
  assemble_nodal();
  m0_ = nm_;
  crack_added_.assign(n_nodes_, 0.0);
  double total_mass = 0.0;
  for (double m : nm_) total_mass += m;
  mass_floor_ = 1e-12 * total_mass / std::max(1, n_nodes_);
  // Initial momentum from the nodal velocities given.
  for (int a = 0; a < n_nodes_; ++a)
    for (int d = 0; d < 3; ++d) {
      if (fixed_[a] & (1u << d)) nv_[3 * a + d] = 0.0;
      nl_[3 * a + d] = nm_[a] * nv_[3 * a + d];
    }
  estimate_time_step(spacing_step());
  contact_dt_ = dt_next_;

  if (!check_time_step(error)) return false;
  contact_forces();
  dt_prev_ = 0.0;
  initialised_ = true;
  const Energies e = energies();
  energy0_ = e.total();
  energy_scale_ = e.largest();
  return true;
}

void Simulation::compute_shape_functions(bool count_newton, Instability& error) {
  const std::vector<int> unconverged = evaluate_shape_functions(count_newton);  // ascending
  std::vector<int> isolated;
  std::size_t next = 0;
  for (int p = 0; p < n_points_; ++p) {
    const bool converged = !(next < unconverged.size() && unconverged[next] == p);
    if (!converged) ++next;
    switch (solve_verdict(p, converged)) {
      case SolveVerdict::fine: break;
      case SolveVerdict::isolated: isolated.push_back(p); break;
      case SolveVerdict::unstable: error = shape_function_error(p); return;
    }
  }
  // Isolated points fail without cutting more supports themselves (otherwise each cut-off point
  // would cut off its neighbours in turn, through the whole body), so one pass settles it.
  fail(isolated, false);
  n_isolated_ += static_cast<long>(isolated.size());
}

Simulation::SolveVerdict Simulation::solve_verdict(int p, bool converged) const {
  // A point next to a crack may be left with too few visible nodes once the failed points cut its
  // supports: it is then isolated by the crack and fails too (it keeps its mass). Anywhere else a
  // failed solve is an instability. (Failed points and tracers are never judged: their solves may
  // stop short, evaluate_shape_functions.)
  if (p >= n_points_ || failed_[p]) return SolveVerdict::fine;
  // A point next to the crack whose remaining supports are nearly flat has gradients many times
  // its initial ones: it is as good as cut off, and keeping it would force a tiny time step.
  const bool by_crack = can_isolate_[p] && n_failed_ > 0;
  const bool steep = by_crack && !grad2_0_.empty() && grad2_[p] > isolation_gradient_ratio2 * grad2_0_[p];
  if (converged && !steep) return SolveVerdict::fine;
  return by_crack ? SolveVerdict::isolated : SolveVerdict::unstable;
}

Instability Simulation::shape_function_error(int p) const {
  const int* off = supports_.offsets();
  std::ostringstream msg;
  const int k = off[p + 1] - off[p];
  if (k > lme_max_support)
    msg << "too many nodes in a shape-function support (" << k << " candidates, the local max-ent solver "
        << "takes at most " << lme_max_support << "): the point's spacing h_p = " << ph_[p]
        << " m is much larger than the node spacing around it (a steeply graded mesh: lower h_far / h)";
  else
    msg << "degenerate shape-function support (local max-ent Newton solve did not converge, " << k
        << " candidate nodes)";
  return {true, step_, time_, msg.str(), p, vec3(&px_[3 * p])};
}

LmeSettings Simulation::failed_point_settings() const {
  // A failed point only carries its mass and momentum: its N must sum to one (true at any lambda),
  // exact linear reproduction does not matter. Next to a crack its support is often degenerate and
  // the solve would run to max_iterations every step; capped, lambda still improves from step to
  // step through the warm start.
  LmeSettings failed_lme = settings_.lme;
  failed_lme.max_iterations = std::min(failed_lme.max_iterations, failed_point_max_iterations);
  // Its N lump its mass and momentum and move it; its gradients would only drive its F, which carries
  // no stress any more (update_points keeps the F and volume it failed with).
  failed_lme.gradients = false;
  return failed_lme;
}

LmeResult Simulation::solve_point(int p, const LmeSettings& failed_lme, bool keep_norms) {
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  const std::uint8_t* blocked = supports_.blocked();
  const int begin = off[p], k = off[p + 1] - begin;
  // The solve below takes long enough to bring in the lines this point's results go to.
  for (int j = 0; j < k; j += 2) prefetch_for_write(&nd_[nd_stride * static_cast<std::size_t>(begin + j)]);
  // The pairs a crack blocked are left out of the solve. A failed point's gradient norms are not
  // kept: it adds no force, crack row or Gershgorin term (its point sums are 0), so nothing reads them.
  const bool point = p < n_points_;
  const bool failed_point = point && failed_[p];
  const LmeResult r = lme_evaluate_nodes(&px_[3 * p], nx_.data(), &idx[begin], blocked ? &blocked[begin] : nullptr, k,
                                         ph_[p], failed_point ? failed_lme : settings_.lme, &lambda_[3 * p],
                                         &nd_[nd_stride * static_cast<std::size_t>(begin)], nd_stride,
                                         &shape_node_[begin],
                                         point && keep_norms && !failed_point ? &gnorm_[begin] : nullptr);
  shape_end_[p] = begin + r.written;
  if (point) {
    // No visible node left: the crack has cut it off (a point inside a cluster of failed ones). Any
    // other failure to solve is judged by solve_verdict.
    const std::uint8_t cut_off = r.status == LmeStatus::no_support;
    if (debris_[p] != cut_off) {
      debris_[p] = cut_off;
      debris_changed_.store(true, std::memory_order_relaxed);
    }
    grad2_[p] = r.grad2_max;
  }
  if (point && keep_norms) gnorm_sum_[p] = r.grad_norm_sum;
  if (point && keeps_shape_functions()) {
    kept_[p] = 0;
    grad2_solved_[p] = r.grad2_max;
    norms_current_[p] = keep_norms;
    keep_predicted_[p] = !failed_point;  // (no strain since this solve)
    if (!failed_point) {
      mat3(&F_solved_inverse_[9 * static_cast<std::size_t>(p)]) = mat3(&pF_[9 * p]).inverse();
      for (int d = 0; d < 3; ++d) lambda_solved_[3 * static_cast<std::size_t>(p) + d] = lambda_[3 * p + d];
      must_solve_[p] = 0;
    }
  }
  return r;
}

// Between solves a point keeps its N, and its gradients are those of its last solve pushed forward by
// the deformation since: grad N_a = F_since^-T g_a, F_since = F F_solve^-1 (Eq. (8) made F from these
// gradients step by step). Then sum_a x_a (x) grad N_a = F_since F_since^-1 = I on the new
// configuration, and sum_a N_a x_a = x_p holds as before, so the functions stay consistent to first
// order: the total-Lagrangian form of the same scheme, with the configuration of the last solve as the
// reference. For a rigid motion they are the LME functions of the new configuration exactly (these
// depend only on the distances and directions to the nodes); under a strain e they differ from those
// by O(e), so the point solves again once its strain since the last solve passes resolve_strain. The
// entries keep g_a; the push Q^T = F_since^-T is applied once per point by the passes that read the
// gradients (as the step's dF^-T applied to every entry at every step, it had cost a seventh of the
// paper run). lambda, a vector with lambda . (x_p - x_a) in the exponent, is pushed by the same Q^T
// from its solved value: the start of its next solve.
bool Simulation::keep_shape_functions(int p, bool keep_norms, LmeResult& result) {
  // A failed point solves at every step, as in the reference scheme: kept, its mass would stay with
  // the nodes it was lumped to instead of following the crack faces apart, which changes the crack
  // (docs/lme.md "Kept shape functions": at 2 mm the dissipated energy rose by 14 %).
  // The strain test of the step before decides (keep_predicted_): the gather had to know which
  // points keep before any block added their momentum (restore_old_momentum). A point thus solves
  // one step after its strain passed resolve_strain, at most one step's strain (~1e-6) later.
  if (!keeps_shape_functions() || p >= n_points_ || !keep_predicted_[p] || failed_[p] || must_solve_[p]) return false;
  const std::size_t q = 9 * static_cast<std::size_t>(p);
  const Eigen::Matrix3d F_since = mat3(&pF_[q]) * mat3(&F_solved_inverse_[q]);
  const double strain = 0.5 * (F_since.transpose() * F_since - Eigen::Matrix3d::Identity()).norm();
  keep_predicted_[p] = strain <= settings_.resolve_strain;
  mat3(&gradient_map_[q]) = F_since.inverse();
  // |F_since^-T|_2^2 = 1 / lambda_min(C), C = F_since^T F_since, and lambda_min(C) >= 1 - |C - I|_2
  // >= 1 - |C - I|_F = 1 - 2 strain; the margin covers the rounding of C (a few ulp).
  gradient_bound2_[p] = 1.0 / (1.0 - 2.0 * strain - gradient_bound_margin);
  kept_[p] = 1;
  if (keep_norms && !norms_current_[p]) {
    double norm_sum = 0.0;
    for (int e = supports_.offsets()[p]; e < shape_end_[p]; ++e) {
      gnorm_[e] = entry_gradient_norm(&nd_[nd_stride * static_cast<std::size_t>(e)]);
      norm_sum += gnorm_[e];
    }
    gnorm_sum_[p] = norm_sum;
    norms_current_[p] = 1;
  }
  vec3(&lambda_[3 * p]) = mat3(&gradient_map_[q]).transpose() * vec3(&lambda_solved_[3 * p]);
  grad2_[p] = gradient_bound2_[p] * grad2_solved_[p];
  result = LmeResult{};
  result.converged = true;
  result.status = LmeStatus::converged;
  result.support_count = result.written = shape_end_[p] - supports_.offsets()[p];
  result.grad2_max = grad2_[p];
  result.grad_norm_sum = keep_norms ? gnorm_sum_[p] : 0.0;
  return true;
}

void Simulation::carry_volume_and_stress(int p, double* c) const {
  c[4] = failed_[p] ? 0.0 : pV_[p];  // (a failed point's stress is zero anyway)
  const double* sigma = &sigma_[9 * static_cast<std::size_t>(p)];
  if (!maps_gradients(p)) {
    std::copy(sigma, sigma + 9, c + 5);
    return;
  }
  mat3(c + 5) = mat3(sigma) * mat3(&gradient_map_[9 * static_cast<std::size_t>(p)]).transpose();
}

void Simulation::carry_shape_functions() {
  const std::vector<int>& old_offsets = supports_.previous_offsets();
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  const std::uint8_t* blocked = supports_.blocked();
  const std::size_t nnz = static_cast<std::size_t>(off[n_all_]);
  // Into the spare arrays, kept from one rebuild to the next: fresh ones (36 MB of entries in the
  // paper's half model) cost their zeroing and page faults at every rebuild, and the loop ran on one
  // thread: 44 ms per rebuild, as much as the new lists themselves.
  if (nd_spare_.size() < nd_stride * nnz) nd_spare_.resize(nd_stride * nnz);
  if (shape_node_spare_.size() < nnz) shape_node_spare_.resize(nnz);
  shape_end_spare_.resize(n_all_);
  carry_lost_.assign(n_points_, 0);
  double* nd = nd_spare_.data();
  int* node = shape_node_spare_.data();
  int* end = shape_end_spare_.data();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n_all_ >= parallel_thresholds.heavy)
#endif
  for (int p = 0; p < n_all_; ++p) {
    end[p] = off[p];
    if (p >= n_points_ || failed_[p] || must_solve_[p]) continue;
    // The kept nodes, ascending, against the new candidates, ascending: one merge walk (each kept node
    // found takes a candidate of its own, so the entries fit the new range).
    const int first = old_offsets[p], last = shape_end_[p];
    int c = off[p];
    bool all_found = true;
    for (int e = first; e < last && all_found; ++e) {
      while (c < off[p + 1] && idx[c] < shape_node_[e]) ++c;
      all_found = c < off[p + 1] && idx[c] == shape_node_[e] && !(blocked && blocked[c]);
    }
    if (!all_found) {
      must_solve_[p] = 1;
      carry_lost_[p] = 1;
      continue;
    }
    std::copy(&nd_[nd_stride * static_cast<std::size_t>(first)], &nd_[nd_stride * static_cast<std::size_t>(last)],
              &nd[nd_stride * static_cast<std::size_t>(off[p])]);
    std::copy(&shape_node_[first], &shape_node_[last], &node[off[p]]);
    end[p] = off[p] + (last - first);
  }
  // The momenta of the points that now solve, from their old entries, in ascending point order (the
  // sums of q_old_ in the order of a serial pass).
  for (int p = 0; p < n_points_; ++p)
    if (carry_lost_[p]) restore_old_momentum(p, old_offsets[p]);
  nd_.swap(nd_spare_);
  shape_node_.swap(shape_node_spare_);
  shape_end_.swap(shape_end_spare_);
  // gnorm_ follows the layout: the kept points take their norms from their moved entries again.
  std::fill(norms_current_.begin(), norms_current_.end(), 0);
}

LmeResult Simulation::refresh_point(int p, const LmeSettings& failed_lme, bool keep_norms, long& newton,
                                     long& solves) {
  LmeResult r;
  if (!keep_shape_functions(p, keep_norms, r)) {
    r = solve_point(p, failed_lme, keep_norms);
    ++solves;
  }
  newton += r.iterations;
  return r;
}

bool Simulation::begin_shape_pass() {
  const std::size_t nnz = static_cast<std::size_t>(supports_.offsets()[n_all_]);
  if (nd_.size() < nd_stride * nnz) nd_.resize(nd_stride * nnz);
  if (shape_node_.size() < nnz) shape_node_.resize(nnz);
  shape_end_.resize(n_all_);
  // The post-failure step cap reads every gradient norm twice: kept here where the gradients are
  // made, once a crack exists (valid for this step once the pass is done, gnorm_step_).
  gnorm_step_ = -1;
  const bool keep_norms = n_failed_ > 0 && erosion_.active();
  if (keep_norms && gnorm_.size() < nnz) gnorm_.resize(nnz);
  if (keep_norms) gnorm_sum_.resize(n_points_);
  return keep_norms;
}

std::vector<int> Simulation::evaluate_shape_functions(bool count_newton) {
  PhaseTimer t{timers_, phase_shape};
  const bool keep_norms = begin_shape_pass();
  long newton = 0, solves = 0;
  std::vector<int> bad;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel reduction(+ : newton, solves) if (n_all_ >= parallel_thresholds.heavy)
#endif
  {
    std::vector<int> bad_local;
    const LmeSettings failed_lme = failed_point_settings();
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(dynamic, 256) nowait
#endif
    for (int p = 0; p < n_all_; ++p) {
      // (the points that kept their entries across a rebuild of the lists push them forward)
      const LmeResult r = refresh_point(p, failed_lme, keep_norms, newton, solves);
      // Tracers (gauges on a face) may sit on the hull, where lambda is only approached: not fatal.
      if (!r.converged && p < n_points_ && !failed_[p]) bad_local.push_back(p);
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    bad.insert(bad.end(), bad_local.begin(), bad_local.end());
  }
  std::sort(bad.begin(), bad.end());
  if (count_newton) { newton_sum_ += newton; newton_count_ += n_all_; solve_sum_ += solves; }
  if (keep_norms) gnorm_step_ = step_;
  collect_debris();
  return bad;
}

void Simulation::collect_debris() {
  if (!debris_changed_.exchange(false, std::memory_order_relaxed)) return;
  debris_points_.clear();
  for (int p = 0; p < n_points_; ++p)
    if (debris_[p]) debris_points_.push_back(p);
}

Eigen::Vector3d Simulation::debris_momentum() const {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int p : debris_points_) sum += pm_[p] * vec3(&carry_[carry_stride * static_cast<std::size_t>(p) + 1]);
  return sum;
}

double Simulation::debris_mass() const {
  double sum = 0.0;
  for (int p : debris_points_) sum += pm_[p];
  return sum;
}

double Simulation::debris_kinetic_energy(double half_step) const {
  double sum = 0.0;
  for (int p : debris_points_) {
    Eigen::Vector3d v = vec3(&carry_[carry_stride * static_cast<std::size_t>(p) + 1]);
    if (has_gravity_) v += half_step * gravity_;
    sum += 0.5 * pm_[p] * v.squaredNorm();
  }
  return sum;
}

void Simulation::build_transpose() {
  // Node -> the points whose candidate lists hold it, in ascending point order (tracers left out: they
  // carry no mass and no stress). The entry of a pair among the point's shape functions, which change
  // every step, is looked up there (shape_entry).
  // A counting sort by node. With a team, each thread counts and then places the entries of its own
  // equal range of the points, the ranges in thread order, so that each node's points come out in
  // ascending order as the serial sort places them (serial, the build after each rebuild of the lists
  // was 0.1-0.3 % of the step with the other thread waiting).
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  const int N = n_nodes_;
  t_offsets_.assign(N + 1, 0);
  t_points_.resize(off[n_points_]);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n_points_ >= parallel_thresholds.heavy)
#endif
  {
    int me, team;
    team_place(me, team);
#ifdef OTM_HAVE_OPENMP
#pragma omp single
#endif
    transpose_fill_.assign(static_cast<std::size_t>(team) * N, 0);
    int* fill = transpose_fill_.data() + static_cast<std::size_t>(me) * N;
    const int first = run_begin(n_points_, me, team), last = run_begin(n_points_, me + 1, team);
    for (int e = off[first]; e < off[last]; ++e) ++fill[idx[e]];
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#pragma omp for schedule(static)
#endif
    for (int a = 0; a < N; ++a) {
      int count = 0;
      for (int t = 0; t < team; ++t) count += transpose_fill_[static_cast<std::size_t>(t) * N + a];
      t_offsets_[a + 1] = count;
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp single
#endif
    for (int a = 0; a < N; ++a) t_offsets_[a + 1] += t_offsets_[a];
    // Each thread's first slot at each node: after the node's earlier threads' entries.
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static)
#endif
    for (int a = 0; a < N; ++a) {
      int slot = t_offsets_[a];
      for (int t = 0; t < team; ++t) {
        int& f = transpose_fill_[static_cast<std::size_t>(t) * N + a];
        const int count = f;
        f = slot;
        slot += count;
      }
    }
    for (int p = first; p < last; ++p)
      for (int e = off[p]; e < off[p + 1]; ++e) t_points_[fill[idx[e]]++] = p;
  }
  transpose_built_for_ = layout_;
}

int Simulation::shape_entry(int p, int a) const {
  const int* first = &shape_node_[supports_.offsets()[p]];
  const int* last = &shape_node_[0] + shape_end_[p];
  const int* it = std::lower_bound(first, last, a);
  return it != last && *it == a ? static_cast<int>(it - &shape_node_[0]) : -1;
}

// Point blocks for the nodal sums. Each node's sums (mass, momentum, force, the crack's rows) must
// not depend on the thread count, so their order of additions is fixed by the points alone: the
// points and tracers are cut into sum_blocks() ranges of their index (a number set by the body's size
// alone, otm/parallel.hpp: one below 8,192 points, two up to 16,383, eight for the paper's half model
// of 40k), each block adds its points' terms in ascending order into sums of its own, and every node
// then adds the blocks' sums in block order. A thread owns a run of consecutive blocks
// (thread_blocks: the same ones in every pass, so a point's data stay with one core unless another
// thread takes over the run's last blocks, take_blocks), walks their points and entries in memory
// order and writes only their sums: nothing races and no point is walked twice. The points are
// ordered along a Hilbert curve (otmfrac.discretise.ordering), so the blocks, and any run of them,
// are compact pieces of the body. A block's sums hold a row only for the
// nodes its points' candidates hold (ensure_block_slots: for the paper's half model about 2,000 of
// its 8,827 nodes per block of eight, where full rows per block would have cost 2-10 % of the step on
// one thread): zeroing and adding up the blocks then costs about what two blocks of full rows did,
// and a node's sum adds only the blocks that touch it, which gives the bits of adding every block
// (x + 0 = x: a sum from +0 is never -0). (Node parts had been cut before, each thread summing the
// nodes of one part and walking every point that touches them; the points beside the cut, 8-14 % of
// the paper's half model, were walked by both: docs/performance.md "Twenty-second part". Then two
// blocks of full rows, which left a third core idle in these passes: "Twenty-third part".)
int Simulation::sum_blocks() const {
  if (n_all_ < parallel_thresholds.heavy) return 1;
  const long per_block = std::max(1, parallel_thresholds.block_points);
  int blocks = 2;
  while (blocks < max_sum_blocks && static_cast<long>(n_all_) >= 2L * blocks * per_block) blocks *= 2;
  return blocks;
}

int Simulation::block_threads() const {
#ifdef OTM_HAVE_OPENMP
  return std::max(1, std::min(sum_blocks(), omp_get_max_threads()));  // never more than the threads asked for
#else
  return 1;
#endif
}

int Simulation::block_begin(int k) const {
  const int blocks = sum_blocks();
  if (k >= blocks) return n_all_;  // the tracers (which carry nothing to the nodes) go to the last block
  return run_begin(n_points_, k, blocks);
}

void Simulation::thread_blocks(int blocks, int& first, int& last) {
  int me, team;
  team_place(me, team);
  first = run_begin(blocks, me, team);
  last = run_begin(blocks, me + 1, team);
}

void Simulation::begin_block_claims() { reset_claims(block_claim_, block_claim_size_, sum_blocks()); }

// A thread sums its own run of blocks in ascending order; done with it, it takes, from the end of
// each other thread's run, the blocks that no thread has started: when the host slows one vCPU (its
// busy time in the gather read 1.35 and 1.62 times the other's in two runs of session 30) or one
// run holds more solves, the other thread takes over its last blocks instead of waiting. A block is summed by the one thread that
// claims it, in its points' order, so which thread that is changes no bit. (Called by every thread of
// a region, after begin_block_claims before it: the region's entry orders the resets before the
// claims.)
template <class Body>
void Simulation::take_blocks(Body&& body) {
  const int blocks = block_claim_size_;
  int me, team;
  team_place(me, team);
  take_runs(block_claim_.get(), [&](int t) { return run_begin(blocks, t, team); }, body);
}

void Simulation::begin_chunk_claims() {
  reset_claims(chunk_claim_, chunk_claim_size_, (n_points_ + chunk_points - 1) / chunk_points);
}

// As take_blocks, in chunks: a thread's own run is the chunks that begin in its blocks (so a point's
// data stay with the thread that gathered them), and a thread done with it takes the others' last
// chunks, from the end back to the first one their owner has claimed. A pass over the blocks had left
// the last block's stress to one thread while the other waited (in the cracked state 0.3 % of the
// second thread's samples).
template <class Body>
void Simulation::take_chunks(Body&& body) {
  const int chunks = chunk_claim_size_, blocks = sum_blocks();
  int me, team;
  team_place(me, team);
  const auto run_first = [&](int t) {
    const int p = std::min(block_begin(run_begin(blocks, t, team)), n_points_);
    return std::min((p + chunk_points - 1) / chunk_points, chunks);
  };
  take_runs(chunk_claim_.get(), run_first,
            [&](int c) { body(c * chunk_points, std::min((c + 1) * chunk_points, n_points_)); });
}

// body(k) for every block outside the calling thread's own run, starting after it.
template <class Body>
void Simulation::for_other_runs_blocks(Body&& body) {
  const int blocks = sum_blocks();
  int first, last;
  thread_blocks(blocks, first, last);
  for (int k = last; k < blocks; ++k) body(k);
  for (int k = 0; k < first; ++k) body(k);
}

void Simulation::ensure_block_slots() {
  const int blocks = sum_blocks();
  const std::size_t N = static_cast<std::size_t>(n_nodes_);
  if (slots_layout_ == layout_ && block_slot_begin_.size() == static_cast<std::size_t>(blocks) + 1 &&
      block_slot_.size() == N * blocks)
    return;
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  block_slot_.assign(N * blocks, -1);
  block_slot_begin_.assign(blocks + 1, 0);
  // A row for every node among the block's points' candidates (what their entries hold is a subset:
  // carry_shape_functions), in node order: the node-major passes that add up the blocks then read each
  // block's rows as one ascending stream, as they read whole arrays before. (Rows in the order the
  // points first reach their nodes made those passes 3-4 times slower, about 2 % of the step.)
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) if (block_threads() > 1)
#endif
  {
    int first, last;
    thread_blocks(blocks, first, last);
    for (int k = first; k < last; ++k) {
      int* slot = &block_slot_[N * k];
      for (int p = block_begin(k), end = std::min(block_begin(k + 1), n_points_); p < end; ++p)
        for (int c = off[p]; c < off[p + 1]; ++c) slot[idx[c]] = 0;
      int rows = 0;
      for (std::size_t a = 0; a < N; ++a)
        if (slot[a] == 0) slot[a] = rows++;
      block_slot_begin_[k + 1] = rows;
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#pragma omp single
#endif
    for (int k = 0; k < blocks; ++k) block_slot_begin_[k + 1] += block_slot_begin_[k];
    for (int k = first; k < last; ++k) {
      int* slot = &block_slot_[N * k];
      for (std::size_t a = 0; a < N; ++a)
        if (slot[a] >= 0) slot[a] += block_slot_begin_[k];
    }
  }
  node_slot_offsets_.assign(N + 1, 0);
  for (std::size_t a = 0; a < N; ++a) {
    int n = 0;
    for (int k = 0; k < blocks; ++k) n += block_slot_[N * k + a] >= 0;
    node_slot_offsets_[a + 1] = node_slot_offsets_[a] + n;
  }
  node_slots_.resize(node_slot_offsets_[N]);
  for (std::size_t a = 0; a < N; ++a) {
    int j = node_slot_offsets_[a];
    for (int k = 0; k < blocks; ++k)
      if (block_slot_[N * k + a] >= 0) node_slots_[j++] = block_slot_[N * k + a];
  }
  slots_layout_ = layout_;
}

void Simulation::prepare_part_seconds() {
  const std::size_t size = 2 * static_cast<std::size_t>(block_threads());
  if (part_seconds_.size() != size) part_seconds_.assign(size, 0.0);
}

void Simulation::add_part_seconds(int row, double seconds) {
  int me, team;
  team_place(me, team);
  const std::size_t threads = part_seconds_.size() / 2;
  if (static_cast<std::size_t>(me) < threads) part_seconds_[row * threads + me] += seconds;
}

// The claimer of block k, about to sum point p of its points up to last, answers a helper's request:
// the helper sums the rows at and above a node, the claimer the rows below, of p and the points after
// it; the claimer's terms of the earlier points are in all rows before it answers (release), so every
// row still adds its points in ascending order. The node splits the candidates of a sample of those
// points in half (the candidate lists, unlike the entries of points still being solved, do not change
// during the pass). Returns the split, or no split (the largest int) where it declines (too few
// points left).
int Simulation::answer_tail(int k, int p, int last) {
  BlockTail& tail = block_tail_[k];
  if (last - p < tail_min_points) {
    tail.state.store(tail_closed, std::memory_order_release);
    return std::numeric_limits<int>::max();
  }
  constexpr int samples = 15;
  int middles[samples];
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  for (int i = 0; i < samples; ++i) {
    const int q = p + static_cast<int>((static_cast<long>(last - p) * (2 * i + 1)) / (2 * samples));
    middles[i] = off[q + 1] > off[q] ? idx[(off[q] + off[q + 1]) / 2] : 0;
  }
  std::nth_element(middles, middles + samples / 2, middles + samples);
  const int split = std::max(1, middles[samples / 2]);
  tail.from = p;
  tail.split = split;
  tail.state.store(tail_answered, std::memory_order_release);
  return split;
}

// At the end of its block: no helper can take a tail any more (a request not yet answered is declined;
// an answered or declined one stays as it is).
void Simulation::close_tail(int k) {
  int expected = tail_open;
  if (!block_tail_[k].state.compare_exchange_strong(expected, tail_closed, std::memory_order_acq_rel) &&
      expected == tail_requested)
    block_tail_[k].state.store(tail_closed, std::memory_order_release);
}

void Simulation::begin_block_tails() {
  const int blocks = sum_blocks();
  if (block_tail_size_ != blocks) {
    block_tail_.reset(new BlockTail[blocks]);
    block_tail_size_ = blocks;
  }
  for (int k = 0; k < blocks; ++k) block_tail_[k].state.store(tail_open, std::memory_order_relaxed);
}

// A thread with no block and nothing else left to claim asks each block still being summed for its
// tail, and adds the rows the claimer hands over, point by point in ascending order once each point's
// own work is done (ready).
template <class Ready, class Sum>
void Simulation::help_with_tails(Ready&& ready, Sum&& sum) {
  const int blocks = sum_blocks();
  int first_block, last_block;
  thread_blocks(blocks, first_block, last_block);
  for (int j = 0; j < blocks; ++j) {
    const int k = (last_block + j) % blocks;
    BlockTail& tail = block_tail_[k];
    int expected = tail_open;
    if (!tail.state.compare_exchange_strong(expected, tail_requested, std::memory_order_acq_rel)) continue;
    int state;
    while ((state = tail.state.load(std::memory_order_acquire)) == tail_requested) {
    }
    if (state != tail_answered) continue;
#ifdef OTM_HAVE_OPENMP
#pragma omp atomic
#endif
    ++tail_handoffs_;
    for (int p = tail.from, last = block_begin(k + 1); p < last; ++p) {
      ready(p);
      sum(k, p, tail.split);
    }
  }
}

void Simulation::update_points(double dt) {
  PhaseTimer t{timers_, phase_gather};
  gathered_layout_ = layout_;
  const int blocks = sum_blocks();
  const int* off = supports_.offsets();
  const int* end = shape_end_.data();
  const int* node = shape_node_.data();
  const double inv_dt = 1.0 / dt;
  q_old_.resize(3 * n_nodes_);
  ensure_block_slots();
  node_acc_.resize(node_acc_stride * static_cast<std::size_t>(block_slot_begin_[blocks]));
  double* acc = node_acc_.data();
  prepare_part_seconds();
  // Whether each point leaves its momentum out is set with its update, before any block reads it (a
  // serial pass over the points here was 0.5 % of the cracked step with the other thread waiting).
  const bool marks_left_out = !momentum_left_out_.empty();
  // A point's own update (position, F, volume, velocity) depends on nothing but the point, so it goes
  // by chunks of the index that any thread can claim; its momentum goes into its block's sums, in
  // point order, by the block's claimer. A claimer updates each chunk it reaches that no thread has
  // taken (or waits for the thread that has); a thread done with its blocks takes the others' chunks
  // from their ends, as the shape pass takes solves: a whole block's update had left one thread
  // waiting at the pass's end (120-360 us per step of both threads' time from the broken state,
  // region_accounting.py).
  const auto update_point = [&](int p) {
    if (marks_left_out && p < n_points_) momentum_left_out_[p] = keep_predicted_[p] && !failed_[p] && !must_solve_[p];
    if (is_debris(p)) return;  // (no node moves it: below)
    double rows[12];
    const bool mapped = maps_gradients(p);
    // A kept point's rows sum u_a (x) g_a from zero: dF = I + (sum u_a (x) g_a) Q.
    displacement_rows(nd_.data(), node, off[p], end[p], ndx_.data(), mapped ? 0.0 : 1.0, rows);
    const double ux = rows[0], uy = rows[4], uz = rows[8];
    Eigen::Matrix3d dF;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) dF(i, j) = rows[4 * i + 1 + j];
    if (mapped) dF = Eigen::Matrix3d::Identity() + dF * mat3(&gradient_map_[9 * static_cast<std::size_t>(p)]);
    px_[3 * p] += ux;
    px_[3 * p + 1] += uy;
    px_[3 * p + 2] += uz;
    if (p < n_points_) {
      double* c = &carry_[carry_stride * static_cast<std::size_t>(p)];
      c[1] = ux * inv_dt;
      c[2] = uy * inv_dt;
      c[3] = uz * inv_dt;
    }
    if (p >= n_points_ || !failed_[p]) {
      auto F = mat3(&pF_[9 * p]);
      const Eigen::Matrix3d Fn = dF * F;
      F = Fn;
      if (p < n_points_) pV_[p] *= dF.determinant();
    }
  };
  const int chunks = (n_all_ + chunk_points - 1) / chunk_points;
  reset_claims(gather_claim_, gather_claim_size_, chunks);
  const auto claim = [&](int c) {
    std::uint8_t free = claim_free;
    return gather_claim_[c].compare_exchange_strong(free, claim_solving, std::memory_order_acq_rel);
  };
  const auto update_chunk = [&](int c) {
    for (int p = c * chunk_points, last = std::min((c + 1) * chunk_points, n_all_); p < last; ++p) update_point(p);
    gather_claim_[c].store(claim_done, std::memory_order_release);
  };
  const auto wait_for_chunk = [&](int c) {
    while (gather_claim_[c].load(std::memory_order_acquire) != claim_done) {
    }
  };
  // p's momentum m_p N_ap v_p at the nodes in [node_from, node_to) into its block's rows.
  const auto add_momentum = [&](int k, int p, int node_from, int node_to) {
    if (p >= n_points_ || is_debris(p)) return;  // tracers carry no mass
    // A point that keeps its N, as most do between solves, carries no momentum here
    // (leaves_out_momentum).
    if (leaves_out_momentum(p)) return;
    int begin, stop;
    entries_at_nodes(p, node_from, node_to, begin, stop);
    scatter_momentum(nd_.data(), node, block_slot(k), begin, stop, &carry_[carry_stride * static_cast<std::size_t>(p)],
                     acc);
  };
  begin_block_claims();
  begin_block_tails();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) if (block_threads() > 1)
#endif
  {
    const Clock::time_point thread_start = Clock::now();
    take_blocks([&](int k) {
      clear_block_sums(k, false);  // (a row is one cache line: its momentum alone costs the same)
      int updated_to = block_begin(k);  // the points before it are updated
      int split = std::numeric_limits<int>::max();  // from a handover on, the rows below it only
      for (int p = block_begin(k), last = block_begin(k + 1); p < last; ++p) {
        if (block_tail_[k].state.load(std::memory_order_relaxed) == tail_requested) split = answer_tail(k, p, last);
        if (p >= updated_to) {
          const int c = p / chunk_points;
          if (claim(c))
            update_chunk(c);
          else
            wait_for_chunk(c);
          updated_to = (c + 1) * chunk_points;
        }
        add_momentum(k, p, 0, split);
      }
      close_tail(k);
    });
    // Then the chunks of the blocks still being walked, from their ends.
    for_other_runs_blocks([&](int k) {
      for (int c = (block_begin(k + 1) - 1) / chunk_points, first = block_begin(k) / chunk_points; c >= first; --c) {
        if (!claim(c)) break;  // its block's thread has come this far
        update_chunk(c);
      }
    });
    // Then the momentum of the blocks still being walked (the helper waits for each point's chunk: in a
    // block of this thread's own run that another thread took, its walker updates them).
    help_with_tails([&](int p) { wait_for_chunk(p / chunk_points); },
                    [&](int k, int p, int split) { add_momentum(k, p, split, std::numeric_limits<int>::max()); });
    add_part_seconds(0, std::chrono::duration<double>(Clock::now() - thread_start).count());
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#pragma omp for schedule(static)
#endif
    for (int a = 0; a < n_nodes_; ++a) {
      int n;
      const int* rows = node_rows(a, n);
      for (int d = 0; d < 3; ++d)
        q_old_[3 * a + d] = (fixed_[a] & (1u << d)) ? 0.0 : over_blocks(acc, node_acc_stride, rows, n, d);
    }
  }
  // Debris moves as the nodes do, with gravity its only force: the kick over dtbar, the drift over dt.
  // Its F and volume stay (it has failed: no stress).
  const double dtbar = 0.5 * (dt_prev_ + dt);
  for (int p : debris_points_) {
    double* v = &carry_[carry_stride * static_cast<std::size_t>(p) + 1];
    for (int d = 0; d < 3; ++d) {
      if (has_gravity_) v[d] += dtbar * gravity_[d];
      px_[3 * p + d] += dt * v[d];
    }
  }
}

// lambda moves smoothly with the configuration, so the previous solution is off by its change over a
// step, which the Newton solve must then remove: with the tolerance of 1e-12 (on |r| / h) that took a
// second iteration at 17 % of the moving beam's points and 74 % of the broken beam's, whose halves
// turn. Extrapolated linearly, lambda starts off by the change of that change instead (second order
// in dt), and one iteration is enough for nearly all of them. Only the starting point moves: the
// converged lambda satisfies the same equations to the same tolerance. Failed points are left alone
// (beside the crack their multipliers run off, evaluate_shape_functions), and a point whose support a
// crack cut restarts its history from the re-solved lambda (advance).
void Simulation::predict_multipliers(double dt) {
  const double ratio = lambda_prev_dt_ > 0.0 ? dt / lambda_prev_dt_ : 0.0;
  const int P = n_all_;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (P >= parallel_thresholds.cheap)
#endif
  for (int p = 0; p < P; ++p) {
    for (int d = 0; d < 3; ++d) {
      const int i = 3 * p + d;
      const double now = lambda_[i];
      if (!failed_[p]) lambda_[i] = now + ratio * (now - lambda_prev_[i]);
      lambda_prev_[i] = now;
    }
  }
  lambda_prev_dt_ = dt;
}

// Mass, the momentum the points carry (into q_new_) and the internal + gravity force in one pass:
// m_a = sum_p m_p N_ap, q_a = sum_p m_p N_ap v_p, f_a = -sum_p V_p sigma_p grad N_ap (+ m_a g).
// (The step itself makes these in the pass of its shape functions, shape_functions_and_nodal_sums;
// this is for the other callers and for a step whose candidate lists were just rebuilt.)
void Simulation::assemble_nodal() {
  PhaseTimer t{timers_, phase_scatter};
  // Once a crack runs, add_crack_mass needs each node's plain Gershgorin row sum_p |grad N_ap| gsum_p
  // with gsum_p = V_p M_p sum_b |grad N_bp| (0 for a failed point): summed here too, from the norms
  // the shape functions cached, in the order gershgorin_point_sum and gershgorin_row_sums use (the
  // same bits), instead of two more passes; when the norms are not cached they come from the entries.
  const bool crack_rows = crack_mass_active();
  const bool cached = gnorm_step_ == step_;
  fill_carry();
  begin_node_sums(crack_rows);
  begin_block_claims();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) if (block_threads() > 1)
#endif
  {
    take_blocks([&](int k) {
      clear_block_sums(k, crack_rows);
      for (int p = block_begin(k), last = block_begin(k + 1); p < last; ++p)
        sum_point_into_block(k, p, cached, crack_rows, !leaves_out_momentum(p));
    });
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#endif
    finish_node_sums(crack_rows);
  }
}

void Simulation::fill_carry() {
  // Volume and stress beside mass and velocity, so that a point's data for the sums are two cache
  // lines.
  const bool crack_rows = crack_mass_active();
  const bool cached = gnorm_step_ == step_;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n_points_ >= parallel_thresholds.heavy)
#endif
  for (int p = 0; p < n_points_; ++p) {
    double* c = &carry_[carry_stride * static_cast<std::size_t>(p)];
    carry_volume_and_stress(p, c);
    c[14] = !crack_rows ? 0.0 : !cached ? gershgorin_point_sum(p, false) : crack_point_sum(p);
  }
}

double Simulation::crack_point_sum(int p) const {
  return failed_[p] ? 0.0 : gnorm_sum_[p] * pV_[p] * p_wave_modulus(p) * gradient_bound2(p);
}

void Simulation::begin_node_sums(bool crack_rows, bool lagged_rows) {
  ensure_block_slots();
  const std::size_t rows = static_cast<std::size_t>(block_slot_begin_.back());
  q_new_.resize(3 * n_nodes_);
  if (crack_rows) crack_row_.resize(n_nodes_);
  if (crack_rows) by_crack_.resize(n_nodes_);
  if (crack_rows) by_crack_acc_.resize(rows);
  if (lagged_rows) lagged_row_.resize(n_nodes_);
  if (lagged_rows) lagged_acc_.resize(rows);
  node_acc_.resize(node_acc_stride * rows);
}

void Simulation::clear_block_sums(int k, bool crack_rows, bool lagged_rows) {
  const std::size_t first = static_cast<std::size_t>(block_slot_begin_[k]);
  const std::size_t last = static_cast<std::size_t>(block_slot_begin_[k + 1]);
  std::fill(node_acc_.data() + node_acc_stride * first, node_acc_.data() + node_acc_stride * last, 0.0);
  if (crack_rows) std::fill(by_crack_acc_.data() + first, by_crack_acc_.data() + last, std::uint8_t{0});
  if (lagged_rows) std::fill(lagged_acc_.data() + first, lagged_acc_.data() + last, 0.0);
}

void Simulation::entries_at_nodes(int p, int node_from, int node_to, int& begin, int& end) const {
  // A point's entries ascend in node order: the range's entries are one stretch of them.
  const int* node = shape_node_.data();
  begin = supports_.offsets()[p];
  end = shape_end_[p];
  if (node_from > 0) begin = static_cast<int>(std::lower_bound(node + begin, node + end, node_from) - node);
  if (node_to < std::numeric_limits<int>::max())
    end = static_cast<int>(std::lower_bound(node + begin, node + end, node_to) - node);
}

void Simulation::sum_point_into_block(int k, int p, bool cached, bool crack_rows, bool momentum, bool lagged_rows,
                                      int node_from, int node_to) {
  if (p >= n_points_) return;  // tracers carry no mass and no stress
  const int* node = shape_node_.data();
  int begin, end;
  entries_at_nodes(p, node_from, node_to, begin, end);
  scatter_point(nd_.data(), node, block_slot(k), begin, end, &carry_[carry_stride * static_cast<std::size_t>(p)],
                cached ? gnorm_.data() : nullptr, crack_rows, momentum, node_acc_.data(),
                lagged_rows && cached ? lagged_acc_.data() : nullptr, crack_rows ? by_crack_acc_.data() : nullptr);
}

void Simulation::restore_old_momentum(int p, int first_entry) {
  if (!leaves_out_momentum(p)) return;
  momentum_left_out_[p] = 0;
  const double* c = &carry_[carry_stride * static_cast<std::size_t>(p)];
  for (int e = first_entry; e < shape_end_[p]; ++e) {
    const int a = shape_node_[e];
    const double w = c[0] * nd_[nd_stride * static_cast<std::size_t>(e)];
    for (int d = 0; d < 3; ++d)
      if (!(fixed_[a] & (1u << d))) q_old_[3 * a + d] += w * c[1 + d];
  }
}

void Simulation::left_out_momentum(int a, double out[3]) {
  out[0] = out[1] = out[2] = 0.0;
  ensure_transpose();
  for (int j = t_offsets_[a]; j < t_offsets_[a + 1]; ++j) {
    const int p = t_points_[j];
    if (!leaves_out_momentum(p)) continue;
    const int e = shape_entry(p, a);
    if (e < 0) continue;
    const double* c = &carry_[carry_stride * static_cast<std::size_t>(p)];
    const double w = c[0] * shape_value(e);
    for (int d = 0; d < 3; ++d)
      if (!(fixed_[a] & (1u << d))) out[d] += w * c[1 + d];  // (as q_old_ and q_new_: 0 where held)
  }
}

void Simulation::finish_node_sums(bool crack_rows, bool lagged_rows) {
  const Eigen::Vector3d g = gravity_;
  const double* acc = node_acc_.data();
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static)
#endif
  for (int a = 0; a < n_nodes_; ++a) {
    double sum[node_acc_stride];
    int n;
    const int* rows = node_rows(a, n);
    for (int i = 0; i < node_acc_stride; ++i) sum[i] = over_blocks(acc, node_acc_stride, rows, n, i);
    nm_[a] = sum[0];
    for (int d = 0; d < 3; ++d) {
      q_new_[3 * a + d] = (fixed_[a] & (1u << d)) ? 0.0 : sum[1 + d];
      nf_[3 * a + d] = has_gravity_ ? sum[4 + d] + sum[0] * g[d] : sum[4 + d];
    }
    if (crack_rows) {
      crack_row_[a] = sum[7];
      std::uint8_t marked = 0;
      for (int j = 0; j < n; ++j) marked |= by_crack_acc_[rows[j]];
      by_crack_[a] = marked;
    }
    if (lagged_rows) lagged_row_[a] = over_blocks(lagged_acc_.data(), 1, rows, n, 0);
  }
}

// The shape-function pass that also sums what assemble_nodal sums. Each block's thread walks its
// points in ascending order, solves each (or keeps its shape functions) and adds its terms at once,
// while its entries are still in cache; so every node adds the same terms in the same order as the
// separate passes (the same bits, tests/test_skin.py) and no entry is read a second time from memory
// (docs/performance.md "Tenth part"). A point that the crack isolates (its solve fails or its
// gradients blow up beside the crack) is known as soon as it is solved, before its block adds it: its
// force and crack row are left out as for any failed point, and it fails after the pass.
bool Simulation::shape_functions_and_nodal_sums(Instability& error) {
  if (gathered_layout_ != layout_) {
    // The candidate lists were rebuilt this step (after the gather).
    compute_shape_functions(true, error);
    if (error.happened) return false;
    assemble_nodal();
    return true;
  }
  PhaseTimer t{timers_, phase_shape};
  prepare_part_seconds();
  const bool keep_norms = begin_shape_pass();
  const bool crack_rows = crack_mass_active();  // implies keep_norms
  const bool lagged_rows = crack_rows && keep_norms && lagged_rows_wanted();
  // The carry rows' volume and stress come with each solve (settle), the crack rows too.
  begin_node_sums(crack_rows, lagged_rows);
  const LmeSettings failed_lme = failed_point_settings();
  if (solve_claim_size_ != n_all_) {
    solve_claim_.reset(new std::atomic<std::uint8_t>[n_all_]);
    solve_claim_size_ = n_all_;
  }
  long newton = 0, solves = 0;
  std::vector<int> bad, isolated;
  // After p's solve: whether the crack isolated it (solve_verdict), and its crack row.
  auto settle = [&](int p, const LmeResult& r, std::vector<int>& bad_local, std::vector<int>& isolated_local) {
    if (p >= n_points_) return;
    double* c = &carry_[carry_stride * static_cast<std::size_t>(p)];
    const SolveVerdict verdict = solve_verdict(p, r.converged);
    const bool cut_off = verdict == SolveVerdict::isolated;
    if (cut_off) isolated_local.push_back(p);
    if (verdict == SolveVerdict::unstable) bad_local.push_back(p);
    if (cut_off) {
      std::fill(c + 4, c + 14, 0.0);  // no volume, no stress: as once it has failed
    } else {
      carry_volume_and_stress(p, c);  // once the point has chosen to keep or solve (its gradient map)
    }
    c[14] = crack_rows && !cut_off ? crack_point_sum(p) : 0.0;
    c[15] = lagged_rows && !cut_off ? lagged_point_sum(p) : 0.0;
  };
  begin_block_claims();
  begin_block_tails();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) reduction(+ : newton, solves) if (block_threads() > 1)
#endif
  {
    const Clock::time_point thread_start = Clock::now();
    std::vector<int> bad_local, isolated_local;
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static)
#endif
    for (int p = 0; p < n_all_; ++p) solve_claim_[p].store(claim_free, std::memory_order_relaxed);
    // (The loop's barrier: every claim is free before any is taken.)
    // A block's points cost what their Newton solves cost, which the blocks' sizes do not balance (the
    // broken beam's failed points solve in a few iterations, and they lie on one side): a thread done
    // with its blocks solves the other blocks' points from their ends, and each point goes to whichever
    // thread claims it first. A solve gives the same bits on either thread and the sums keep their
    // order, so the claims change only who waits.
    auto claim = [&](int p) {
      std::uint8_t free = claim_free;
      return solve_claim_[p].compare_exchange_strong(free, claim_solving, std::memory_order_acq_rel);
    };
    auto solve_claimed = [&](int p) {
      const LmeResult r = refresh_point(p, failed_lme, keep_norms, newton, solves);
      settle(p, r, bad_local, isolated_local);
      solve_claim_[p].store(claim_done, std::memory_order_release);
    };
    take_blocks([&](int k) {
      clear_block_sums(k, crack_rows, lagged_rows);
      int split = std::numeric_limits<int>::max();  // from a handover on, the rows below it only
      for (int p = block_begin(k), last = block_begin(k + 1); p < last; ++p) {
        if (block_tail_[k].state.load(std::memory_order_relaxed) == tail_requested) split = answer_tail(k, p, last);
        if (claim(p))
          solve_claimed(p);
        else
          while (solve_claim_[p].load(std::memory_order_acquire) != claim_done) {
          }
        sum_point_into_block(k, p, keep_norms, crack_rows, !leaves_out_momentum(p), lagged_rows, 0, split);
      }
      close_tail(k);
    });
    // Then the solves of the blocks still being summed, from their ends (this thread's own blocks, and
    // any it took, are all claimed).
    for_other_runs_blocks([&](int k) {
      for (int p = block_begin(k + 1) - 1, first = block_begin(k); p >= first; --p) {
        if (!claim(p)) break;  // its thread has come this far
        solve_claimed(p);
      }
    });
    // Then the sums of the blocks still being walked (the helper waits for each point's solve: in a
    // block of this thread's own run that another thread took, its walker makes them).
    help_with_tails(
        [&](int p) {
          while (solve_claim_[p].load(std::memory_order_acquire) != claim_done) {
          }
        },
        [&](int k, int p, int split) {
          sum_point_into_block(k, p, keep_norms, crack_rows, !leaves_out_momentum(p), lagged_rows, split);
        });
    add_part_seconds(1, std::chrono::duration<double>(Clock::now() - thread_start).count());
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    {
      bad.insert(bad.end(), bad_local.begin(), bad_local.end());
      isolated.insert(isolated.end(), isolated_local.begin(), isolated_local.end());
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#endif
    finish_node_sums(crack_rows, lagged_rows);
  }
  newton_sum_ += newton;
  newton_count_ += n_all_;
  solve_sum_ += solves;
  if (keep_norms) gnorm_step_ = step_;
  if (lagged_rows) lagged_row_step_ = step_;
  collect_debris();
  if (!bad.empty()) {
    error = shape_function_error(*std::min_element(bad.begin(), bad.end()));
    return false;
  }
  std::sort(isolated.begin(), isolated.end());
  // Isolated points fail without cutting more supports themselves (compute_shape_functions).
  fail(isolated, false);
  n_isolated_ += static_cast<long>(isolated.size());
  return true;
}

double Simulation::wave_speed(int p) const {
  const double rho = pm_[p] / pV_[p];
  return std::sqrt(p_wave_modulus(p) / rho);
}

bool Simulation::full_stress_state(int p, StressState& s) const {
  return hencky_stress(mat3(&pF_[9 * p]), materials_[pmat_[p]], s);
}

void Simulation::make_stretch_exact(int p) {
  if (stretch_known_[p]) return;
  StressState s;
  if (full_stress_state(p, s)) stretch_[p] = stretch_upper_[p] = s.min_stretch;
  stretch_known_[p] = 1;
}

bool Simulation::update_stress(Instability& error) {
  PhaseTimer t{timers_, phase_stress};
  int bad = -1;
  // A point's eigenvalues are needed where its tensile energy is read and may be positive, or where
  // its stretch could set the spacing step: where its lower bound gives a step below the last one
  // (spacing_step makes exact any other bounded stretch that turns out to matter, as the step grows).
  const double spacing_reach = last_spacing_step_;
  const bool where_read = settings_.principal_strains_where_read;
  const bool bounded_stretch = where_read && std::isfinite(spacing_reach);
  // Over the point blocks, each thread its own run first (take_chunks), as the gather that wrote F and
  // the shape pass that reads sigma: a point's data stay in one core's cache (chunks handed out in
  // any order moved them to the other vCPU: the step 0.968 of that in the cracked state, 0.997-0.998
  // moving and broken, alternated in one process). The failed points, which cost nothing, lie
  // together: the stealing of chunks evens out the runs.
  const auto stress_of = [&](int p) {
    if (failed_[p]) return true;
    StressState s;
    const Eigen::Matrix3d F = mat3(&pF_[9 * p]);
    PrincipalNeeds needs;
    needs.tensile = !where_read || tensile_wanted_[p] != 0;
    if (bounded_stretch) needs.stretch_below = spacing_reach * wave_speed(p) / ph_[p];
    if (!hencky_stress(F, materials_[pmat_[p]], s, needs)) return false;
    mat3(&sigma_[9 * p]) = s.cauchy;
    w_[p] = s.energy;
    wt_[p] = s.tensile_energy;
    stretch_[p] = s.min_stretch;
    stretch_upper_[p] = s.stretch_upper;
    stretch_known_[p] = s.principal_known;
    return true;
  };
  const auto note_bad = [&](int p) {
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    if (bad < 0 || p < bad) bad = p;
  };
#ifdef OTM_HAVE_OPENMP
  const bool every_thread_owns_blocks = block_threads() >= omp_get_max_threads();
#else
  const bool every_thread_owns_blocks = true;
#endif
  if (every_thread_owns_blocks) {
    begin_chunk_claims();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) if (block_threads() > 1)
#endif
    take_chunks([&](int first, int last) {
      for (int p = first; p < last; ++p)
        if (!stress_of(p)) note_bad(p);
    });
  } else {
    // More threads than blocks (a small body on many cores): every thread, in chunks.
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 512) if (n_points_ >= parallel_thresholds.heavy)
#endif
    for (int p = 0; p < n_points_; ++p)
      if (!stress_of(p)) note_bad(p);
  }
  if (bad >= 0) {
    error = {true, step_, time_, "det F <= 0 (material point inverted)", bad, vec3(&px_[3 * bad])};
    return false;
  }
  return true;
}

void Simulation::fail(const std::vector<int>& pts, bool cut_supports) {
  std::vector<double> centres, radii;
  for (int p : pts) {
    if (failed_[p]) continue;
    make_stretch_exact(p);  // its last stretch (nothing reads a failed point's; a checkpoint holds it)
    failed_[p] = cut_supports ? failed_cutting : failed_isolated;
    ++n_failed_;
    // The energy it stored is released: that is what the balance sees as dissipated by fracture.
    fracture_energy_ += pV0_[p] * w_[p];
    w_[p] = wt_[p] = 0.0;
    for (int i = 0; i < 9; ++i) sigma_[9 * p + i] = 0.0;
    if (!cut_supports) continue;
    for (int d = 0; d < 3; ++d) centres.push_back(pX0_[3 * p + d]);
    radii.push_back(crack_blocker_radius(p));
  }
  // The blocked pairs are masked, not removed: the layout (and the transpose built on it) stays.
  if (!radii.empty()) supports_.add_sphere_blockers(centres.data(), radii.data(), static_cast<int>(radii.size()));
}

bool Simulation::erode() {
  if (!erosion_.active()) return false;
  PhaseTimer t{timers_, phase_erosion};
  newly_failed_.clear();
  // A point within contact_exempt_spacings nodal spacings of a rigid body lies in its contact zone.
  // There the few contact nodes of a coarse discretisation concentrate the load: at h = 10 mm, within
  // 40 us of impact, the points under the tup carry max principal stresses of 14-50 MPa beside
  // -20 to -120 MPa (the surface between a pushed node and its lagging neighbours is stretched), which
  // eigen-erosion's tensile energy would spall although a continuum under a line load is in
  // compression there. That zone is not resolved, so it does not erode (docs/fracture.md); it moves
  // with the bodies and scales with h, so that at the paper's 2 mm it is a 2 mm layer.
  // Asked only of the points that eigen-erosion cannot clear by its bound (a few thousand of the
  // paper run's 30k candidates per step): testing every candidate against every body had taken a third
  // of the erosion phase.
  std::vector<RigidBody> bodies;
  for (std::size_t r = 0; r < rigid_.size(); ++r) bodies.push_back(rigid_now(r));
  // Between deformable bodies the contact surface is a mesh face, not a shape: points supported by a
  // node in contact with another body are its contact zone (by the last step's shape functions and
  // contact pass: erosion comes before this step's).
  exempt_.clear();
  if (!in_contact_.empty()) {
    ensure_transpose();
    exempt_.assign(n_all_, 0);
    for (int a = 0; a < n_nodes_; ++a) {
      if (!in_contact_[a]) continue;
      for (int j = t_offsets_[a]; j < t_offsets_[a + 1]; ++j) {
        const int p = t_points_[j];
        const int e = shape_entry(p, a);
        if (e >= 0 && shape_value(e) > body_contact_exempt_weight) exempt_[p] = 1;
      }
    }
  }
  const auto in_contact_zone = [&](int p) {
    if (!exempt_.empty() && exempt_[p]) return true;
    for (const RigidBody& body : bodies)
      if (body.clearance(vec3(&px_[3 * p])) < contact_exempt_spacings * ph_[p]) return true;
    return false;
  };
  erosion_.evaluate(px_.data(), pm_.data(), wt_.data(), failed_.data(), in_contact_zone, newly_failed_);
  if (newly_failed_.empty()) return false;
  for (int p : newly_failed_) restore_old_momentum(p, supports_.offsets()[p]);  // (a failed point solves)
  fail(newly_failed_);
  // Only the points next to the new cut lost pairs, and of those only the ones that lost a node of
  // their support (inside its radius; the lists also hold the skin) see their shape functions jump:
  // the predictor must not extrapolate that jump (advance). A point that lost only skin pairs is
  // solved as any other.
  // In the order of the pruned points, by list_ascending over their positions (a serial scan was 0.2 %
  // of the cracked step with the other thread waiting: a step's cut prunes a few thousand points).
  const int* off = supports_.offsets();
  const int* idx = supports_.indices();
  const std::uint8_t* blocked = supports_.blocked();
  const std::vector<int>& pruned = supports_.pruned_points();
  const int n_pruned = blocked ? static_cast<int>(pruned.size()) : 0;  // (no mask: no support changed)
  list_ascending(n_pruned, n_pruned >= parallel_thresholds.heavy / 8, index_shares_, changed_, [&](int i) {
    const int p = pruned[i];
    const int* first = &shape_node_[off[p]];
    const int* last = &shape_node_[0] + shape_end_[p];
    for (int e = off[p]; e < off[p + 1]; ++e)
      if (blocked[e] && std::binary_search(first, last, idx[e])) return true;
    return false;
  });
  for (int& p : changed_) p = pruned[p];
  if (!must_solve_.empty())
    for (int p : changed_)
      if (p < n_points_) {  // (tracers are solved at every step)
        must_solve_[p] = 1;
        restore_old_momentum(p, supports_.offsets()[p]);
      }
  return !changed_.empty();
}

void Simulation::contact_forces() {
  if (rigid_.empty() && n_bodies_ < 2) return;
  PhaseTimer t{timers_, phase_contact};
  // Penalty kappa m_c / dt0^2 (dt0 the first step): the contact spring has omega dt = sqrt(kappa)
  // dt/dt0 whatever the mesh and material, so the user tunes nothing and the step stays stable. m_c is
  // the node's mass when this contact began, at most its mass at t = 0, and it stays until the node
  // leaves every rigid body: during a contact the spring is a potential and stores only the work done
  // on it. A spring that followed the node's mass changed the energy it held at a given depth whenever the
  // mass changed, as it does once a crack runs under a body (supports cut, stripped nodes' inertia):
  // a node under the tup whose mass tripled in one failure step tripled its spring's energy, 0.27 J
  // of the 0.33 J the default run gained in that step. Taken at the contact's start (not from the
  // mass at t = 0 for the whole run), it is never stiffer than the node's mass then allows: a node
  // stripped to a few per cent of its mass that met the tup again with kappa m0 / dt0^2 oscillated at
  // omega dt > 2 and gained 1.9 J in four steps (docs/contact.md "Spring stiffness"). A node that
  // loses mass during a contact has a stiffer spring per unit mass: contact_mass_ratio_ tells the step.
  const double dt = contact_dt_;
  const double kappa = settings_.contact_penalty;
  const double zeta = settings_.contact_damping;
  contact_energy_ = 0.0;
  dashpots_.clear();
  // The force on each node in parallel, the totals summed afterwards in node order: a reduction
  // clause would sum in an order that depends on the thread count (and a free rigid body's motion
  // would then too). Small node sets run on one thread: the fork/join costs more than the loop.
  contact_force_.resize(3 * static_cast<std::size_t>(n_nodes_));
  contact_spring_.resize(n_nodes_);
  if (zeta > 0.0) contact_damp_.resize(3 * static_cast<std::size_t>(n_nodes_));
  if (!rigid_.empty()) {
    contact_mass_.resize(n_nodes_, 0.0);
    contact_touch_.assign(n_nodes_, 0);
  }
  for (std::size_t r = 0; r < rigid_.size(); ++r) {
    const RigidBody body = rigid_now(r);
    // Most nodes are far from a cylinder: six comparisons with its box spare them the distance to it
    // (the contact phase was 2 % of the paper run's step, three bodies times every node).
    double box_lo[3], box_hi[3];
    const bool boxed = body.bounding_box(box_lo, box_hi);
    // The touching nodes in node order (list_ascending): the totals below add exactly what a sum over
    // every node adds (the others' zeros change no bit) without a serial pass over all nodes.
    list_ascending(n_nodes_, n_nodes_ >= parallel_thresholds.cheap, index_shares_, contact_hits_, [&](int a) {
      if (nm_[a] <= mass_floor_) return false;
      const double* xa = &nx_[3 * a];
      if (boxed && (xa[0] < box_lo[0] || xa[0] > box_hi[0] || xa[1] < box_lo[1] || xa[1] > box_hi[1] ||
                    xa[2] < box_lo[2] || xa[2] > box_hi[2]))
        return false;
      Eigen::Vector3d n;
      const double depth = body.penetration(vec3(xa), n);
      if (depth <= 0.0) return false;
      if (!(contact_mass_[a] > 0.0)) contact_mass_[a] = std::min(m0_[a], nm_[a]);  // a contact begins
      contact_touch_[a] = 1;
      const double k = kappa * contact_mass_[a] / (dt * dt);
      double normal_force = k * depth;
      if (zeta > 0.0) {
        // The node's velocity over the last drift, relative to the body's surface along the normal.
        const double vn = (vec3(&nv_[3 * a]) - body.velocity).dot(n);
        const double fd = damping_force(zeta, k, nm_[a], vn, normal_force);
        normal_force += fd;
        for (int d = 0; d < 3; ++d) contact_damp_[3 * a + d] = fd * n[d];
      }
      const Eigen::Vector3d f = normal_force * n;
      for (int d = 0; d < 3; ++d) {
        nf_[3 * a + d] += f[d];
        contact_force_[3 * a + d] = f[d];
      }
      contact_spring_[a] = 0.5 * k * depth * depth;
      return true;
    });
    double fx = 0.0, fy = 0.0, fz = 0.0, energy = 0.0;
    for (int a : contact_hits_) {
      fx += contact_force_[3 * a];
      fy += contact_force_[3 * a + 1];
      fz += contact_force_[3 * a + 2];
      energy += contact_spring_[a];
      if (zeta > 0.0 && contact_spring_[a] > 0.0)
        dashpots_.push_back({a, static_cast<int>(r), {-1, -1, -1}, {0, 0, 0}, vec3(&contact_damp_[3 * a])});
    }
    // Exactly what the nodes received, reversed: the rigid body feels the opposite.
    rigid_force_[r] = -Eigen::Vector3d(fx, fy, fz);
    // The mirror image pushes the other way along the normal of the symmetry plane.
    if (mirror_axis_ >= 0) rigid_force_[r][mirror_axis_] = 0.0;
    contact_energy_ += energy;
  }
  if (!rigid_.empty()) {
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n_nodes_ >= parallel_thresholds.cheap)
#endif
    for (int a = 0; a < n_nodes_; ++a)
      if (!contact_touch_[a]) contact_mass_[a] = 0.0;  // off every rigid body: the contact has ended
    contact_mass_ratio_ = contact_mass_ratio(nm_);
  }
  if (n_bodies_ > 1) {
    in_contact_.assign(n_nodes_, 0);
    body_contact_forces();
  }
  dashpot_power_before_ = dashpot_power();
}

double Simulation::dashpot_power() const {
  // -f . v_rel summed over the dashpots, with each node's velocity as its momentum over its mass
  // (right after a kick, the velocity of the coming drift) and the rigid bodies' current velocities.
  double power = 0.0;
  auto velocity = [&](int a) -> Eigen::Vector3d {
    return nm_[a] > mass_floor_ ? Eigen::Vector3d(vec3(&nl_[3 * a]) / nm_[a]) : Eigen::Vector3d::Zero();
  };
  for (const Dashpot& d : dashpots_) {
    Eigen::Vector3d v = velocity(d.node);
    if (d.rigid >= 0)
      v -= rigid_[d.rigid].velocity;
    else
      for (int j = 0; j < 3; ++j) v -= d.w[j] * velocity(d.tri[j]);
    power -= d.force.dot(v);
  }
  return power;
}

double Simulation::gershgorin_omega2(bool mass_scaled, double* rows) {
  // Gershgorin's bound on the eigenvalues of the lumped-mass system, by nodal 3x3 blocks whose norm
  // is at most sum_p V_p M_p |grad N_ap| |grad N_bp| (M_p the P-wave modulus: the linearised
  // material's K_ab = V (lambda g_a g_b^T + mu g_b g_a^T + mu g_a.g_b I) has norm <= M |g_a||g_b|).
  //   plain (M^-1 K):            omega^2 <= max_a sum_p V_p M_p |grad N_ap| sum_b |grad N_bp| / m_a
  //   mass_scaled (M^-1/2 K M^-1/2, same eigenvalues):
  //                              omega^2 <= max_a sum_p V_p M_p |grad N_ap| / sqrt(m_a) sum_b |grad N_bp| / sqrt(m_b)
  // The plain row charges a node's coupling to its neighbours to its own mass: a node that a crack
  // has left with 1 % of its mass beside intact neighbours gets a row 100x its diagonal, while its
  // coupling to heavy neighbours only weighs 1 / sqrt(m_a m_b) in the symmetric form. Nodes that do
  // not move (no mass, or held in all three directions) have no row or column in the scaled form.
  // rows (n_nodes, may be null): each node's row (0 where the node is skipped), for diagnostics.
  if (mass_scaled) update_inv_root_mass();
  gershgorin_row_sums(mass_scaled);
  double omega2 = 0.0;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : omega2) if (n_nodes_ >= parallel_thresholds.cheap)
#endif
  for (int a = 0; a < n_nodes_; ++a) {
    const double row = gershgorin_row_from_sum(a, row_acc_[a], mass_scaled);
    omega2 = std::max(omega2, row);
    if (rows) rows[a] = row;
  }
  return omega2;
}

void Simulation::update_inv_root_mass() {
  // Each node's 1 / sqrt(m) once: the entries multiply by it instead of dividing by sqrt(m).
  inv_root_mass_.resize(n_nodes_);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n_nodes_ >= parallel_thresholds.cheap)
#endif
  for (int a = 0; a < n_nodes_; ++a) inv_root_mass_[a] = node_moves(a) ? 1.0 / std::sqrt(nm_[a]) : 0.0;
}

double Simulation::lagged_point_sum(int p) const {
  if (failed_[p]) return 0.0;
  // Four partial sums: a bound needs no particular order (lagged_bound_margin covers any rounding),
  // and one chain of dependent additions would cost its latency at every entry of every point.
  const int begin = supports_.offsets()[p], end = shape_end_[p];
  const double* gn = gnorm_.data();
  const double* w = lagged_inv_root_mass_.data();
  const int* node = shape_node_.data();
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  int e = begin;
  for (; e + 4 <= end; e += 4)
    for (int j = 0; j < 4; ++j) s[j] += gn[e + j] * w[node[e + j]];
  for (; e < end; ++e) s[0] += gn[e] * w[node[e]];
  return ((s[0] + s[1]) + (s[2] + s[3])) * pV_[p] * p_wave_modulus(p) * gradient_bound2(p);
}

double Simulation::lagged_omega2_bound() {
  // Node a's mass-scaled row is w_a sum_p |grad N_ap| P_p, P_p = V_p M_p gb2_p sum_b |grad N_bp| w_b
  // (w = 1 / sqrt(m) now, 0 where a node does not move); the shape pass summed the same with w of the
  // step before, Q_p and lagged_row_[a] = sum_p |grad N_ap| Q_p. At a node whose w grew by at most r,
  // each point whose nodes are all such has P_p <= r Q_p. The few points at a node whose mass fell by
  // more (a crack face, a node at the mass floor) take their excess P_p - r Q_p, summed exactly, so
  //   row_a <= w_a (r lagged_row_[a] + sum_p |grad N_ap| max(0, P_p - r Q_p)),
  // and the largest of that bounds the exact bound from above.
  const double r = lagged_mass_ratio_allowance;
  list_ascending(n_nodes_, n_nodes_ >= parallel_thresholds.cheap, index_shares_, lagged_fast_nodes_, [&](int a) {
    const double w = inv_root_mass_[a];
    return w != 0.0 && !(w <= r * lagged_inv_root_mass_[a]);
  });
  lagged_excess_.assign(n_nodes_, 0.0);
  if (!lagged_fast_nodes_.empty()) {
    // The points at those nodes, ascending (a fixed order of the sums) from their flags: the broken
    // paper beam has ~120 such nodes and ~2,200 points per step, whose sort and exact sums had been
    // 1-2 % of the step on one thread while the other waited.
    ensure_transpose();
    lagged_point_flag_.resize(n_points_, 0);
    for (int a : lagged_fast_nodes_)
      for (int j = t_offsets_[a]; j < t_offsets_[a + 1]; ++j) lagged_point_flag_[t_points_[j]] = 1;
    list_ascending(n_points_, n_points_ >= parallel_thresholds.cheap, index_shares_, lagged_points_, [&](int p) {
      if (!lagged_point_flag_[p]) return false;
      lagged_point_flag_[p] = 0;
      return !failed_[p];
    });
    const int n_lagged = static_cast<int>(lagged_points_.size());
    lagged_point_excess_.resize(n_lagged);
    // In chunks to whichever thread is free: the listed points lie where the crack runs, in the blocks
    // of one thread or the other, and a static split of the list had left one thread waiting 31-49 us
    // per step from the broken state (three runs) against 5 us so (two; region_accounting.py).
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 64) if (n_lagged >= parallel_thresholds.heavy / 8)
#endif
    for (int i = 0; i < n_lagged; ++i) {
      const int p = lagged_points_[i];
      lagged_point_excess_[i] = gershgorin_point_sum(p, true) - r * carry_[carry_stride * static_cast<std::size_t>(p) + 15];
    }
    const int* off = supports_.offsets();
    for (int i = 0; i < n_lagged; ++i) {
      const double excess = lagged_point_excess_[i];
      if (!(excess > 0.0)) continue;
      const int p = lagged_points_[i];
      for (int e = off[p]; e < shape_end_[p]; ++e) lagged_excess_[shape_node_[e]] += gnorm_[e] * excess;
    }
  }
  double row = 0.0;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : row) if (n_nodes_ >= parallel_thresholds.cheap)
#endif
  for (int a = 0; a < n_nodes_; ++a)
    if (inv_root_mass_[a] != 0.0) row = std::max(row, lagged_node_row(a));
  // The margin covers the rounding of the sums (tens of terms, each a few ulp).
  return row * (1.0 + lagged_bound_margin);
}

double Simulation::lagged_node_row(int a) const {
  return inv_root_mass_[a] * (lagged_mass_ratio_allowance * lagged_row_[a] + lagged_excess_[a]);
}

bool Simulation::few_exact_rows(double dt, double contact2, double& omega2) {
  // A node whose lagged row (plus contact2) lies below omega2_at_dt has a cap above dt by 5e-7 of it,
  // far beyond rounding, and its exact row is below its lagged row (lagged_omega2_bound): it neither
  // refuses dt nor holds the largest row where some node refuses it.
  const double omega_at_dt = crack_step_fraction * 2.0 / (dt * settings_.cfl);
  const double omega2_at_dt = omega_at_dt * omega_at_dt * (1.0 - 1e-6);
  list_ascending(n_nodes_, n_nodes_ >= parallel_thresholds.cheap, index_shares_, refusing_nodes_, [&](int a) {
    return inv_root_mass_[a] != 0.0 && lagged_node_row(a) * (1.0 + lagged_bound_margin) + contact2 >= omega2_at_dt;
  });
  if (refusing_nodes_.size() > static_cast<std::size_t>(few_exact_rows_limit)) return false;
  ensure_transpose();
  const bool cached = gnorm_step_ == step_;
  double largest = 0.0;
  for (int a : refusing_nodes_) {
    // gershgorin_row_sums' row of node a with its additions in its order: each block's points in
    // ascending order from zero (the transpose lists a's points ascending), then the blocks' sums in
    // block order (over_blocks; a block with none of them adds an exact zero). (An OTM_NATIVE build
    // may fuse the multiply-adds of one loop and not the other's; the bound then holds to rounding.
    // The bitwise test runs the default x86-64 build, which has no fused multiply-add.)
    double row_sum = 0.0, block_sum = 0.0;
    int k = 0;
    for (int j = t_offsets_[a]; j < t_offsets_[a + 1]; ++j) {
      const int p = t_points_[j];
      if (p >= block_begin(k + 1)) {
        row_sum += block_sum;
        block_sum = 0.0;
        while (p >= block_begin(k + 1)) ++k;
      }
      const int e = shape_entry(p, a);
      if (e < 0) continue;
      const double point_sum = gershgorin_point_sum(p, true);
      if (point_sum == 0.0) continue;
      block_sum += gradient_norm(e, cached) * point_sum;
    }
    row_sum += block_sum;
    largest = std::max(largest, gershgorin_row_from_sum(a, row_sum, true));
  }
  // Where a node reaches omega2_at_dt, every other node's row is below it: largest is the maximum
  // gershgorin_omega2 takes. Where none does, the exact bound allows dt, which 0 says.
  omega2 = largest + contact2 >= omega2_at_dt ? largest + contact2 : 0.0;
  return true;
}

void Simulation::gershgorin_row_sums(bool mass_scaled) {
  // Point-major over the point blocks (as assemble_nodal, whose crack rows are these sums with the
  // plain point sums: the same order of additions, the same bits).
  const int blocks = sum_blocks();
  const int* off = supports_.offsets();
  const int* end = shape_end_.data();
  const int* node = shape_node_.data();
  const bool cached = gnorm_step_ == step_;
  row_acc_.resize(n_nodes_);
  ensure_block_slots();
  node_acc_.resize(node_acc_stride * static_cast<std::size_t>(block_slot_begin_[blocks]));
  double* sum = node_acc_.data();
  begin_block_claims();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(block_threads()) if (block_threads() > 1)
#endif
  {
    take_blocks([&](int k) {
      const int* slot = block_slot(k);
      clear_block_sums(k, false);
      for (int p = block_begin(k), last = std::min(block_begin(k + 1), n_points_); p < last; ++p) {
        const double point_sum = gershgorin_point_sum(p, mass_scaled);
        if (point_sum == 0.0) continue;  // a failed point (or one without gradients): adds nothing
        for (int e = off[p]; e < end[p]; ++e)
          sum[node_acc_stride * static_cast<std::size_t>(slot[node[e]])] += gradient_norm(e, cached) * point_sum;
      }
    });
#ifdef OTM_HAVE_OPENMP
#pragma omp barrier
#pragma omp for schedule(static)
#endif
    for (int a = 0; a < n_nodes_; ++a) {
      int n;
      const int* rows = node_rows(a, n);
      row_acc_[a] = over_blocks(sum, node_acc_stride, rows, n, 0);
    }
  }
}

bool Simulation::node_moves(int a) const { return nm_[a] > mass_floor_ && fixed_[a] != 7; }

double Simulation::gradient_norm(int e, bool cached) const {
  // The same expression as the shape-function pass that fills gnorm_: the same bits either way.
  return cached ? gnorm_[e] : entry_gradient_norm(&nd_[nd_stride * static_cast<std::size_t>(e)]);
}

double Simulation::gershgorin_point_sum(int p, bool mass_scaled) const {
  // gsum_p = V_p M_p sum_b |grad N_bp| (mass_scaled: each term over sqrt(m_b)); 0 for failed points.
  if (failed_[p]) return 0.0;
  double sum = 0.0;
  const bool cached = gnorm_step_ == step_;
  for (int e = supports_.offsets()[p]; e < shape_end_[p]; ++e) {
    const double gn = gradient_norm(e, cached);
    sum += mass_scaled ? gn * inv_root_mass_[shape_node_[e]] : gn;  // 1 / sqrt(m) = 0: the node does not move
  }
  // A kept point's |grad N_a| <= sqrt(gradient_bound2) |g_a| for its stored g_a, here and in its row.
  return sum * pV_[p] * p_wave_modulus(p) * gradient_bound2(p);
}

double Simulation::gershgorin_row_from_sum(int a, double sum, bool mass_scaled) const {
  return node_moves(a) ? sum / (mass_scaled ? std::sqrt(nm_[a]) : nm_[a]) : 0.0;
}

void Simulation::node_support_counts(int* intact, int* failed) const {
  std::fill(intact, intact + n_nodes_, 0);
  std::fill(failed, failed + n_nodes_, 0);
  const int* off = supports_.offsets();
  for (int p = 0; p < n_points_; ++p)
    for (int e = off[p]; e < shape_end_[p]; ++e)
      if (shape_value(e) != 0.0) (failed_[p] ? failed : intact)[shape_node_[e]] += 1;
}

void Simulation::body_contact_forces() {
  // Node-to-surface penalty between bodies (docs/contact.md): a surface node a of one body that has
  // crossed a boundary triangle t of another body, by g < 0 along t's outward normal n, is pushed
  // out with f_a = -k g n, and the triangle's nodes take -w_k f_a (w the barycentric weights of the
  // closest point, summing to 1): equal and opposite, so momentum is exact. k = kappa m_r / dt0^2
  // with m_r the reduced mass of a and the triangle's mass at the contact point: the pair alone
  // oscillates at omega dt0 = sqrt(kappa), as a node on a rigid body does. Energy k g^2 / 2.
  const double kappa = settings_.contact_penalty;
  const double inv_dt2 = 1.0 / (contact_dt_ * contact_dt_);
  for (auto& f : pair_force_) f.setZero();
  const int n_tri = static_cast<int>(tri_.size() / 3);
  if (n_tri == 0) return;
  // Only surface nodes and triangles near another body's bounding box (grown by the deepest
  // penetration looked for) can touch it: the search covers the contact zone, not the bodies.
  std::vector<Eigen::Vector3d> lo(n_bodies_, Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()));
  std::vector<Eigen::Vector3d> hi(n_bodies_, Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity()));
  for (int a : surface_nodes_) {
    const auto x = vec3(&nx_[3 * a]);
    lo[nbody_[a]] = lo[nbody_[a]].cwiseMin(x);
    hi[nbody_[a]] = hi[nbody_[a]].cwiseMax(x);
  }
  const double depth = *std::max_element(body_depth_.begin(), body_depth_.end());
  auto near_other = [&](const Eigen::Vector3d& x, int own, double margin) {
    for (int b = 0; b < n_bodies_; ++b)
      if (b != own && ((x.array() >= lo[b].array() - margin) && (x.array() <= hi[b].array() + margin)).all()) return true;
    return false;
  };
  contact_candidates_.clear();
  for (int a : surface_nodes_)
    if (nm_[a] > mass_floor_ && near_other(vec3(&nx_[3 * a]), nbody_[a], depth)) contact_candidates_.push_back(a);
  if (contact_candidates_.empty()) return;
  contact_tris_.clear();
  contact_x_.clear();
  double reach = 0.0;  // centroid to farthest vertex
  for (int t = 0; t < n_tri; ++t) {
    const int* v = &tri_[3 * t];
    const Eigen::Vector3d c = (vec3(&nx_[3 * v[0]]) + vec3(&nx_[3 * v[1]]) + vec3(&nx_[3 * v[2]])) / 3.0;
    double extent = 0.0;
    for (int k = 0; k < 3; ++k) extent = std::max(extent, (vec3(&nx_[3 * v[k]]) - c).norm());
    // A triangle reaching into the zone counts, even with its centroid outside.
    if (!near_other(c, nbody_[v[0]], depth + extent)) continue;
    reach = std::max(reach, extent);
    contact_tris_.push_back(t);
    contact_x_.insert(contact_x_.end(), c.data(), c.data() + 3);
  }
  const int n = static_cast<int>(contact_tris_.size());
  if (n == 0) return;
  reach += depth;
  contact_grid_.build(contact_x_.data(), n, reach);
  double energy = 0.0;
  std::vector<int> best_tri(n_bodies_);
  std::vector<double> best_d2(n_bodies_), best_gap(n_bodies_);
  std::vector<Eigen::Vector3d> best_w(n_bodies_), best_n(n_bodies_);
  // Serial and in node order: the sums come out the same whatever the thread count.
  for (int a : contact_candidates_) {
    const int body_a = nbody_[a];
    const Eigen::Vector3d xa = vec3(&nx_[3 * a]);
    std::fill(best_tri.begin(), best_tri.end(), -1);
    std::fill(best_d2.begin(), best_d2.end(), std::numeric_limits<double>::infinity());
    // The closest triangle of each other body decides: inside that body when a lies behind it.
    contact_grid_.for_each_within(xa.data(), reach, [&](int i, double) {
      const int t = contact_tris_[i];
      const int* v = &tri_[3 * t];
      const int body_t = nbody_[v[0]];
      if (body_t == body_a) return;
      Eigen::Vector3d w;
      const Eigen::Vector3d q = closest_on_triangle(xa, vec3(&nx_[3 * v[0]]), vec3(&nx_[3 * v[1]]),
                                                    vec3(&nx_[3 * v[2]]), w);
      const double d2 = (xa - q).squaredNorm();
      if (d2 >= best_d2[body_t]) return;
      Eigen::Vector3d nrm = (vec3(&nx_[3 * v[1]]) - vec3(&nx_[3 * v[0]])).cross(vec3(&nx_[3 * v[2]]) - vec3(&nx_[3 * v[0]]));
      const double len = nrm.norm();
      if (!(len > 0.0)) return;
      nrm /= len;
      best_d2[body_t] = d2;
      best_tri[body_t] = t;
      best_gap[body_t] = (xa - q).dot(nrm);
      best_w[body_t] = w;
      best_n[body_t] = nrm;
    });
    for (int body_t = 0; body_t < n_bodies_; ++body_t) {
      const int t = best_tri[body_t];
      const double g = best_gap[body_t];
      if (t < 0 || g >= 0.0 || -g > body_depth_[body_t]) continue;
      const int* v = &tri_[3 * t];
      const Eigen::Vector3d& w = best_w[body_t];
      const double m_t = w[0] * nm_[v[0]] + w[1] * nm_[v[1]] + w[2] * nm_[v[2]];
      if (!(m_t > mass_floor_)) continue;
      // The masses as lumped now, each at most its value at t = 0: the pair's spring never stiffer than
      // its masses allow. (The contact point moves over the triangle, so m_t moves with it anyway.)
      const double m_a = std::min(nm_[a], m0_[a]);
      const double m_tc = w[0] * std::min(nm_[v[0]], m0_[v[0]]) + w[1] * std::min(nm_[v[1]], m0_[v[1]]) +
                          w[2] * std::min(nm_[v[2]], m0_[v[2]]);
      const double m_r = m_a * m_tc / (m_a + m_tc);
      const double k = kappa * m_r * inv_dt2;
      double normal_force = -k * g;
      if (settings_.contact_damping > 0.0) {
        // Relative velocity of a and the triangle's point under it (the same weights as the forces).
        Eigen::Vector3d v_rel = vec3(&nv_[3 * a]);
        for (int j = 0; j < 3; ++j) v_rel -= w[j] * vec3(&nv_[3 * v[j]]);
        const double vn = v_rel.dot(best_n[body_t]);
        const double fd = damping_force(settings_.contact_damping, k, m_r, vn, normal_force);
        normal_force += fd;
        dashpots_.push_back({a, -1, {v[0], v[1], v[2]}, {w[0], w[1], w[2]}, fd * best_n[body_t]});
      }
      const Eigen::Vector3d f = normal_force * best_n[body_t];  // on a, out of the other body
      for (int c = 0; c < 3; ++c) nf_[3 * a + c] += f[c];
      for (int j = 0; j < 3; ++j) {
        for (int c = 0; c < 3; ++c) nf_[3 * v[j] + c] -= w[j] * f[c];
        if (w[j] > 0.0) in_contact_[v[j]] = 1;
      }
      in_contact_[a] = 1;
      // On the higher-numbered body of the pair by the lower one.
      if (body_a > body_t)
        pair_force_[pair_index(body_t, body_a)] += f;
      else
        pair_force_[pair_index(body_a, body_t)] -= f;
      energy += 0.5 * k * g * g;
    }
  }
  contact_energy_ += energy;
}

std::vector<double> Simulation::take_pair_impulses() { return drain(pair_impulse_); }

double Simulation::spacing_step() {
  PhaseTimer t{timers_, phase_time_step};  // (a bound of the step, as estimate_time_step's: until session 32 in no phase)
  // min_p h_p lambda_min,p / c_p over the intact points: the nodal spacing around each point, shrunk
  // by its smallest principal stretch, over the P-wave speed at its current density. Where
  // update_stress only bounded the stretch, the bounds' steps bracket the point's (rounding is
  // monotone): the smallest of the exact steps and the upper bounds is at least the minimum, so only a
  // point whose lower bound reaches it can set the minimum, and only those are made exact. The result
  // is the minimum over the exact steps of every intact point, bit for bit.
  // The smallest lower bound's step comes with the first pass: when it exceeds the minimum reached,
  // no point's can reach it and the second pass, which would make none exact, is left out (from the
  // cracked state of the paper's half model it made none exact in 100 steps of 100, and its unequal
  // shares kept the other thread waiting 0.2 % of its samples).
  double dt = std::numeric_limits<double>::infinity(), dt_upper = dt, dt_lower = dt;
  // By chunks of the point blocks, each thread its own first (take_chunks): the failed points, which
  // cost nothing here, lie together (static halves of the cracked beam kept the other thread waiting
  // 0.2 % of its samples).
  const bool team = block_threads() > 1;
  begin_chunk_claims();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel reduction(min : dt, dt_upper, dt_lower) num_threads(block_threads()) if (team)
#endif
  take_chunks([&](int first, int last) {
    for (int p = first; p < last; ++p) {
      if (failed_[p]) continue;
      const double c = wave_speed(p);
      if (stretch_known_[p]) {
        dt = std::min(dt, ph_[p] * stretch_[p] / c);
      } else {
        dt_upper = std::min(dt_upper, ph_[p] * stretch_upper_[p] / c);
        dt_lower = std::min(dt_lower, ph_[p] * stretch_[p] / c);
      }
    }
  });
  const double reach = std::min(dt, dt_upper);
  if (!(dt_lower <= reach)) {
    last_spacing_step_ = dt;
    return dt;
  }
  begin_chunk_claims();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel reduction(min : dt) num_threads(block_threads()) if (team)
#endif
  take_chunks([&](int first, int last) {
    for (int p = first; p < last; ++p) {
      if (failed_[p] || stretch_known_[p]) continue;
      const double c = wave_speed(p);
      if (!(ph_[p] * stretch_[p] / c <= reach)) continue;
      make_stretch_exact(p);
      dt = std::min(dt, ph_[p] * stretch_[p] / c);
    }
  });
  last_spacing_step_ = dt;
  return dt;
}

double Simulation::contact_mass_ratio(const std::vector<double>& mass) const {
  // Nodes in contact have contact_mass_ > 0 and more than mass_floor_ (contact_forces).
  double ratio = 1.0;
  const int n = static_cast<int>(contact_mass_.size());
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : ratio) if (n >= parallel_thresholds.cheap)
#endif
  for (int a = 0; a < n; ++a)
    if (contact_mass_[a] > 0.0) ratio = std::max(ratio, contact_mass_[a] / mass[a]);
  return ratio;
}

double Simulation::contact_omega2() const {
  // A contact spring adds k / m_a = kappa m_c / (m_a dt_c^2) to its node's row (between bodies the
  // reduced mass is below either mass): at most kappa / dt_c^2 times the largest m_c / m in contact at
  // the last contact pass (1 wherever no crack has moved mass away from a node during its contact).
  return (!rigid_.empty() || n_bodies_ > 1)
             ? settings_.contact_penalty * contact_mass_ratio_ / (contact_dt_ * contact_dt_)
             : 0.0;
}

bool Simulation::held_by_few_intact_points(int a) {
  ensure_transpose();
  int count = 0;
  for (int j = t_offsets_[a]; j < t_offsets_[a + 1]; ++j) {
    const int p = t_points_[j];
    if (p >= n_points_ || failed_[p]) continue;
    const int e = shape_entry(p, a);
    if (e >= 0 && shape_value(e) > 0.0 && ++count > stranded_intact_points) return false;
  }
  return true;
}

void Simulation::add_crack_mass(double spacing) {
  added_mass_ = 0.0;
  if (!crack_mass_active()) return;
  PhaseTimer t{timers_, phase_time_step};
  // A node that the crack has stripped of most of its mass but that still supports an intact point
  // oscillates on its own at omega_a^2 ~ R_a / m_a, which can be tens of times the intact omega_max^2
  // (measured by power iteration, docs/stability.md "After the first failure"): it would set the step
  // of the whole body. Such a node stands for no resolved material (the mass lumped from the points is
  // what is left of a crack face), so it gets the inertia that brings its plain Gershgorin row R_a /
  // m_a down to the step the spacing allows (fraction crack_step_fraction of it, the contact springs'
  // share left free), never more than the mass it had at t = 0, and only next to failed points, with
  // less than stranded_mass_fraction of that mass left, or with less than stranded_support_fraction
  // of it and held by few intact points. The added mass has no weight (gravity acts on the points)
  // and carries momentum like the rest.
  const double dt = settings_.cfl * spacing;
  if (!std::isfinite(dt)) return;
  const double target2 = std::pow(2.0 * crack_step_fraction / dt, 2) - contact_omega2();
  if (!(target2 > 0.0)) return;
  // Rows only for the nodes that can take mass: most nodes are neither stripped nor by the crack.
  // A node is by the crack when it supports a failed point: one of the point's shape functions (its
  // entries, as many as its solve wrote) is at the node, marked by the nodal sums just before
  // (by_crack_). "Supports" means within the failed point's support radius: a failed point whose
  // multiplier ran off (a degenerate support beside the crack) has N below the LME's weight floor, 0,
  // at all its nodes but one, and those nodes are by the crack all the same.
  // The nodes that pass the tests of their own mass, in node order by list_ascending (a serial scan of
  // every node was 0.2 % of the cracked step with the other thread waiting); then, of those that only
  // the count of the intact points holding them can strip, the ones so held, on one thread (it may
  // build the node -> point transpose).
  const auto strips_by_mass = [&](int a) {
    return (by_crack_[a] && nm_[a] < m0_[a]) || nm_[a] < stranded_mass_fraction * m0_[a];
  };
  list_ascending(n_nodes_, n_nodes_ >= parallel_thresholds.cheap, index_shares_, stripped_, [&](int a) {
    return strips_by_mass(a) || nm_[a] < stranded_support_fraction * m0_[a];
  });
  stripped_.erase(std::remove_if(stripped_.begin(), stripped_.end(),
                                 [&](int a) { return !strips_by_mass(a) && !held_by_few_intact_points(a); }),
                  stripped_.end());
  if (stripped_.empty()) return;
  const double* rows = crack_row_.data();  // R_a, summed by assemble_nodal just before
  const int n_stripped = static_cast<int>(stripped_.size());
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n_stripped >= parallel_thresholds.cheap)
#endif
  for (int i = 0; i < n_stripped; ++i) {
    const int a = stripped_[i];
    const double m = nm_[a];
    const double row = gershgorin_row_from_sum(a, rows[a], false);  // R_a / m_a
    crack_added_[a] = 0.0;
    if (!(row > target2)) continue;               // slow enough already
    const double need = std::min(row * m / target2, m0_[a]);
    if (need > m) crack_added_[a] = need - m;
  }
  for (int a : stripped_) {  // in node order (the others add zeros): the same sum whatever the thread count
    nm_[a] += crack_added_[a];
    added_mass_ += crack_added_[a];
  }
}

void Simulation::estimate_time_step(double spacing) {
  PhaseTimer t{timers_, phase_time_step};
  double dt = spacing;
  // A crack that cuts supports steepens gradients and strips nodes of mass, so the stiffest mode can
  // rise past what the spacing suggests. After the first failure the step is also held below a
  // fraction of 2 / omega_S, with omega_S^2 the mass-scaled Gershgorin bound (a bound of the whole
  // spectrum, not an estimate): it is cheap (one pass over the support entries), it sees both the
  // masses and the gradients, and it stays tight where the plain bound is not, at nodes left with
  // little mass beside heavy neighbours (docs/stability.md "After the first failure").
  if (n_failed_ > 0 && erosion_.active()) {
    // The contact springs' share, added to the largest row: a bound still.
    const double contact2 = contact_omega2();
    update_inv_root_mass();
    // Where the lagged bound (above the exact one) already allows dt, the exact one allows it too
    // (sqrt and division are monotone in IEEE arithmetic): the step is dt either way, to the bit.
    // After the crack has run, the spacing sets the step at nearly every step, and this saves the two
    // passes over the entries that the exact rows take.
    // (One expression for both bounds' steps, so that the monotonicity holds for the computed values.)
    const auto cap = [&](double omega2) { return crack_step_fraction * 2.0 / std::sqrt(omega2) / settings_.cfl; };
    bool allowed = false;
    lagged_omega2_last_ = std::numeric_limits<double>::quiet_NaN();
    if (lagged_row_step_ == step_) {
      lagged_omega2_last_ = lagged_omega2_bound();
      const double bound2 = lagged_omega2_last_ + contact2;
      allowed = bound2 == 0.0 || cap(bound2) >= dt;  // (NaN: no)
    }
    if (allowed) {
      ++gershgorin_skips_;
    } else {
      // Once the beam has broken, the lagged bound refused the spacing's step at 194 of 205 steps,
      // and there the full exact pass was 11 % of the step; yet only one or two nodes' lagged rows
      // refused it. Their exact rows give the exact bound (docs/performance.md "Thirty-first part").
      double omega2;
      if (settings_.exact_rows_of_few_nodes && lagged_row_step_ == step_ && std::isfinite(lagged_omega2_last_) &&
          few_exact_rows(dt, contact2, omega2)) {
        ++few_row_steps_;
      } else {
        omega2 = gershgorin_omega2(true) + contact2;
      }
      if (omega2 > 0.0) dt = std::min(dt, cap(omega2));
    }
    lagged_inv_root_mass_ = inv_root_mass_;
  }
  if (!std::isfinite(dt)) {
    // Everything has failed: keep the last step.
    dt = dt_next_ > 0.0 ? dt_next_ / settings_.cfl : 1e-6;
  }
  dt_next_ = settings_.cfl * dt;
}

bool Simulation::check_time_step(Instability& error) {
  // The central-difference scheme is stable for omega_max dt < 2. The mass-scaled Gershgorin bound
  // (cheap, above omega_max) clears the step at the usual cfl (at t = 0 it allows 0.47-0.55 of the
  // spacing estimate on the drop-weight meshes of 2-15 mm); past it, power iteration gives
  // omega_max from below, so a step it refuses is certainly unstable (docs/stability.md: it puts the limit at cfl 1.025 for the bar and 0.997 for
  // the coarse drop-weight beam, where runs were measured stable at 1.02 / 0.975 and unstable
  // beyond 1.03 / 1.0). A run refused here would otherwise grow a mode at omega_max, which the
  // energy residual catches late or, in a fracturing body, not at all: the growing energy fails
  // points as if by fracture and the run ends with an early crack (1.05 <= cfl <= 1.8 on that beam).
  const double dt = dt_next_;
  const double bound2 = gershgorin_omega2(true);
  if (bound2 * dt * dt <= 4.0) return true;
  const double omega2 = highest_frequency2(stability_iterations);
  if (omega2 * dt * dt <= 4.0) return true;
  const double critical = 2.0 / std::sqrt(omega2);
  std::ostringstream msg;
  msg << "time step " << dt << " s exceeds the stability limit 2 / omega_max = " << critical
      << " s of this discretisation (omega_max from " << stability_iterations
      << " power iterations on the initial state): cfl " << settings_.cfl << " is above the critical "
      << settings_.cfl * critical / dt << " for this scene; expected a lower cfl";
  error = {true, step_, time_, msg.str(), -1, Eigen::Vector3d::Zero()};
  return false;
}

bool Simulation::check_finite(Instability& error) {
  // The first bad node by a minimum over the threads (the serial scan was 0.1 % of the cracked step
  // with the other thread waiting): the node named does not depend on the thread count.
  int bad = n_nodes_;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(min : bad) if (n_nodes_ >= parallel_thresholds.cheap)
#endif
  for (int a = 0; a < n_nodes_; ++a)
    if (!std::isfinite(nx_[3 * a] + nx_[3 * a + 1] + nx_[3 * a + 2] + nl_[3 * a] + nl_[3 * a + 1] + nl_[3 * a + 2]))
      bad = std::min(bad, a);
  if (bad < n_nodes_) {
    error = {true, step_, time_, "NaN or Inf in the nodal positions or momenta (node index given)", bad,
             vec3(&nX0_[3 * bad])};
    return false;
  }
  return true;
}

bool Simulation::advance(double t_target, const std::function<bool()>& progress, int every,
                         Instability& error) {
  if (!initialised_) {
    error = {true, step_, time_, "advance() before initialise()", -1, Eigen::Vector3d::Zero()};
    return false;
  }
  const int N = n_nodes_;
  long since_progress = 0;
  while (time_ < t_target * (1.0 - 1e-12)) {
    const double dt = dt_next_;
    const double dtbar = 0.5 * (dt_prev_ + dt);
    {
      PhaseTimer t{timers_, phase_update};
      // Rigid bodies: the impulse of the contact force at t_k over dtbar, equal and opposite to the
      // nodes' (the same dtbar multiplies both below).
      for (std::size_t r = 0; r < rigid_.size(); ++r) {
        rigid_impulse_[r] += dtbar * rigid_force_[r];
        if (rigid_[r].is_free()) {
          Eigen::Vector3d acc = rigid_force_[r] / rigid_[r].mass;
          if (has_gravity_) acc += gravity_;
          rigid_[r].velocity += dtbar * acc;
        } else {
          // A prescribed motion does work on the deformable bodies through the contact force:
          // trapezoidal in time, this half with the force at t_k, the other after the step.
          prescribed_work_ += 0.5 * (-rigid_force_[r]).dot(rigid_[r].velocity) * dt;
        }
        rigid_x_[r] += dt * rigid_[r].velocity;
      }
      // Pair contact: the same dtbar multiplies the nodal forces the pair force sums.
      for (std::size_t k = 0; k < pair_force_.size(); ++k) pair_impulse_[k] += dtbar * pair_force_[k];
      // Nodes: momentum kick and drift.
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (N >= parallel_thresholds.cheap)
#endif
      for (int a = 0; a < N; ++a) {
        const double m = nm_[a];
        for (int d = 0; d < 3; ++d) {
          const int i = 3 * a + d;
          if ((fixed_[a] & (1u << d)) || m <= mass_floor_) {
            nl_[i] = 0.0;
            nv_[i] = 0.0;
            ndx_[i] = 0.0;
            continue;
          }
          nl_[i] += dtbar * nf_[i];
          nv_[i] = nl_[i] / m;
          ndx_[i] = dt * nv_[i];
          nx_[i] += ndx_[i];
        }
      }
      // The dashpots' work in the kick's own terms: a force f at t_k changes the kinetic energy by
      // f . (v_k-1/2 + v_k+1/2) / 2 dtbar, so their forces of t_k meet the drift velocities before
      // and after this kick. (The lagged velocity alone misses a fraction of order one: at
      // omega dt = 0.55 the velocity of a critically damped node changes by that much in a step.)
      if (!dashpots_.empty()) contact_dissipation_ += 0.5 * dtbar * (dashpot_power_before_ + dashpot_power());
    }
    // Material points and tracers: Eq. (8) with the shape functions of configuration k, and the
    // momentum the points carry to each node under those shape functions (see the remap below).
    update_points(dt);
    dt_prev_ = dt;
    time_ += dt;
    ++step_;
    if (!check_finite(error)) return false;
    m_old_ = nm_;
    // The stress and the crack need only the points' new F and positions, so they come first: the
    // shape functions then see the supports the crack has just cut, and they and the nodal sums are
    // made once, in one pass.
    if (!update_stress(error)) return false;
    const bool cut = erode();
    {
      PhaseTimer t{timers_, phase_search};
      if (supports_.update(nx_.data(), px_.data(), radius_.data(), skin_)) {
        ++layout_;
        if (keeps_shape_functions()) carry_shape_functions();
      }
    }
    predict_multipliers(dt);
    const double debris_kinetic_energy_before = debris_kinetic_energy(0.0);
    if (!shape_functions_and_nodal_sums(error)) return false;
    // The points next to the new cut see only the nodes on their own side now: their change of
    // lambda over this step is the cut's jump, not a trend to extrapolate.
    if (cut)
      for (int p : changed_)
        for (int d = 0; d < 3; ++d) lambda_prev_[3 * p + d] = lambda_[3 * p + d];
    // Nothing from here to estimate_time_step changes the points' spacing, stretch or density.
    const double spacing = spacing_step();
    add_crack_mass(spacing);
    // When the shape functions change, the points' mass moves between nodes; its momentum must move
    // with it: l_a += sum_p m_p v_p (N_ap,new - N_ap,old). The sum over a is zero (partition of unity),
    // so total momentum is untouched, and where nothing changes nothing happens. Without it a node
    // that suddenly loses mass (supports cut by a crack) would keep its momentum and fly off.
    // A node that a crack strips of more than half its mass in one step keeps its velocity rather
    // than its momentum in the part not carried by the points; the momentum so lost is recorded
    // (momentum_defect) and is zero wherever no crack cuts supports.
    // The kinetic energy of the half-step momenta before and after the transfer (same configuration,
    // no force acts): what the re-lumping itself removes (or adds), a term of the energy balance. It is
    // zero for a rigid translation (l = m v on every node, and the mass moved sums to zero) and a
    // small loss where the velocity varies across a support, like the grid transfer of PIC/FLIP
    // schemes (docs/stability.md "Energy drift": 5 % of the largest energy over 2 ms of the
    // drop-weight beam, the drift that the balance otherwise showed as missing).
    // Debris leaving or joining the nodes takes its kinetic energy with it: counted on both sides.
    double remap_before = debris_kinetic_energy_before, remap_after = debris_kinetic_energy(0.0);
    {
      PhaseTimer t{timers_, phase_scatter};
      // Over as many equal ranges of the nodes as there are point blocks, each range's sums in node
      // order and the ranges' sums added in order, as energies() does: the same bits for any thread
      // count (serial, this loop was 1 % of the two-thread step with the other thread waiting). A node
      // that loses most of its mass reads the node -> point transpose (left_out_momentum), built
      // first when some node needs it (outside the loop's team, so that its build has one).
      const int ranges = sum_blocks();
      double sums[max_sum_blocks][5];
      const bool reads_left_out = keeps_shape_functions();
      const auto kept_fraction = [&](int a) {
        const double ratio = m_old_[a] > 0.0 ? nm_[a] / m_old_[a] : 1.0;
        return ratio < abrupt_mass_loss ? ratio : 1.0;
      };
      if (reads_left_out) {
        bool abrupt = false;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(|| : abrupt) if (N >= parallel_thresholds.cheap)
#endif
        for (int a = 0; a < N; ++a) abrupt = abrupt || kept_fraction(a) < 1.0;
        if (abrupt) ensure_transpose();
      }
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 1) num_threads(block_threads()) if (block_threads() > 1)
#endif
      for (int k = 0; k < ranges; ++k) {
        double defect[3] = {0.0, 0.0, 0.0}, before = 0.0, after = 0.0;
        for (int a = run_begin(N, k, ranges), last = run_begin(N, k + 1, ranges); a < last; ++a) {
          const double keep = kept_fraction(a);
          // The momenta the kept points carry, left out of both sums, cancel in l + q_new - q_old;
          // where the node keeps only a fraction of its own momentum they count (as they do in the mass).
          double left_out[3] = {0.0, 0.0, 0.0};
          if (keep < 1.0 && reads_left_out) left_out_momentum(a, left_out);
          for (int d = 0; d < 3; ++d) {
            const int i = 3 * a + d;
            const double own = nl_[i] - (q_old_[i] + left_out[d]);
            const double l_new = (q_new_[i] + left_out[d]) + keep * own;
            defect[d] += (nl_[i] + q_new_[i] - q_old_[i]) - l_new;
            if (!(fixed_[a] & (1u << d))) {
              if (m_old_[a] > mass_floor_) before += 0.5 * nl_[i] * nl_[i] / m_old_[a];
              if (nm_[a] > mass_floor_) after += 0.5 * l_new * l_new / nm_[a];
            }
            nl_[i] = l_new;
          }
        }
        for (int d = 0; d < 3; ++d) sums[k][d] = defect[d];
        sums[k][3] = before;
        sums[k][4] = after;
      }
      for (int k = 0; k < ranges; ++k) {
        for (int d = 0; d < 3; ++d) momentum_defect_[d] += sums[k][d];
        remap_before += sums[k][3];
        remap_after += sums[k][4];
      }
    }
    remap_energy_ += remap_before - remap_after;
    std::fill(momentum_left_out_.begin(), momentum_left_out_.end(), 0);
    contact_forces();  // first: estimate_time_step reads the springs' mass ratio it finds
    estimate_time_step(spacing);
    for (std::size_t r = 0; r < rigid_.size(); ++r)
      if (!rigid_[r].is_free()) prescribed_work_ += 0.5 * (-rigid_force_[r]).dot(rigid_[r].velocity) * dt;
    dt_min_ = std::min(dt_min_, dt);
    dt_max_ = std::max(dt_max_, dt);

    const Energies e = energies();
    energy_scale_ = std::max(energy_scale_, e.largest());
    const double residual = energy_scale_ > 0.0 ? std::abs(e.total() - energy0_) / energy_scale_ : 0.0;
    if (!std::isfinite(residual) || residual > settings_.energy_tolerance) {
      // Name the point with the largest energy density: where a blow-up shows first.
      int worst = 0;
      for (int p = 1; p < n_points_; ++p)
        if (w_[p] > w_[worst]) worst = p;
      std::ostringstream msg;
      msg << "energy balance residual " << residual << " exceeds the tolerance " << settings_.energy_tolerance
          << " (time step too large for the material, or contact too stiff?)";
      error = {true, step_, time_, msg.str(), worst, vec3(&px_[3 * worst])};
      return false;
    }
    if (progress && ++since_progress >= every) {
      since_progress = 0;
      if (!progress()) return true;
    }
  }
  if (progress) progress();
  return true;
}

namespace {
template <class T>
std::vector<double> as_doubles(const std::vector<T>& v) { return std::vector<double>(v.begin(), v.end()); }
template <class T>
void from_doubles(const std::vector<double>& src, std::vector<T>& dst) {
  dst.resize(src.size());
  for (std::size_t i = 0; i < src.size(); ++i) dst[i] = static_cast<T>(src[i]);
}
}  // namespace

double Simulation::crack_blocker_radius(int p) const {
  // Supports reaching across a failed point are cut within this radius of it. Half the nodal
  // spacing makes the spheres of neighbouring failed points (about h/2 apart in a tetrahedral mesh)
  // nearly overlap; a band two points thick is closed (tests/test_fracture.py measures what leaks). Larger
  // radii close a one-point band too but start isolation cascades.
  return crack_blocker_fraction * ph_[p];
}

bool Simulation::fail_points(const std::vector<int>& points, Instability& error) {
  if (!initialised_) {
    // (initialise() sets up the per-point state, the failed flags among it: before it there is
    // nothing to fail, and what was failed would be reset.)
    error = {true, step_, time_, "fail_points() before initialise(): call initialise() first", -1,
             Eigen::Vector3d::Zero()};
    return false;
  }
  std::vector<int> valid;
  for (int p : points)
    if (p >= 0 && p < n_points_) valid.push_back(p);
  if (step_ > 0) {
    error = {true, step_, time_, "fail_points() is for the initial state (a pre-existing crack), before the first step",
             -1, Eigen::Vector3d::Zero()};
    return false;
  }
  fail(valid);
  // The energy the failed points held at t = 0 is not dissipated by the run: it never existed.
  fracture_energy_ = 0.0;
  if (!rederive(error)) return false;
  for (int a = 0; a < n_nodes_; ++a)
    for (int d = 0; d < 3; ++d) nl_[3 * a + d] = nm_[a] * nv_[3 * a + d];
  const Energies e = energies();
  energy0_ = e.total();
  energy_scale_ = e.largest();
  return true;
}

bool Simulation::rederive(Instability& error, const std::vector<double>* mass_before) {
  // Checkpoints hold no kept shape functions: every point solves, here and in the restarted run.
  std::fill(must_solve_.begin(), must_solve_.end(), 1);
  {
    PhaseTimer t{timers_, phase_search};
    supports_.update(nx_.data(), px_.data(), radius_.data(), skin_, true);
    ++layout_;
  }
  compute_shape_functions(false, error);
  if (error.happened) return false;
  assemble_nodal();
  const double spacing = spacing_step();
  add_crack_mass(spacing);
  if (mass_before) {
    // The rebuilt supports and shape functions lump the masses afresh, a little differently where the
    // crack left nodes with almost none. Each node keeps the velocity it had (its momentum scaled by
    // the new mass over the old), and a node that had no mass to move keeps no momentum: a momentum
    // left on a node whose mass rose from below mass_floor_ to 1e-15 kg would count as 5e4 J of
    // kinetic energy (the 2 mm half model restarted at 0.5 ms; docs/reliability.md).
    for (int a = 0; a < n_nodes_; ++a) {
      const double m_old = (*mass_before)[a];
      const double scale = (m_old > mass_floor_ && nm_[a] > mass_floor_) ? nm_[a] / m_old : 0.0;
      for (int d = 0; d < 3; ++d) nl_[3 * a + d] *= scale;
    }
  }
  contact_forces();
  estimate_time_step(spacing);
  return true;
}

Simulation::StateMap Simulation::export_state(Instability& error) {
  StateMap s;
  s.emplace_back("node_x", nx_);
  s.emplace_back("node_momentum", nl_);
  s.emplace_back("node_v", nv_);
  s.emplace_back("node_mass", nm_);
  s.emplace_back("point_x", px_);
  s.emplace_back("point_F", pF_);
  s.emplace_back("point_volume", pV_);
  s.emplace_back("lambda", lambda_);
  s.emplace_back("lambda_previous", lambda_prev_);
  s.emplace_back("lambda_previous_dt", std::vector<double>{lambda_prev_dt_});
  s.emplace_back("sigma", sigma_);
  s.emplace_back("energy_density", w_);
  {
    // As the full stress state gives them: update_stress leaves the tensile energy out where erosion
    // does not read it, and bounds the stretch where it cannot set the step.
    std::vector<double> wt = wt_, stretch = stretch_;
    for (int p = 0; p < n_points_; ++p) {
      if (failed_[p] || (tensile_wanted_[p] && stretch_known_[p])) continue;
      StressState st;
      if (!full_stress_state(p, st)) continue;
      wt[p] = st.tensile_energy;
      stretch[p] = st.min_stretch;
    }
    s.emplace_back("tensile_energy_density", wt);
    s.emplace_back("stretch", stretch);
  }
  s.emplace_back("failed", as_doubles(failed_));
  {
    // Debris velocities: no node holds them (every other point's comes from the nodes at each step).
    std::vector<double> v(3 * static_cast<std::size_t>(n_points_), 0.0);
    for (int p : debris_points_)
      for (int d = 0; d < 3; ++d) v[3 * p + d] = carry_[carry_stride * static_cast<std::size_t>(p) + 1 + d];
    s.emplace_back("debris_velocity", v);
  }
  s.emplace_back("grad2_initial", grad2_0_);
  std::vector<double> rx, rv, ri;
  for (std::size_t r = 0; r < rigid_.size(); ++r)
    for (int d = 0; d < 3; ++d) {
      rx.push_back(rigid_x_[r][d]);
      rv.push_back(rigid_[r].velocity[d]);
      ri.push_back(rigid_impulse_[r][d]);
    }
  s.emplace_back("rigid_x", rx);
  s.emplace_back("rigid_v", rv);
  s.emplace_back("rigid_impulse", ri);
  if (!pair_impulse_.empty()) {
    std::vector<double> pi;
    for (const auto& v : pair_impulse_) pi.insert(pi.end(), v.data(), v.data() + 3);
    s.emplace_back("pair_impulse", pi);
  }
  s.emplace_back("contact_mass", contact_mass_.empty() ? std::vector<double>(n_nodes_, 0.0) : contact_mass_);
  s.emplace_back("scalars", std::vector<double>{prescribed_work_, fracture_energy_, double(n_failed_), double(n_isolated_),
                                                time_, dt_prev_, dt_min_, dt_max_, double(step_), energy0_, energy_scale_,
                                                double(newton_sum_), double(newton_count_), contact_dissipation_,
                                                remap_energy_, double(solve_sum_)});
  const std::vector<double> mass_before = nm_;
  rederive(error, &mass_before);
  return s;
}

bool Simulation::import_state(const StateMap& state, std::string& problem, Instability& error) {
  auto find = [&](const char* key, std::size_t expected) -> const std::vector<double>* {
    for (const auto& kv : state)
      if (kv.first == key) {
        if (expected && kv.second.size() != expected) {
          problem = std::string(key) + ": expected " + std::to_string(expected) + " values, got " +
                    std::to_string(kv.second.size());
          return nullptr;
        }
        return &kv.second;
      }
    problem = std::string(key) + ": missing from the state";
    return nullptr;
  };
  const std::size_t N = n_nodes_, P = n_all_, M = n_points_, R = rigid_.size();
  const std::vector<double>* v;
#define OTM_LOAD(key, size, dst) if (!(v = find(key, size))) return false; dst = *v;
  OTM_LOAD("node_x", 3 * N, nx_);
  OTM_LOAD("node_momentum", 3 * N, nl_);
  OTM_LOAD("node_v", 3 * N, nv_);
  std::vector<double> mass_before;
  OTM_LOAD("node_mass", N, mass_before);
  OTM_LOAD("point_x", 3 * P, px_);
  OTM_LOAD("point_F", 9 * P, pF_);
  OTM_LOAD("point_volume", M, pV_);
  OTM_LOAD("lambda", 3 * P, lambda_);
  OTM_LOAD("lambda_previous", 3 * P, lambda_prev_);
  if (!(v = find("lambda_previous_dt", 1))) return false;
  lambda_prev_dt_ = (*v)[0];
  OTM_LOAD("sigma", 9 * M, sigma_);
  OTM_LOAD("energy_density", M, w_);
  OTM_LOAD("tensile_energy_density", M, wt_);
  OTM_LOAD("stretch", M, stretch_);
  stretch_known_.assign(M, 1);
  stretch_upper_ = stretch_;
  OTM_LOAD("grad2_initial", M, grad2_0_);
#undef OTM_LOAD
  if (!(v = find("failed", P))) return false;
  from_doubles(*v, failed_);
  if (!(v = find("debris_velocity", 3 * M))) return false;
  for (int p = 0; p < n_points_; ++p)
    for (int d = 0; d < 3; ++d) carry_[carry_stride * static_cast<std::size_t>(p) + 1 + d] = (*v)[3 * p + d];

  const std::vector<double>* rx = find("rigid_x", 3 * R);
  const std::vector<double>* rv = rx ? find("rigid_v", 3 * R) : nullptr;
  const std::vector<double>* ri = rv ? find("rigid_impulse", 3 * R) : nullptr;
  if (!ri) return false;
  for (std::size_t r = 0; r < R; ++r)
    for (int d = 0; d < 3; ++d) {
      rigid_x_[r][d] = (*rx)[3 * r + d];
      rigid_[r].velocity[d] = (*rv)[3 * r + d];
      rigid_impulse_[r][d] = (*ri)[3 * r + d];
    }
  if (!pair_impulse_.empty()) {
    if (!(v = find("pair_impulse", 3 * pair_impulse_.size()))) return false;
    for (std::size_t k = 0; k < pair_impulse_.size(); ++k)
      for (int d = 0; d < 3; ++d) pair_impulse_[k][d] = (*v)[3 * k + d];
  }
  if (!(v = find("contact_mass", static_cast<std::size_t>(n_nodes_)))) return false;
  contact_mass_ = *v;
  if (!(v = find("scalars", 16))) return false;
  const std::vector<double>& c = *v;
  prescribed_work_ = c[0]; fracture_energy_ = c[1]; n_failed_ = int(c[2]); n_isolated_ = long(c[3]);
  time_ = c[4]; dt_prev_ = c[5]; dt_min_ = c[6]; dt_max_ = c[7]; step_ = long(c[8]); energy0_ = c[9];
  energy_scale_ = c[10]; newton_sum_ = long(c[11]); newton_count_ = long(c[12]); contact_dissipation_ = c[13];
  remap_energy_ = c[14]; solve_sum_ = long(c[15]);
  // add_crack_mass reads it before the re-derivation's contact pass: as that of the last contact
  // pass, whose masses the state holds.
  contact_mass_ratio_ = contact_mass_ratio(mass_before);
  // The crack's cuts through the supports: one sphere per failed point, as fail() adds them.
  std::vector<double> centres, radii;
  for (int p = 0; p < n_points_; ++p)
    if (failed_[p] == failed_cutting) {
      for (int d = 0; d < 3; ++d) centres.push_back(pX0_[3 * p + d]);
      radii.push_back(crack_blocker_radius(p));
    }
  if (!radii.empty()) supports_.add_sphere_blockers(centres.data(), radii.data(), static_cast<int>(radii.size()));
  return rederive(error, &mass_before);
}

Energies Simulation::energies() const {
  Energies e;
  // Velocity at the integer time: the half-step momentum plus half a kick of the current force.
  const double half = 0.5 * dt_prev_;
  // Every step's balance check reads these sums over all nodes and points; serial, they were the
  // largest piece the second thread waited for (1.7 % of its time in the full model's first steps,
  // docs/performance.md "Twenty-third part"). They run over the point blocks and as many equal ranges
  // of the nodes, each range summed in index order and the ranges' sums added in order: the same bits
  // for any thread count (one block: the serial sums' bits). The ranges go to whichever thread is
  // free (dynamic): static halves had left the other thread waiting 0.3 % of its samples.
  const int ranges = sum_blocks();
  double sums[max_sum_blocks][5];
  const bool gravity = has_gravity_;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 1) num_threads(block_threads()) if (block_threads() > 1)
#endif
  for (int k = 0; k < ranges; ++k) {
    double ke = 0.0;
    for (int a = run_begin(n_nodes_, k, ranges), last = run_begin(n_nodes_, k + 1, ranges); a < last; ++a) {
      if (nm_[a] <= mass_floor_) continue;
      for (int d = 0; d < 3; ++d) {
        if (fixed_[a] & (1u << d)) continue;
        const double l = nl_[3 * a + d] + half * nf_[3 * a + d];
        ke += 0.5 * l * l / nm_[a];
      }
    }
    double strain = 0.0;
    // Exact work of gravity on the material points (their masses are fixed): g . sum_p m_p (x_p - X_p).
    Eigen::Vector3d mass_moment = Eigen::Vector3d::Zero();
    for (int p = block_begin(k), last = std::min(block_begin(k + 1), n_points_); p < last; ++p) {
      if (!failed_[p]) strain += pV0_[p] * w_[p];
      if (gravity) mass_moment += pm_[p] * (vec3(&px_[3 * p]) - vec3(&pX0_[3 * p]));
    }
    sums[k][0] = ke;
    sums[k][1] = strain;
    for (int d = 0; d < 3; ++d) sums[k][2 + d] = mass_moment[d];
  }
  double ke = 0.0, strain = 0.0;
  Eigen::Vector3d mass_moment = Eigen::Vector3d::Zero();
  for (int k = 0; k < ranges; ++k) {
    ke += sums[k][0];
    strain += sums[k][1];
    for (int d = 0; d < 3; ++d) mass_moment[d] += sums[k][2 + d];
  }
  e.kinetic = ke + debris_kinetic_energy(half);
  e.strain = strain;
  e.contact = contact_energy_;
  e.contact_dissipation = contact_dissipation_;
  e.remap = remap_energy_;
  e.fracture = fracture_energy_;
  double work = prescribed_work_;
  if (has_gravity_) work += gravity_.dot(mass_moment);  // (and the free rigid bodies' below)
  for (std::size_t r = 0; r < rigid_.size(); ++r) {
    if (!rigid_[r].is_free()) continue;
    Eigen::Vector3d v = rigid_[r].velocity + half * (rigid_force_[r] / rigid_[r].mass + (has_gravity_ ? gravity_ : Eigen::Vector3d::Zero()));
    e.rigid_kinetic += 0.5 * rigid_[r].mass * v.squaredNorm();
    if (has_gravity_) work += rigid_[r].mass * gravity_.dot(rigid_x_[r] - rigid_x0_[r]);
  }
  e.external_work = work;
  return e;
}

double Simulation::energy_residual() const {
  const Energies e = energies();
  const double scale = std::max(energy_scale_, e.largest());
  return scale > 0.0 ? std::abs(e.total() - energy0_) / scale : 0.0;
}

std::vector<double> Simulation::take_impulses() { return drain(rigid_impulse_); }

double Simulation::mean_support_size() const {
  const int* off = supports_.offsets();
  long nonzero = 0;
  for (int p = 0; p < n_all_; ++p)
    for (int e = off[p]; e < shape_end_[p]; ++e)
      if (shape_value(e) > 0.0) ++nonzero;
  return n_all_ ? double(nonzero) / n_all_ : 0.0;
}

void Simulation::point_velocity(double* out) const {
  const int* off = supports_.offsets();
  for (int p = 0; p < n_all_; ++p) {
    double v[3] = {0, 0, 0};
    if (is_debris(p))
      for (int d = 0; d < 3; ++d) v[d] = carry_[carry_stride * static_cast<std::size_t>(p) + 1 + d];
    for (int e = off[p]; e < shape_end_[p]; ++e)
      for (int d = 0; d < 3; ++d) v[d] += shape_value(e) * nv_[3 * shape_node_[e] + d];
    for (int d = 0; d < 3; ++d) out[3 * p + d] = v[d];
  }
}

}  // namespace otm
