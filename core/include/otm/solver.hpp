#pragma once
// The OTM explicit scheme (Li, Habbal & Ortiz 2010) for elastic bodies with eigen-erosion and
// frictionless contact with rigid bodies and between deformable bodies. One Simulation holds every
// deformable body of a scene as one node set and one material-point set, each node and point tagged
// with its body (set_bodies): supports and erosion neighbourhoods stay within a body, and bodies
// interact only through contact (docs/contact.md).
#include <Eigen/Dense>
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "otm/erosion.hpp"
#include "otm/fragments.hpp"
#include "otm/lme.hpp"
#include "otm/material.hpp"
#include "otm/neighbours.hpp"
#include "otm/rigid.hpp"

namespace otm {

// Cache-line aligned storage for arrays whose rows are read as whole lines (the carry array).
template <class T>
struct CacheAligned {
  using value_type = T;
  CacheAligned() = default;
  template <class U>
  CacheAligned(const CacheAligned<U>&) {}
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(64))); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
  template <class U>
  bool operator==(const CacheAligned<U>&) const { return true; }
  template <class U>
  bool operator!=(const CacheAligned<U>&) const { return false; }
};

struct SolverSettings {
  LmeSettings lme;
  double cfl = 0.3;
  double skin_fraction = 0.3;     // Verlet skin as a fraction of the smallest nodal spacing
  double contact_penalty = 0.3;   // contact spring kappa m_a / dt^2; kappa < 1 keeps omega dt < 2
  // Damping ratio zeta of each contact spring (dashpot 2 zeta sqrt(k m) along the normal). The
  // central-difference step of a damped spring is stable for omega dt <= 2 (sqrt(1 + zeta^2) - zeta):
  // 0.83 at zeta = 1, against omega dt = sqrt(0.3) = 0.55 at the default penalty.
  double contact_damping = 0.0;
  double energy_tolerance = 0.2;  // energy residual beyond which the run is declared unstable
  // Shape functions kept between solves: an intact material point solves its LME shape functions
  // again only once its support has strained by more than this (the Green strain's Frobenius norm
  // of F relative to F at its last solve, tested at each step for the next) or a crack has cut its
  // support; in between its N stay and its grad N and lambda follow the deformation since that solve
  // (grad N = F_rel^-T grad N_solve), which keeps sum_a N_a = 1 and sum_a x_a (x) grad N_a = I exact
  // (docs/lme.md "Kept shape functions"). 0: solved at every step, as Li, Habbal & Ortiz (2010).
  double resolve_strain = 0.0;
  // The principal strains (the stress state's eigenvalues) only where something reads them: the
  // tensile energy of erosion's candidates and the stretch of the points that could set the spacing
  // step (Simulation::update_stress). false: at every point and step, the reference that
  // tests/test_stress_state.py compares the run with, bit for bit.
  bool principal_strains_where_read = true;
  // Where the lagged bound refuses the spacing's step after the first failure, the exact rows of the
  // few nodes it refuses at, from their own points, instead of every node's (estimate_time_step).
  // false: every node's exact rows whenever the lagged bound refuses, the reference that
  // tests/test_crack_time_step.py compares the run with, bit for bit.
  bool exact_rows_of_few_nodes = true;
};

struct Instability {
  bool happened = false;
  long step = 0;
  double time = 0.0;
  std::string cause;
  int point = -1;  // material point (or node, see cause) where it was worst
  Eigen::Vector3d where = Eigen::Vector3d::Zero();
};

struct Energies {
  double kinetic = 0, rigid_kinetic = 0, strain = 0, contact = 0, fracture = 0, external_work = 0;
  double contact_dissipation = 0;  // work of the contact dashpots (SolverSettings::contact_damping)
  // Kinetic energy the momentum transfer of the re-lumped masses removed (Simulation::remap_energy).
  double remap = 0;
  double total() const {
    return kinetic + rigid_kinetic + strain + contact + fracture + contact_dissipation + remap - external_work;
  }
  double largest() const;
};

// Timed phases of a step (Simulation::timers, result attributes timer_*): search = support-list
// check and rebuilds; shape = LME shape functions and, in the same pass, the nodal mass, momentum
// and force (shape_functions_and_nodal_sums: the two cannot be timed apart there); gather = Eq. (8),
// nodal displacements to the points, with the momentum projection of the old shape functions;
// stress = constitutive update; scatter = the momentum re-lumping (and the nodal sums on a step
// whose candidate lists were rebuilt, assemble_nodal); update = nodal kick and drift (and the rigid
// bodies); contact; erosion = eigen-erosion; time_step = the post-failure step cap and the
// crack-stripped nodes' inertia.
enum Phase { phase_search, phase_shape, phase_gather, phase_stress, phase_scatter, phase_update,
             phase_contact, phase_erosion, phase_time_step, n_phases };
extern const char* const phase_names[n_phases];

class Simulation {
 public:
  // Doubles per point in the carry array of the nodal sums (15 used; 16 keeps rows on cache lines).
  static constexpr int carry_stride = 16;
  // Doubles per candidate entry in the shape-function array nd_: N, then grad N.
  static constexpr int nd_stride = 4;
  // The point-major passes' sums of a node side by side (assemble_nodal: m, q, f), one cache line per
  // node: two threads adding into nodes of different parts never write the same line (q_old_ and the
  // Gershgorin rows summed in place, 3 and 1 doubles per node, had lines shared across parts).
  static constexpr int node_acc_stride = 8;
  Simulation(const double* node_x, const double* node_h, int n_nodes, const double* point_x,
             const double* point_volume, const double* point_h, const int* point_material, int n_points,
             std::vector<Material> materials, SolverSettings settings);

  // Set-up, before initialise().
  void set_node_velocity(const double* v);
  void set_fixed(const std::uint8_t* flags);  // bit 0 x, bit 1 y, bit 2 z
  void set_gravity(const Eigen::Vector3d& g) { gravity_ = g; has_gravity_ = g.squaredNorm() > 0.0; }
  int add_rigid(const RigidBody& body);
  void set_blockers(std::vector<Rect> rects) { blockers_ = std::move(rects); }
  void set_fracture_region(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
  // A symmetric half model about the plane x[axis] = 0 (0, 1, 2; -1 none): the mirror half's reaction
  // on each rigid body cancels the component along the plane's normal, so it is dropped. The nodes on
  // the plane are held along the normal by set_fixed (the caller's part of the symmetry condition).
  void set_mirror_plane(int axis);
  int add_tracer(const Eigen::Vector3d& x);
  // Body of each node and material point (0-based, default all 0), each body's nodal spacing, and
  // the boundary triangles of all bodies (node indices, counter-clockwise seen from outside). With
  // two or more bodies, a surface node that crosses another body's triangle is pushed back out
  // (node-to-surface penalty, docs/contact.md).
  void set_bodies(const int* node_body, const int* point_body, const std::vector<double>& body_spacing,
                  const int* triangles, int n_triangles);
  bool initialise(Instability& error);
  bool initialised() const { return initialised_; }

  // Fails the given material points now (a pre-existing crack, or a test), as eigen-erosion would.
  bool fail_points(const std::vector<int>& points, Instability& error);

  // Steps until time() >= t_target. `progress` is called every `every` steps and at the end; it
  // returns false to stop early (Ctrl-C). Returns false on instability (error filled in).
  bool advance(double t_target, const std::function<bool()>& progress, int every, Instability& error);

  // Checkpoint and restart. export_state() returns the state as named flat arrays and then
  // re-derives the support lists, shape functions, masses, forces and time step from scratch;
  // import_state() loads such a state into a Simulation built and initialised from the same scene
  // and re-derives the same way. Both paths continue bit for bit identically.
  using StateMap = std::vector<std::pair<std::string, std::vector<double>>>;
  StateMap export_state(Instability& error);
  bool import_state(const StateMap& state, std::string& problem, Instability& error);

  // State and diagnostics.
  double time() const { return time_; }
  long step() const { return step_; }
  double dt() const { return dt_prev_; }
  double dt_next() const { return dt_next_; }
  double dt_min() const { return dt_min_; }
  double dt_max() const { return dt_max_; }
  int n_nodes() const { return n_nodes_; }
  int n_points() const { return n_points_; }
  int n_tracers() const { return n_all_ - n_points_; }
  int n_rigid() const { return static_cast<int>(rigid_.size()); }
  int n_failed() const { return n_failed_; }
  long n_isolated() const { return n_isolated_; }
  // Post-failure steps at which the lagged bound showed the exact Gershgorin rows could not bind
  // (estimate_time_step), so they were not summed.
  long gershgorin_skips() const { return gershgorin_skips_; }
  // Post-failure steps at which the lagged bound refused the step and the exact bound came from the
  // rows of the few nodes it refused at instead of every node's (exact_rows_of_few_nodes).
  long few_row_steps() const { return few_row_steps_; }
  // The lagged bound on omega^2 (without the contact springs' share) of the last step's estimate, NaN
  // when that step had none (tests compare it with gershgorin_rows(true)).
  double lagged_omega2_last() const { return lagged_omega2_last_; }
  // Debris: points that a crack has cut off from every node (all their pairs blocked, so their
  // shape functions have no node). They fly on as free particles under gravity, keeping their mass
  // and momentum out of the nodes' until a node becomes visible again (update_points). The total
  // momentum is the nodes' plus the debris', and their kinetic energy counts in energies().
  int n_debris() const { return static_cast<int>(debris_points_.size()); }
  Eigen::Vector3d debris_momentum() const;  // sum of m v (half-step velocities, as node_momentum)
  double debris_mass() const;
  // Mass added this step to nodes a crack has stripped (add_crack_mass), kg; 0 before the first failure.
  double added_mass() const { return added_mass_; }
  // Pieces the deformable bodies are in now (connected components of the intact points through
  // shared support nodes; fragments.hpp). One pass over the support lists: call it at output times.
  // -1 before initialise() (no support lists yet). label (n_points, may be null): each point's piece
  // (-1 failed).
  int n_fragments(int* label = nullptr) const {
    if (!initialised_) return -1;
    return count_fragments(supports_.offsets(), shape_end_.data(), shape_node_.data(), nd_.data(), failed_.data(),
                           n_points_, n_nodes_, label, nd_stride);
  }
  // omega_max^2 of the lumped-mass system linearised at the current state, from below, by power
  // iteration (stability.cpp); the central-difference step is stable for omega_max dt < 2.
  double highest_frequency2(int iterations) const;
  // Diagnostics of the time-step cap: Gershgorin's bound node by node (omega2_rows, n_nodes: each
  // node's row sum over its mass, 0 for skipped nodes; returns the max), and how many intact and
  // failed points each node supports with N > 0.
  double gershgorin_rows(bool mass_scaled, double* omega2_rows) { return gershgorin_omega2(mass_scaled, omega2_rows); }
  void node_support_counts(int* intact, int* failed) const;
  Energies energies() const;
  double energy_residual() const;
  std::vector<double> take_impulses();  // 3 per rigid body, N s, since the last call
  int n_bodies() const { return n_bodies_; }
  // Body pairs (i < j) in the order pair_index gives; the impulse is the one body i exerted on body j.
  std::vector<std::pair<int, int>> body_pairs() const;
  std::vector<double> take_pair_impulses();  // 3 per body pair, N s, since the last call
  const std::vector<RigidBody>& rigid() const { return rigid_; }
  const std::vector<Eigen::Vector3d>& rigid_position() const { return rigid_x_; }
  // Rigid body r where it is now (rigid_ keeps the initial shape position; rigid_x_ the current one).
  RigidBody rigid_now(std::size_t r) const {
    RigidBody b = rigid_[r];
    b.point = rigid_x_[r];
    return b;
  }
  std::array<double, n_phases> timers() const { return timers_; }
  // Seconds each thread of the passes over the point blocks was busy in them (row 0: the point
  // update, phase gather; row 1: the shape functions with the nodal sums), since initialise or since
  // that team's size changed; their spread is the load imbalance of the threads (docs/performance.md).
  const std::vector<double>& part_seconds() const { return part_seconds_; }
  double newton_mean() const { return newton_count_ ? double(newton_sum_) / double(newton_count_) : 0.0; }
  // Shape-function solves per point and tracer per step since t = 0 (1 unless resolve_strain > 0;
  // the rest kept theirs).
  double solve_fraction() const { return newton_count_ ? double(solve_sum_) / double(newton_count_) : 0.0; }
  long support_rebuilds() const { return supports_.rebuilds(); }
  // updates at which the skin bound failed but the fast-node test kept the lists
  long support_fast_node_checks() const { return supports_.fast_node_checks(); }
  // How many times a thread took over part of another's last block in the shape pass or the gather
  // (diagnostics).
  long tail_handoffs() const { return tail_handoffs_; }
  double mean_support_size() const;

  // Flat row-major state arrays (sizes: nodes 3N, points 3M or 9M; tracers follow the points in the
  // point-indexed arrays x, F; only the first M are material points).
  double* node_x() { return nx_.data(); }
  double* node_v() { return nv_.data(); }
  double* node_mass() { return nm_.data(); }
  const double* node_momentum() const { return nl_.data(); }  // l_a, carried from step to step
  Eigen::Vector3d momentum_defect() const { return momentum_defect_; }
  // Kinetic energy removed (> 0) or added by the transfer of momentum with the re-lumped mass, summed.
  double remap_energy() const { return remap_energy_; }
  double* point_x() { return px_.data(); }
  double* point_F() { return pF_.data(); }
  std::int8_t* point_failed() { return failed_.data(); }
  double* point_volume() { return pV_.data(); }
  const double* point_stress() const { return sigma_.data(); }
  const double* point_energy_density() const { return w_.data(); }
  void point_velocity(double* out) const;

 private:
  // Every point's and tracer's shape functions (the points a crack isolated failed, solve_verdict);
  // then the nodal sums come from assemble_nodal. The step itself uses shape_functions_and_nodal_sums.
  void compute_shape_functions(bool count_newton, Instability& error);
  std::vector<int> evaluate_shape_functions(bool count_newton);  // failed solves
  // Point p's shape functions into its entries (lambda_, shape_end_, grad2_, and gnorm_ / gnorm_sum_
  // when keep_norms); failed_lme: the settings of a failed point. The one solve every pass uses.
  LmeResult solve_point(int p, const LmeSettings& failed_lme, bool keep_norms);
  // Point p's shape functions for this step: pushed forward from its last ones when it may keep them
  // (keep_shape_functions), solved otherwise; its Newton iterations and solve (0 or 1) added to the
  // pass's counts.
  LmeResult refresh_point(int p, const LmeSettings& failed_lme, bool keep_norms, long& newton, long& solves);
  // With resolve_strain > 0: true (and p's gradient map and lambda pushed forward to this step) when p
  // is an intact material point whose support no crack cut since its last solve and strained by at
  // most resolve_strain since then.
  bool keep_shape_functions(int p, bool keep_norms, LmeResult& result);
  bool keeps_shape_functions() const { return settings_.resolve_strain > 0.0; }
  // Whether point p's entries hold the gradients of its last solve, to be mapped by gradient_map_.
  bool maps_gradients(int p) const { return !kept_.empty() && p < n_points_ && kept_[p]; }
  // The volume (0 when failed) and stress rows of p's carry: sigma, or sigma Q^T when p maps its
  // gradients (the force -V sigma grad N_a = -V sigma Q^T g_a from the stored g_a).
  void carry_volume_and_stress(int p, double* c) const;
  // Upper bound on |grad N_a|^2 / |g_a|^2 for p's stored g_a: 1, or 1 / sigma_min(F_since)^2 when kept.
  double gradient_bound2(int p) const { return maps_gradients(p) ? gradient_bound2_[p] : 1.0; }
  // After a rebuild of the candidate lists: the entries of every point that may keep its shape
  // functions moved to its range in the new lists, when all its support nodes are among its new
  // candidates and none is blocked; the others solve (must_solve_).
  void carry_shape_functions();
  // Sizes the shape-function storage for the layout and returns whether the norms are kept.
  bool begin_shape_pass();
  LmeSettings failed_point_settings() const;  // the LME settings of a failed point's solve
  // What point p's solve (converged or not) means: fine, cut off by the crack (it fails without
  // cutting more), or an instability (shape_function_error).
  enum class SolveVerdict { fine, isolated, unstable };
  SolveVerdict solve_verdict(int p, bool converged) const;
  // The error for a point whose solve failed and that a crack cannot have isolated.
  Instability shape_function_error(int p) const;
  // The step's shape functions and, in the same pass, what assemble_nodal sums (the same sums in the
  // same order, so the same bits), with the points the crack isolated failed before their forces
  // count; false with error set on a failed solve that no crack explains.
  bool shape_functions_and_nodal_sums(Instability& error);
  bool update_stress(Instability& error);
  bool erode();  // true when a new cut took nodes from some points' supports (changed_)
  void contact_forces();
  void body_contact_forces();  // between deformable bodies, into nf_ and pair_force_
  int pair_index(int i, int j) const { return i * (2 * n_bodies_ - i - 1) / 2 + (j - i - 1); }  // i < j
  // spacing: spacing_step() of the current state (both callers of a step share one evaluation).
  void estimate_time_step(double spacing);
  // min_p h_p lambda_min / c_p (intact points); the points whose stretch update_stress only bounded
  // and whose bound could set the minimum get their exact stretch here.
  double spacing_step();
  // The P-wave speed at point p's current density.
  double wave_speed(int p) const;
  // The stress state of intact point p with everything its principal strains give (exact tensile
  // energy and stretch): what update_stress leaves out where nothing reads it.
  bool full_stress_state(int p, StressState& s) const;
  // Point p's stretch from its full stress state, where update_stress only bounded it.
  void make_stretch_exact(int p);
  double contact_omega2() const;  // the contact springs' kappa / dt_c^2 (0 without contact)
  // max(1, the largest contact_mass_ / mass over the nodes in contact): how much stiffer than kappa / dt_c^2
  // per unit mass the springs are, with the nodal masses given.
  double contact_mass_ratio(const std::vector<double>& mass) const;
  void add_crack_mass(double spacing);  // inertia for the nodes a crack has stripped (after the first failure)
  double gershgorin_omega2(bool mass_scaled, double* rows = nullptr);
  void update_inv_root_mass();  // inv_root_mass_[a] = 1 / sqrt(m_a) for the nodes that move, else 0
  // The lagged bound's omega^2 (>= the exact mass-scaled Gershgorin bound), from lagged_row_, the
  // points' lagged sums (carry column 15) and inv_root_mass_ of now.
  double lagged_omega2_bound();
  // Node a's row in that bound, w_a (r lagged_row_[a] + lagged_excess_[a]), before its margin (for a
  // node that moves: inv_root_mass_[a] != 0).
  double lagged_node_row(int a) const;
  double lagged_point_sum(int p) const;  // V_p M_p gb2_p sum_b |grad N_bp| w_b,before (0 when failed)
  // The exact mass-scaled bound's omega^2 (plus contact2, as estimate_time_step takes it) from the rows
  // of the nodes whose lagged rows (lagged_omega2_bound's of this step) refuse dt, to the bit: omega2
  // the largest of them, or 0 where none of them refuses dt (then none does). false where those nodes
  // are too many to pay.
  bool few_exact_rows(double dt, double contact2, double& omega2);
  bool node_moves(int a) const;                // has mass and is not held in all three directions
  double gradient_norm(int e, bool cached) const;  // |grad N| of entry e (cached: from gnorm_)
  double gershgorin_point_sum(int p, bool mass_scaled) const;
  // row_acc_[a] = sum_p |grad N_ap| gsum_p (gershgorin_point_sum(p, mass_scaled); inv_root_mass_ ready when
  // mass_scaled).
  void gershgorin_row_sums(bool mass_scaled);
  // Node a's row from sum_p |grad N_ap| gsum_p (0 for a node that does not move).
  double gershgorin_row_from_sum(int a, double sum, bool mass_scaled) const;
  void build_transpose();
  bool check_finite(Instability& error);
  bool check_time_step(Instability& error);  // at initialise: dt against 2 / omega_max
  void fail(const std::vector<int>& pts, bool cut_supports = true);
  // mass_before (n_nodes, may be null): the nodal masses the momenta belong to; each node then
  // keeps its velocity under the rederived mass.
  bool rederive(Instability& error, const std::vector<double>* mass_before = nullptr);
  double crack_blocker_radius(int p) const;
  // Eq. (8) for the points (x, F, V from the nodal displacements of the step) and, in the same pass,
  // the momentum they carry to each node under the old shape functions, q_old_ = sum_p m_p N_ap v_p.
  void update_points(double dt);
  // Starts each intact point's Newton solve of the coming step at its multipliers extrapolated along
  // the last step's change (dt: the coming step), and records the history for the next.
  void predict_multipliers(double dt);
  void assemble_nodal();  // nm_, q_new_ and nf_ in one pass
  // The pieces assemble_nodal and shape_functions_and_nodal_sums share: each point's volume, stress
  // and crack row term into its carry row (assemble_nodal; the shape-function pass writes them as it
  // solves); that term from the cached norms; the node sums' storage; a block's sums zeroed, one
  // point's terms added to them, and the nodes' results from the blocks' sums.
  void fill_carry();
  double crack_point_sum(int p) const;
  // Point-major nodal sums without races (solver.cpp, "Point blocks"): the points and tracers in
  // sum_blocks() ranges of their index, block k from block_begin(k); each block adds its points'
  // terms into sums of its own, one row per node its points' candidates hold (the slot of node a in
  // block k: block_slot(k)[a]), which the nodes then add up in block order. A thread of a pass over
  // the blocks takes them by take_blocks (its own run from thread_blocks, then what is left of the
  // others'); ensure_block_slots numbers the rows.
  int sum_blocks() const;
  int block_threads() const;  // the threads of a pass over the blocks
  int block_begin(int k) const;
  static void thread_blocks(int blocks, int& first, int& last);  // the calling thread's own run
  // body(k) for every block the calling thread claims: its own run, then what is left of the others'
  // (solver.cpp); the claims are reset by begin_block_claims before each parallel region.
  void begin_block_claims();
  template <class Body>
  void take_blocks(Body&& body);
  // body(first, last) for every chunk of chunk_points points (of the points, not the tracers) that the
  // calling thread claims: the chunks of its own blocks' run in order, then from the ends of the
  // others' runs (solver.cpp); for a per-point pass with no sums, whose tail a whole block would
  // leave to one thread. The claims are reset by begin_chunk_claims before each parallel region.
  static constexpr int chunk_points = 256;
  void begin_chunk_claims();
  template <class Body>
  void take_chunks(Body&& body);
  template <class Body>
  void for_other_runs_blocks(Body&& body);  // blocks outside the calling thread's run, after it
  void ensure_block_slots();
  const int* block_slot(int k) const { return &block_slot_[static_cast<std::size_t>(n_nodes_) * k]; }
  // Node a's rows in the blocks' sums, in block order; n of them.
  const int* node_rows(int a, int& n) const {
    n = node_slot_offsets_[a + 1] - node_slot_offsets_[a];
    return node_slots_.data() + node_slot_offsets_[a];
  }
  void prepare_part_seconds();
  void add_part_seconds(int row, double seconds);
  void begin_node_sums(bool crack_rows, bool lagged_rows = false);
  void clear_block_sums(int k, bool crack_rows, bool lagged_rows = false);
  // momentum: whether p's momentum counts (false when it leaves_out_momentum). With a node range
  // [node_from, node_to), only the entries at those nodes (the rows a tail's helper and its claimer
  // share out: shape_functions_and_nodal_sums).
  void sum_point_into_block(int k, int p, bool cached, bool crack_rows, bool momentum = true, bool lagged_rows = false,
                            int node_from = 0, int node_to = std::numeric_limits<int>::max());
  // The stretch [begin, end) of p's entries at the nodes in [node_from, node_to).
  void entries_at_nodes(int p, int node_from, int node_to, int& begin, int& end) const;
  // The tail of a block in the shape pass and the gather: a thread with nothing left to claim asks
  // the block's claimer for the rows at and above a node of the points the claimer has not summed yet
  // (BlockTail::state); the claimer answers at its next point (from, split) or, near its end,
  // declines; each row still adds its points in order, so the bits do not change.
  static constexpr int tail_open = 0, tail_requested = 1, tail_answered = 2, tail_closed = 3;
  static constexpr int tail_min_points = 64;  // fewer left: the claimer finishes alone
  struct alignas(64) BlockTail {
    std::atomic<int> state{tail_open};
    int from = 0, split = 0;  // written by the claimer before it answers
  };
  std::unique_ptr<BlockTail[]> block_tail_;
  int block_tail_size_ = 0;
  long tail_handoffs_ = 0;  // (diagnostics: how many block tails were shared, over the run)
  void begin_block_tails();
  int answer_tail(int k, int p, int last);
  void close_tail(int k);
  // ready(p) returns once p's own work is done; sum(k, p, node) adds p's terms at node and above.
  template <class Ready, class Sum>
  void help_with_tails(Ready&& ready, Sum&& sum);
  // A point that keeps its N carries the same momentum to its nodes under the old and the new N, so
  // the re-lumping l += q_new - q_old (advance) needs neither term: both sums leave it out (the
  // gather, before the shape functions, by the decision keep_shape_functions made a step before).
  // When a cut or a failed carry makes it solve after all, restore_old_momentum adds its old term to
  // q_old_ while its old entries (from first_entry) are there.
  bool leaves_out_momentum(int p) const {
    return p < n_points_ && !momentum_left_out_.empty() && momentum_left_out_[p];
  }
  void restore_old_momentum(int p, int first_entry);
  // sum over p left out at node a of m_p N_ap v_p (the remap of a node that lost most of its mass).
  void left_out_momentum(int a, double out[3]);
  // The blocks' sums into nm_, q_new_, nf_ (and crack_row_, by_crack_, lagged_row_ as asked): a
  // work-sharing loop over the nodes, so called by every thread inside a parallel region, or alone.
  void finish_node_sums(bool crack_rows, bool lagged_rows = false);
  void ensure_transpose() { if (transpose_built_for_ != layout_) build_transpose(); }
  // At most stranded_intact_points intact points have a shape function at node a (add_crack_mass).
  bool held_by_few_intact_points(int a);

  int n_nodes_, n_points_, n_all_ = 0;
  std::vector<Material> materials_;
  // Each material's P-wave modulus, computed once (the per-point passes of the time step and the
  // Gershgorin bound had divided it out again for every point).
  std::vector<double> p_wave_moduli_;
  double p_wave_modulus(int p) const { return p_wave_moduli_[pmat_[p]]; }
  SolverSettings settings_;
  // nodes
  std::vector<double> nX0_, nx_, nh_, nv_, nl_, nm_, nf_, ndx_;
  std::vector<std::uint8_t> fixed_;
  int mirror_axis_ = -1;
  // material points (then tracers)
  std::vector<double> grad2_, grad2_0_, inv_root_mass_, gnorm_, row_acc_;
  long gnorm_step_ = -1;  // the step whose shape functions gnorm_ holds (|grad N| per entry)
  std::vector<double> gnorm_sum_;  // per point: sum_b |grad N_bp| (with gnorm_)
  // add_crack_mass's rows sum_p |grad N_ap| gsum_p (plain), summed by assemble_nodal when
  // crack_mass_active() (add_crack_mass always follows it, with the same answer)
  std::vector<double> crack_row_;
  // The post-failure bound, lagged (estimate_time_step): the step's shape pass also sums
  // lagged_row_[a] = sum_p |grad N_ap| lagged_point_sum(p), with w_b = 1 / sqrt(m_b) of the step
  // before (lagged_inv_root_mass_). With r >= w_b,now / w_b,before at every node that moves, the mass-
  // scaled row of node a is at most r lagged_row_[a] w_a,now; where that bound already allows the
  // spacing's step, the exact rows (two more passes over the entries) change nothing.
  std::vector<double> lagged_inv_root_mass_, lagged_row_, lagged_excess_, lagged_point_excess_;
  std::vector<int> lagged_fast_nodes_, lagged_points_;
  std::vector<int> refusing_nodes_;  // few_exact_rows' nodes whose lagged rows refuse the step
  std::vector<std::vector<int>> index_shares_;  // list_ascending's per-thread lists (solver.cpp)
  std::vector<std::uint8_t> lagged_point_flag_;
  long lagged_row_step_ = -1;  // the step whose shape pass summed lagged_row_
  long gershgorin_skips_ = 0;
  long few_row_steps_ = 0;
  double lagged_omega2_last_ = std::numeric_limits<double>::quiet_NaN();
  bool lagged_rows_wanted() const {
    return crack_mass_active() && lagged_inv_root_mass_.size() == static_cast<std::size_t>(n_nodes_);
  }
  bool crack_mass_active() const {
    return n_failed_ > 0 && erosion_.active() && m0_.size() == static_cast<std::size_t>(n_nodes_);
  }
  std::vector<int> stripped_;  // add_crack_mass: the nodes that may take mass
  // per node, with crack_row_: 1 where a failed point has a shape function (its nodes are by the crack)
  std::vector<std::uint8_t> by_crack_;
  // Per point: mass, velocity of the last step, volume (0 when failed), stress; see carry_stride.
  std::vector<double, CacheAligned<double>> carry_;
  std::vector<double> q_old_, q_new_, m_old_;  // momentum projections
  double remap_energy_ = 0.0;
  Eigen::Vector3d momentum_defect_ = Eigen::Vector3d::Zero();  // max |grad N_a|^2 per point, now and at t = 0
  std::vector<double> pX0_, px_, pF_, pV_, pV0_, pm_, ph_, lambda_, sigma_, w_, wt_, stretch_;
  // The multipliers at the start of the last step and that step's length: the predictor's history.
  std::vector<double> lambda_prev_;
  double lambda_prev_dt_ = 0.0;
  std::vector<int> pmat_;
  std::vector<std::int8_t> failed_;
  // shape functions on the candidate lists (CSR from supports_)
  SupportLists supports_;
  // Point p's shape functions are the entries e = offsets[p] .. shape_end_[p] - 1 (inside its range of
  // candidates): the candidates inside the support radius and not blocked by a crack, in the
  // candidates' ascending node order, node shape_node_[e], N and grad N interleaved in nd_ (N at
  // nd_stride e, grad N at nd_stride e + 1..3), |grad N| in gnorm_[e]. The passes over a point's nodes
  // stream these and skip nothing: the third of the candidates outside the radius cost no test and
  // no memory traffic there. (A dense copy of N cost a write per entry and step.)
  std::vector<double, CacheAligned<double>> nd_;
  std::vector<int> shape_end_, shape_node_;
  // carry_shape_functions: the arrays it fills (then swapped with the three above), and per point
  // whether its kept entries did not fit the new lists
  std::vector<double, CacheAligned<double>> nd_spare_;
  std::vector<int> shape_end_spare_, shape_node_spare_;
  std::vector<std::uint8_t> carry_lost_;
  double shape_value(std::size_t e) const { return nd_[nd_stride * e]; }
  int shape_entry(int p, int a) const;  // the entry of node a among p's shape functions, -1 if none
  // node -> points whose candidates hold it (for the loops over a few nodes' points; ensure_transpose)
  std::vector<int> t_offsets_, t_points_;
  std::vector<int> transpose_fill_;  // build_transpose's counts and then slots, team x nodes
  std::vector<double> part_seconds_;  // 2 x block_threads(), row-major (part_seconds)
  long gathered_layout_ = -1;  // the layout of the last update_points: the lists were rebuilt after it
  std::vector<double> lagged_acc_;  // per block slot: its points' terms of lagged_row_
  std::vector<std::uint8_t> by_crack_acc_;  // per block slot: a failed point of the block is there
  // The blocks' rows (ensure_block_slots): block_slot_ is blocks x n_nodes, the row of node a in block
  // k's sums or -1; block k's rows are block_slot_begin_[k] .. [k + 1]; node a's rows, in block order,
  // are node_slots_[node_slot_offsets_[a] .. [a + 1]]; built for the candidate lists of slots_layout_.
  std::vector<int> block_slot_, block_slot_begin_, node_slot_offsets_, node_slots_;
  long slots_layout_ = -1;
  std::unique_ptr<std::atomic<std::uint8_t>[]> block_claim_;  // per block, in a pass: taken
  int block_claim_size_ = 0;
  std::unique_ptr<std::atomic<std::uint8_t>[]> chunk_claim_;  // per chunk of points, in a pass: taken
  int chunk_claim_size_ = 0;
  // Per chunk of chunk_points points and tracers (of the index, across the blocks), in update_points:
  // whether its points' own update is free, taken or done (claim_free, claim_solving, claim_done).
  std::unique_ptr<std::atomic<std::uint8_t>[]> gather_claim_;
  int gather_claim_size_ = 0;
  // Per point and tracer, in shape_functions_and_nodal_sums: whether its solve is free, taken, done.
  static constexpr std::uint8_t claim_free = 0, claim_solving = 1, claim_done = 2;
  std::unique_ptr<std::atomic<std::uint8_t>[]> solve_claim_;
  int solve_claim_size_ = 0;
  std::vector<double, CacheAligned<double>> node_acc_;  // node_acc_stride doubles per block slot
  long transpose_built_for_ = -1;
  long layout_ = 0;  // bumped whenever the candidate lists change
  std::vector<double> radius_;
  std::vector<Rect> blockers_;
  double skin_ = 0.0;
  // rigid bodies
  std::vector<RigidBody> rigid_;
  std::vector<Eigen::Vector3d> rigid_x_, rigid_x0_, rigid_force_, rigid_impulse_;
  double prescribed_work_ = 0.0;
  double contact_energy_ = 0.0;
  // Contact dashpots (contact_damping > 0): the force each one exerted at the last contact pass, on
  // a node against a rigid body (rigid >= 0) or against a triangle of another body (its nodes and
  // weights), and the power they took out with the velocities of the drift before that pass.
  struct Dashpot {
    int node, rigid;
    int tri[3];
    double w[3];
    Eigen::Vector3d force;  // on the node
  };
  std::vector<Dashpot> dashpots_;
  double dashpot_power_before_ = 0.0;
  double contact_dissipation_ = 0.0;
  double dashpot_power() const;
  // Per node, for the body being processed, written and read only at the nodes that touch it (contact_hits_).
  std::vector<double> contact_force_, contact_spring_, contact_damp_;
  std::vector<int> contact_hits_;
  double contact_dt_ = 1.0;  // the step the contact springs are tuned to (the first)
  double contact_mass_ratio_ = 1.0;  // contact_mass_ratio(nm_) at the last contact pass
  // Per node: the mass its rigid-contact spring was set from when its contact began (0: not in contact).
  std::vector<double> contact_mass_;
  std::vector<std::uint8_t> contact_touch_;  // contact_forces scratch: the node is in some rigid body
  // deformable bodies
  int n_bodies_ = 1;
  std::vector<int> nbody_, pbody_;  // body of each node; of each point, then tracer (filled at initialise)
  std::vector<int> tracer_nearest_;  // the material point each tracer takes its spacing and body from
  std::vector<double> body_depth_;     // deepest penetration looked for, per body (m)
  std::vector<int> tri_, surface_nodes_, contact_tris_;  // boundary triangles (3 nodes each); their nodes
  std::vector<Eigen::Vector3d> pair_force_, pair_impulse_;  // on body j by body i, per pair (i < j)
  std::vector<int> contact_candidates_;  // surface nodes near another body, this step
  std::vector<double> contact_x_;         // centroids of contact_tris_
  CellGrid contact_grid_;
  // fracture
  EigenErosion erosion_;
  bool has_region_ = false;
  Eigen::Vector3d region_lo_, region_hi_;
  double fracture_energy_ = 0.0;
  int n_failed_ = 0;
  long n_isolated_ = 0;  // failed because a crack cut all their supports
  std::vector<std::uint8_t> can_isolate_, exempt_;
  // Erosion's candidates: the points whose tensile energy density is read (wt_ is 0 elsewhere).
  std::vector<std::uint8_t> tensile_wanted_;
  // stretch_ is exact where stretch_known_, else a lower bound, with stretch_upper_ above it
  // (update_stress leaves out the eigenvalues of points that cannot set the spacing step).
  std::vector<std::uint8_t> stretch_known_;
  std::vector<double> stretch_upper_;
  double last_spacing_step_ = std::numeric_limits<double>::infinity();
  std::vector<double> m0_, crack_added_;  // nodal masses at t = 0; add_crack_mass scratch (at its stripped nodes)
  double added_mass_ = 0.0;
  std::vector<std::uint8_t> in_contact_;  // node in contact with another deformable body (this step)

  std::vector<int> newly_failed_, changed_;
  // time
  Eigen::Vector3d gravity_ = Eigen::Vector3d::Zero();
  bool has_gravity_ = false;
  double time_ = 0.0, dt_prev_ = 0.0, dt_next_ = 0.0, dt_min_ = 1e300, dt_max_ = 0.0;
  long step_ = 0;
  double energy0_ = 0.0, energy_scale_ = 0.0;
  bool initialised_ = false;
  std::array<double, n_phases> timers_{};
  long newton_sum_ = 0, newton_count_ = 0, solve_sum_ = 0;
  // Kept shape functions (resolve_strain > 0), per material point: F^-1 and lambda at its last solve,
  // and whether a cut of its support forces the next solve. A kept
  // point's entries hold N and grad N of its last solve, g_a; its gradients now are Q^T g_a with
  // Q = F_solve F^-1 (gradient_map_, row-major), applied per point by the passes that read them
  // (update_points, carry_volume_and_stress, highest_frequency2) instead of rewriting every entry at every step;
  // gradient_bound2_ bounds |Q^T|^2 for the passes that read only norms (the time step, isolation).
  // grad2_solved_: max |g_a|^2 at the last solve; norms_current_: gnorm_ holds |g_a| of the entries.
  std::vector<double> F_solved_inverse_, lambda_solved_, gradient_map_, gradient_bound2_, grad2_solved_;
  std::vector<std::uint8_t> must_solve_, kept_, norms_current_;
  // Per point: whether it may keep its shape functions at the next step (its strain test, made when
  // it kept or solved them), and whether its momentum is left out of q_old_ and q_new_ this step
  // (leaves_out_momentum).
  std::vector<std::uint8_t> keep_predicted_, momentum_left_out_;
  // Per material point, 1 for debris (its last solve found no visible node); debris_points_ lists
  // them ascending, remade after a shape-function pass in which a flag changed.
  std::vector<std::uint8_t> debris_;
  std::vector<int> debris_points_;
  std::atomic<bool> debris_changed_{false};
  bool is_debris(int p) const { return p < n_points_ && debris_[p]; }
  void collect_debris();
  double debris_kinetic_energy(double half_step) const;  // at the half-step velocities moved on by half_step of g
  double mass_floor_ = 0.0;
};

}  // namespace otm
