// Neighbour search for the OTM kernel: a uniform cell list and the per-point candidate
// (support) lists with a Verlet skin and visibility blockers. See docs/lme.md.
#pragma once

#include <cstdint>
#include <vector>

namespace otm {

// Planar rectangle (or parallelogram): centre + s half_edge1 + t half_edge2, |s|, |t| <= 1.
struct Rect {
  double centre[3];
  double half_edge1[3];
  double half_edge2[3];
};

// True when the segment a-b crosses the rectangle: a and b strictly on opposite sides of its
// plane and the crossing point inside (edges included). A segment touching the plane at an
// end point does not cross.
bool segment_crosses_rect(const double* a, const double* b, const Rect& rect);

// Squared distance from c to the segment a-b.
double segment_point_distance2(const double* a, const double* b, const double* c);

// The largest |x_i - ref_i|^2 over n points (three coordinates each): how far a set has moved since
// the reference a Verlet list was built on. A non-finite displacement is left out of the maximum and
// clears *all_finite (when given). On the OpenMP team when `threaded` (a maximum: the same bits).
double largest_displacement2(const double* x, const double* ref, int n, bool threaded, bool* all_finite = nullptr);

// Uniform cell list over n points, rebuilt in O(n + cells). The cell count is capped at a
// few per point (the cell size is enlarged if the box is large compared with cell_size).
class CellGrid {
 public:
  // Copies the positions; throws std::invalid_argument on n < 0, cell_size not finite and
  // > 0, or a non-finite coordinate (naming the point).
  void build(const double* x, int n, double cell_size);
  // Only the cells: the geometry build() would choose and each point's cell (cell_of), without
  // sorting the points into slots, for callers that need no walk over a cell's points. Until the next
  // build(), the slot accessors (item, cell_begin / cell_end and the for_each_* walks over points) are not valid; the geometry ones (cell_count, dim, cell_index, cell_block,
  // for_each_cell_within) are. The same checks and exceptions as build().
  void assign_cells(const double* x, int n, double cell_size);
  int cell_of(int i) const { return cell_of_[i]; }

  // Calls f(j, d2) for every point j with d2 = |x_j - q|^2 <= r^2, in cell order.
  template <class F>
  void for_each_within(const double* q, double r, F&& f) const {
    for_each_slot_within(q, r, [&](int s, double dd) { f(item_[s], dd); });
  }
  // The same, with the slot s of each point (item(s) is its index): data copied into slot order is
  // then read in sequence.
  template <class F>
  void for_each_slot_within(const double* q, double r, F&& f) const {
    for_each_block_row(q, r, [&](long row, int k_lo, int k_hi) { for_each_slot_in_row(q, r, row, k_lo, k_hi, f); });
  }
  // One query cut into the rows of cells it scans, so that threads can share a single query:
  // for_each_row_within calls f(row, k_lo, k_hi) for each, for_each_within_row walks one of them, and
  // the walks of all the rows call f for the points for_each_within(q, r, ...) does.
  template <class F>
  void for_each_row_within(const double* q, double r, F&& f) const {
    for_each_block_row(q, r, f);
  }
  template <class F>
  void for_each_within_row(const double* q, double r, long row, int k_lo, int k_hi, F&& f) const {
    for_each_slot_in_row(q, r, row, k_lo, k_hi, [&](int s, double dd) { f(item_[s], dd); });
  }

  // Calls f(c) for every cell c that for_each_within(q, r, ...) scans (a superset of the cells
  // holding points within r of q).
  template <class F>
  void for_each_cell_within(const double* q, double r, F&& f) const {
    for_each_block_row(q, r, [&](long row, int k_lo, int k_hi) {
      for (int k = k_lo; k <= k_hi; ++k) f(static_cast<int>(row + k));
    });
  }
  // The block of cells [lo, hi] that for_each_cell_within(q, r, ...) visits; false when none.
  bool cell_block(const double* q, double r, int lo[3], int hi[3]) const { return cell_range(q, r, lo, hi); }
  int dim(int k) const { return dims_[k]; }
  int cell_index(int i, int j, int k) const { return (i * dims_[1] + j) * dims_[2] + k; }
  // Cells and their points (the original indices given to build).
  int cell_count() const { return dims_[0] * dims_[1] * dims_[2]; }
  int cell_begin(int c) const { return start_[c]; }
  int cell_end(int c) const { return start_[c + 1]; }
  int item(int slot) const { return item_[slot]; }

  int size() const { return n_; }
  double cell_size() const { return inv_cell_ > 0.0 ? 1.0 / inv_cell_ : 0.0; }

 private:
  template <class F>
  void for_each_slot_in_row(const double* q, double r, long row, int k_lo, int k_hi, F&& f) const {
    const double r2 = r * r;
    const double *X = slot_x_[0].data(), *Y = slot_x_[1].data(), *Z = slot_x_[2].data();
    for (int s = start_[row + k_lo], end = start_[row + k_hi + 1]; s < end; ++s) {
      const double d0 = X[s] - q[0], d1 = Y[s] - q[1], d2 = Z[s] - q[2];
      const double dd = d0 * d0 + d1 * d1 + d2 * d2;
      if (dd <= r2) f(s, dd);
    }
  }
  // Calls f(row, k_lo, k_hi) for every row of cells of the block that the box q +- r overlaps, in
  // cell order: cells row + k_lo .. row + k_hi (row: the index of the row's first cell).
  template <class F>
  void for_each_block_row(const double* q, double r, F&& f) const {
    int lo[3], hi[3];
    if (!cell_range(q, r, lo, hi)) return;
    for (int i = lo[0]; i <= hi[0]; ++i)
      for (int j = lo[1]; j <= hi[1]; ++j) f((static_cast<long>(i) * dims_[1] + j) * dims_[2], lo[2], hi[2]);
  }
  // The block of cells [lo, hi] that the box q +- r overlaps; false when it overlaps none.
  bool cell_range(const double* q, double r, int lo[3], int hi[3]) const {
    if (n_ == 0 || !(r >= 0.0)) return false;
    for (int k = 0; k < 3; ++k) {
      // Widened by 1e-9 cell so that rounding can never drop a point at distance ~r.
      const double a = (q[k] - r - origin_[k]) * inv_cell_ - 1e-9;
      const double b = (q[k] + r - origin_[k]) * inv_cell_ + 1e-9;
      if (!(b >= 0.0) || !(a < static_cast<double>(dims_[k]))) return false;  // also catches NaN
      lo[k] = a <= 0.0 ? 0 : static_cast<int>(a);
      hi[k] = b >= static_cast<double>(dims_[k] - 1) ? dims_[k] - 1 : static_cast<int>(b);
    }
    return true;
  }

  int n_ = 0;
  double origin_[3] = {0.0, 0.0, 0.0};
  double inv_cell_ = 0.0;
  int dims_[3] = {0, 0, 0};
  std::vector<int> start_;    // cells + 1 offsets into item_/slot_x_ (cells in x-major order)
  std::vector<int> item_;     // original point indices, grouped by cell
  std::vector<double> slot_x_[3];  // their coordinates, same order, one array per axis (contiguous scans)
  std::vector<int> cell_of_;  // cell of each point (build: scratch)
};

// For each material point, the candidate nodes that may support it: every node within
// radius[p] + skin of the point in the current configuration at the last rebuild. The lists
// stay valid (contain every node within radius[p]) until the motion since that rebuild could
// have brought an outside node inside: update() rebuilds when
//   max|dx_node| + max|dx_point| + max(radius[p] - radius_at_build[p]) > skin,
// unless only a few nodes break the bound and a direct test of their pairs finds none missing.
// Visibility: a node never supports a point when the segment between their REFERENCE
// positions crosses a Rect blocker, or passes strictly within a sphere blocker's radius of its
// centre. Lists are CSR, each point's indices sorted ascending (independent of thread count).
class SupportLists {
 public:
  // Copies the reference positions and invalidates the lists. Throws std::invalid_argument
  // on negative counts or non-finite coordinates.
  void set_reference(const double* node_X0, int n_nodes, const double* point_X0, int n_points);
  // Replaces the planar blockers (reference configuration); the next update() rebuilds.
  // Throws std::invalid_argument for a degenerate (zero-area or non-finite) rectangle.
  void set_blockers(std::vector<Rect> rects);
  // Group (body) of each node and point: a node supports only points of its own group. Empty
  // vectors (the default) put everything in one group. The next update() rebuilds.
  void set_groups(std::vector<int> node_group, std::vector<int> point_group);
  // Adds sphere blockers (reference centres, radii > 0) and masks the pairs they block in the
  // current lists at once (blocked(); no rebuild needed, the layout stays); the next rebuild leaves
  // them out. Throws on radius <= 0 or non-finite.
  void add_sphere_blockers(const double* centres_X0, const double* radii, int n);
  // Per entry, 1 where a sphere added since the last rebuild blocks the pair; null when none does.
  const std::uint8_t* blocked() const { return any_blocked_ ? blocked_.data() : nullptr; }
  // The points that lost a pair in the last add_sphere_blockers, ascending.
  const std::vector<int>& pruned_points() const { return pruned_points_; }
  // Rebuilds if needed (or if force) and returns whether it did. node_x (n_nodes x 3),
  // point_x (n_points x 3), radius (n_points) in the current configuration, skin >= 0.
  // Throws std::invalid_argument on bad input (negative/non-finite radius or skin, NaN
  // positions, set_reference not called).
  bool update(const double* node_x, const double* point_x, const double* radius, double skin,
              bool force = false);

  const int* offsets() const { return offsets_.data(); }  // n_points + 1 entries
  // The offsets the lists had before their last rebuild (empty before the second): for callers that
  // move per-pair data of their own into the rebuilt lists.
  const std::vector<int>& previous_offsets() const { return previous_offsets_; }
  const int* indices() const { return indices_.data(); }
  int count(int p) const { return offsets_[p + 1] - offsets_[p]; }  // masked pairs included
  int max_count() const { return max_count_; }
  long rebuilds() const { return rebuilds_; }
  // Updates where the motion bound called for a rebuild but testing the few fast nodes' pairs
  // showed the lists still complete.
  long fast_node_checks() const { return fast_node_checks_; }
  int n_nodes() const { return n_nodes_; }
  int n_points() const { return n_points_; }
  int n_spheres() const { return static_cast<int>(sphere_radius_.size()); }
  long total_pairs() const { return offsets_.empty() ? 0 : offsets_.back(); }
  // Motion measure max|dx_node| + max|dx_point| + radius growth at the last update().
  double last_motion() const { return last_motion_; }

 private:
  void rebuild(const double* node_x, const double* point_x, const double* radius, double skin);
  // A listed rect or sphere cuts the reference segment from node_X0 to point_X0.
  bool blocked_by(const double* node_X0, const double* point_X0, const std::vector<int>& rect_ids,
                  const std::vector<int>& sphere_ids) const;
  void prune_spheres(int first_sphere);
  // update(): whether the lists still hold every pair within the support radius when only the nodes
  // that moved more than `allowance` since the build are tested (false: rebuild).
  void build_radius_classes();  // radius_classes_build_ from the positions and radii of the last rebuild
  bool fast_nodes_keep_lists(const double* node_x, const double* point_x, const double* radius,
                             double allowance, double point_motion);
  bool pair_blocked(int p, int a);  // a blocker cuts the reference segment (as at a rebuild)
  void refresh_sphere_grid();        // builds sphere_grid_ when spheres came since its last build
  double longest_reference_pair(const double* Xp, const int* nodes, int n) const;

  int n_nodes_ = 0;
  int n_points_ = 0;
  bool reference_set_ = false;
  bool dirty_ = true;
  std::vector<double> node_X0_, point_X0_;
  std::vector<Rect> rects_;
  std::vector<int> node_group_, point_group_;
  std::vector<double> rect_reach_;  // |half_edge1| + |half_edge2|: bounding-sphere radius
  std::vector<double> sphere_centre_, sphere_radius_;
  double sphere_radius_max_ = 0.0;
  CellGrid sphere_grid_;
  int sphere_grid_stale_ = 0;  // (read and cleared with OpenMP atomics: see refresh_sphere_grid)
  CellGrid node_grid_;
  std::vector<double> node_x_build_, point_x_build_, radius_build_;
  std::vector<int> offsets_{0};
  std::vector<int> previous_offsets_;
  std::vector<int> indices_;
  std::vector<std::uint8_t> blocked_;  // per entry, see blocked()
  bool any_blocked_ = false;
  std::vector<int> pruned_points_;
  std::vector<double> reach_;  // per point, its longest pair (reference lengths) at the last rebuild
  double reach_max_ = 0.0;
  bool reach_stale_ = true;    // reach_ not yet computed for the current lists
  CellGrid point_grid_X0_;     // the points' reference positions, cells of reach_max_
  bool point_grid_stale_ = true;
  bool lists_valid_ = false;   // the lists and masks hold the verdicts of every blocker added so far
  std::vector<std::uint8_t> point_mark_;
  // A new sphere's search for the points within reach, one row of cells at a time (prune_spheres).
  struct SphereRow {
    int sphere, k_lo, k_hi;
    long row;
  };
  std::vector<SphereRow> sphere_rows_;
  int max_count_ = 0;
  long rebuilds_ = 0;
  double last_motion_ = 0.0;
  // The points' positions at the last rebuild, by support radius (fast_nodes_keep_lists): class k
  // holds the points whose radius is below 2^(k+1) times the smallest, in a grid of cells as large
  // as the class's largest radius. One grid of the largest radius had a fast node in the 2 mm mesh
  // scan the balls of the 16 mm far field's points: 80 us per fast node and step on the paper beam.
  struct RadiusClass {
    CellGrid grid;
    std::vector<int> points;  // the grid's items, as point indices
    double radius_max = 0.0;
  };
  std::vector<RadiusClass> radius_classes_build_;
  bool point_grid_build_stale_ = true;
  std::vector<int> fast_nodes_;
  // Per node, the points (ascending) whose pair with it a fast-node check found blocked. Spheres are
  // only ever added, so such a verdict stands until the rects or the reference change; the same fast
  // nodes come up step after step, and each check of a pair costs a ball search and segment tests.
  std::vector<std::vector<int>> known_blocked_;
  // Per point, the nodes (ascending) a blocker was found to cut it from, carried across rebuilds: the
  // lists leave blocked pairs out, so without it every rebuild tested each of them again against the
  // crack's spheres (420k pairs and ~60M sphere tests per rebuild in the broken paper beam).
  std::vector<std::vector<int>> blocked_nodes_;
  long fast_node_checks_ = 0;
  double skin_build_ = 0.0;
  std::vector<std::vector<int>> thread_indices_;  // per-thread scratch, reused across rebuilds
  std::vector<std::vector<int>> thread_counts_;
};

}  // namespace otm
