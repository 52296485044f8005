// Cell list and support lists (Verlet skin, visibility blockers).
#include "otm/neighbours.hpp"

#include <algorithm>
#include <numeric>
#include <cmath>
#include <iterator>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "otm/parallel.hpp"

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

namespace otm {

namespace {

[[noreturn]] void throw_invalid(const std::string& what) { throw std::invalid_argument(what); }

std::string vec3(const double* v) {
  std::ostringstream os;
  os.precision(17);
  os << "(" << v[0] << ", " << v[1] << ", " << v[2] << ")";
  return os.str();
}

double dot3(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

int max_threads() {
#ifdef OTM_HAVE_OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

// Contiguous block [begin, end) of n items for thread t of T: the same split every time,
// so the order of the concatenated per-thread results is the order of the items.
void block_range(int n, int t, int T, int& begin, int& end) {
  const long chunk = (static_cast<long>(n) + T - 1) / T;
  begin = static_cast<int>(std::min<long>(n, chunk * t));
  end = static_cast<int>(std::min<long>(n, chunk * (t + 1)));
}

}  // namespace

bool segment_crosses_rect(const double* a, const double* b, const Rect& rect) {
  const double* c = rect.centre;
  const double* e1 = rect.half_edge1;
  const double* e2 = rect.half_edge2;
  const double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
  const double ac[3] = {a[0] - c[0], a[1] - c[1], a[2] - c[2]};
  const double bc[3] = {b[0] - c[0], b[1] - c[1], b[2] - c[2]};
  const double sa = dot3(n, ac);
  const double sb = dot3(n, bc);
  if (!((sa > 0.0 && sb < 0.0) || (sa < 0.0 && sb > 0.0))) return false;
  const double t = sa / (sa - sb);
  const double d[3] = {ac[0] + t * (bc[0] - ac[0]), ac[1] + t * (bc[1] - ac[1]),
                       ac[2] + t * (bc[2] - ac[2])};
  // Coordinates of the crossing point in the (possibly non-orthogonal) edge basis.
  const double g11 = dot3(e1, e1), g12 = dot3(e1, e2), g22 = dot3(e2, e2);
  const double b1 = dot3(d, e1), b2 = dot3(d, e2);
  const double det = g11 * g22 - g12 * g12;
  const double u = (b1 * g22 - b2 * g12) / det;
  const double v = (g11 * b2 - g12 * b1) / det;
  return std::fabs(u) <= 1.0 && std::fabs(v) <= 1.0;
}

double segment_point_distance2(const double* a, const double* b, const double* c) {
  const double d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double ca[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  const double dd = dot3(d, d);
  double t = dd > 0.0 ? dot3(ca, d) / dd : 0.0;
  t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
  const double e[3] = {ca[0] - t * d[0], ca[1] - t * d[1], ca[2] - t * d[2]};
  return dot3(e, e);
}

double largest_displacement2(const double* x, const double* ref, int n, bool threaded, bool* all_finite) {
  double largest = 0.0;
  int bad = 0;
  (void)threaded;  // unused without OpenMP
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : largest) reduction(| : bad) if (threaded)
#endif
  for (int i = 0; i < n; ++i) {
    const double d0 = x[3 * i] - ref[3 * i], d1 = x[3 * i + 1] - ref[3 * i + 1], d2 = x[3 * i + 2] - ref[3 * i + 2];
    const double dd = d0 * d0 + d1 * d1 + d2 * d2;
    if (!std::isfinite(dd)) bad |= 1;
    if (dd > largest) largest = dd;
  }
  if (all_finite) *all_finite = bad == 0;
  return largest;
}

// ---------------------------------------------------------------------------------------
// CellGrid

void CellGrid::build(const double* x, int n, double cell_size) {
  assign_cells(x, n, cell_size);
  if (n == 0) {
    start_.assign(1, 0);
    return;
  }
  const long cells = cell_count();
  item_.resize(n);
  for (std::vector<double>& axis : slot_x_) axis.resize(n);
  start_.assign(cells + 1, 0);
  for (int i = 0; i < n; ++i) ++start_[cell_of_[i] + 1];
  for (long c = 0; c < cells; ++c) start_[c + 1] += start_[c];
  // Counting sort, stable in i; start_[c] advances to the end of cell c while filling and is
  // shifted back afterwards.
  for (int i = 0; i < n; ++i) {
    const int slot = start_[cell_of_[i]]++;
    item_[slot] = i;
    const double* p = x + 3 * static_cast<size_t>(i);
    for (int k = 0; k < 3; ++k) slot_x_[k][slot] = p[k];
  }
  for (long c = cells; c > 0; --c) start_[c] = start_[c - 1];
  start_[0] = 0;
}

void CellGrid::assign_cells(const double* x, int n, double cell_size) {
  if (n < 0) throw_invalid("CellGrid::build: n = " + std::to_string(n) + ", expected >= 0");
  if (!(cell_size > 0.0) || !std::isfinite(cell_size)) {
    throw_invalid("CellGrid::build: cell_size = " + std::to_string(cell_size) +
                  ", expected a finite value > 0");
  }
  n_ = n;
  cell_of_.resize(n);
  if (n == 0) {
    dims_[0] = dims_[1] = dims_[2] = 0;
    inv_cell_ = 1.0 / cell_size;
    return;
  }
  // The box in parallel (eigen-erosion builds this grid over its candidates at every step; serial, the
  // box was the larger part of it while the other thread waited); a minimum is exact in any order. A
  // non-finite position is named afterwards, the first in index order, as a serial scan would.
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) lo[k] = hi[k] = x[k];
  bool finite = true;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(min : lo[:3]) reduction(max : hi[:3]) reduction(&& : finite) \
    if (n >= parallel_thresholds.heavy)
#endif
  for (int i = 0; i < n; ++i) {
    const double* p = x + 3 * static_cast<size_t>(i);
    finite = finite && std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2]);
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], p[k]);
      hi[k] = std::max(hi[k], p[k]);
    }
  }
  if (!finite)
    for (int i = 0; i < n; ++i) {
      const double* p = x + 3 * static_cast<size_t>(i);
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        throw_invalid("CellGrid::build: point " + std::to_string(i) + " has a non-finite position " + vec3(p));
    }
  // Bound the number of cells by a few per point, so a tiny cell_size over a large box
  // cannot blow up memory or the O(cells) sweep.
  const double cap = std::max(64.0, 4.0 * n);
  double cs = cell_size;
  for (;;) {
    for (int k = 0; k < 3; ++k) {
      dims_[k] = static_cast<int>(std::min(1e9, std::floor((hi[k] - lo[k]) / cs))) + 1;
    }
    const double total = static_cast<double>(dims_[0]) * dims_[1] * dims_[2];
    if (total <= cap) break;
    cs *= std::max(1.01, std::cbrt(total / cap));
  }
  for (int k = 0; k < 3; ++k) origin_[k] = lo[k];
  inv_cell_ = 1.0 / cs;

#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n >= parallel_thresholds.heavy)
#endif
  for (int i = 0; i < n; ++i) {
    const double* p = x + 3 * static_cast<size_t>(i);
    int c[3];
    for (int k = 0; k < 3; ++k) {
      const int ck = static_cast<int>((p[k] - origin_[k]) * inv_cell_);
      c[k] = ck < 0 ? 0 : (ck >= dims_[k] ? dims_[k] - 1 : ck);
    }
    cell_of_[i] = (c[0] * dims_[1] + c[1]) * dims_[2] + c[2];
  }
}

// ---------------------------------------------------------------------------------------
// SupportLists

void SupportLists::set_reference(const double* node_X0, int n_nodes, const double* point_X0,
                                 int n_points) {
  if (n_nodes < 0 || n_points < 0) {
    throw_invalid("SupportLists::set_reference: n_nodes = " + std::to_string(n_nodes) +
                  ", n_points = " + std::to_string(n_points) + ", expected >= 0");
  }
  for (int i = 0; i < n_nodes; ++i) {
    const double* p = node_X0 + 3 * static_cast<size_t>(i);
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      throw_invalid("SupportLists::set_reference: node " + std::to_string(i) +
                    " has a non-finite reference position " + vec3(p));
    }
  }
  for (int i = 0; i < n_points; ++i) {
    const double* p = point_X0 + 3 * static_cast<size_t>(i);
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
      throw_invalid("SupportLists::set_reference: point " + std::to_string(i) +
                    " has a non-finite reference position " + vec3(p));
    }
  }
  n_nodes_ = n_nodes;
  n_points_ = n_points;
  known_blocked_.clear();
  blocked_nodes_.clear();
  node_X0_.assign(node_X0, node_X0 + 3 * static_cast<size_t>(n_nodes));
  point_X0_.assign(point_X0, point_X0 + 3 * static_cast<size_t>(n_points));
  offsets_.assign(n_points + 1, 0);
  indices_.clear();
  blocked_.clear();
  any_blocked_ = false;
  point_grid_stale_ = true;
  reach_stale_ = true;
  lists_valid_ = false;
  max_count_ = 0;
  reference_set_ = true;
  dirty_ = true;
}

void SupportLists::set_blockers(std::vector<Rect> rects) {
  rect_reach_.clear();
  for (size_t i = 0; i < rects.size(); ++i) {
    const Rect& r = rects[i];
    const double g11 = dot3(r.half_edge1, r.half_edge1);
    const double g22 = dot3(r.half_edge2, r.half_edge2);
    const double g12 = dot3(r.half_edge1, r.half_edge2);
    const double det = g11 * g22 - g12 * g12;
    bool finite = true;
    for (int k = 0; k < 3; ++k) {
      finite = finite && std::isfinite(r.centre[k]) && std::isfinite(r.half_edge1[k]) &&
               std::isfinite(r.half_edge2[k]);
    }
    if (!finite || !(det > 1e-12 * g11 * g22) || !(g11 > 0.0) || !(g22 > 0.0)) {
      throw_invalid("SupportLists::set_blockers: rect " + std::to_string(i) + " (centre " +
                    vec3(r.centre) + ", half_edge1 " + vec3(r.half_edge1) + ", half_edge2 " +
                    vec3(r.half_edge2) +
                    ") is degenerate or not finite; expected two finite, non-parallel, "
                    "non-zero half edges");
    }
    rect_reach_.push_back(std::sqrt(g11) + std::sqrt(g22));
  }
  rects_ = std::move(rects);
  known_blocked_.clear();  // a rect taken away may unblock a pair
  blocked_nodes_.clear();
  dirty_ = true;
  lists_valid_ = false;
}

// The longest reference segment from point Xp to the nodes given: the reach within which a
// blocker can cut one of these pairs.
double SupportLists::longest_reference_pair(const double* Xp, const int* nodes, int n) const {
  double l2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double* Xj = &node_X0_[3 * static_cast<size_t>(nodes[i])];
    const double d[3] = {Xj[0] - Xp[0], Xj[1] - Xp[1], Xj[2] - Xp[2]};
    l2 = std::max(l2, dot3(d, d));
  }
  return std::sqrt(l2);
}

// A failed point's sphere cuts the support of node X_node for point X_point when the segment between
// them passes through it, unless the point itself lies inside: a point right beside a failed one
// keeps its own neighbourhood (otherwise every failure would cut off its nearest neighbours, and
// theirs, through the whole body).
static bool sphere_cuts(const double* X_node, const double* X_point, const double* centre, double r) {
  double d2 = 0.0;
  for (int k = 0; k < 3; ++k) d2 += (X_point[k] - centre[k]) * (X_point[k] - centre[k]);
  if (d2 < r * r) return false;
  return segment_point_distance2(X_node, X_point, centre) < r * r;
}

void SupportLists::add_sphere_blockers(const double* centres_X0, const double* radii, int n) {
  if (n < 0) {
    throw_invalid("SupportLists::add_sphere_blockers: n = " + std::to_string(n) +
                  ", expected >= 0");
  }
  if (n == 0) return;
  double new_max = 0.0;
  for (int i = 0; i < n; ++i) {
    const double* c = centres_X0 + 3 * static_cast<size_t>(i);
    if (!(radii[i] > 0.0) || !std::isfinite(radii[i])) {
      throw_invalid("SupportLists::add_sphere_blockers: radius[" + std::to_string(i) +
                    "] = " + std::to_string(radii[i]) + ", expected a finite value > 0");
    }
    if (!std::isfinite(c[0]) || !std::isfinite(c[1]) || !std::isfinite(c[2])) {
      throw_invalid("SupportLists::add_sphere_blockers: centre " + std::to_string(i) + " " +
                    vec3(c) + " is not finite");
    }
    new_max = std::max(new_max, radii[i]);
  }
  pruned_points_.clear();
  const int first = n_spheres();
  sphere_centre_.insert(sphere_centre_.end(), centres_X0, centres_X0 + 3 * static_cast<size_t>(n));
  sphere_radius_.insert(sphere_radius_.end(), radii, radii + n);
  sphere_radius_max_ = std::max(sphere_radius_max_, new_max);
  // The grid of all spheres is built when a pair test first reads it (prune_spheres searches the new
  // spheres' own grid). While a crack runs, spheres come at nearly every step and rebuilding it for
  // each was the longest serial piece of the cracked step (146 us per step in the full paper beam,
  // the other thread waiting; region_accounting.py), but only 41 of 176 such additions were followed
  // by a pair test before the next.
  sphere_grid_stale_ = 1;
  if (!dirty_ && reference_set_)
    prune_spheres(first);
  else
    lists_valid_ = false;  // these spheres never met the lists: the next rebuild tests every pair
}

void SupportLists::set_groups(std::vector<int> node_group, std::vector<int> point_group) {
  if (!node_group.empty() && static_cast<int>(node_group.size()) != n_nodes_)
    throw_invalid("SupportLists::set_groups: " + std::to_string(node_group.size()) + " node groups for " +
                  std::to_string(n_nodes_) + " nodes");
  if (!point_group.empty() && static_cast<int>(point_group.size()) != n_points_)
    throw_invalid("SupportLists::set_groups: " + std::to_string(point_group.size()) + " point groups for " +
                  std::to_string(n_points_) + " points");
  if (node_group.empty() != point_group.empty())
    throw_invalid("SupportLists::set_groups: give groups for both nodes and points, or for neither");
  node_group_ = std::move(node_group);
  point_group_ = std::move(point_group);
  dirty_ = true;
  lists_valid_ = false;
}

bool SupportLists::blocked_by(const double* node_X0, const double* point_X0, const std::vector<int>& rect_ids,
                              const std::vector<int>& sphere_ids) const {
  for (int k : rect_ids)
    if (segment_crosses_rect(node_X0, point_X0, rects_[k])) return true;
  for (int s : sphere_ids)
    if (sphere_cuts(node_X0, point_X0, &sphere_centre_[3 * static_cast<size_t>(s)], sphere_radius_[s])) return true;
  return false;
}

void SupportLists::prune_spheres(int first_sphere) {
  const int n_new = n_spheres() - first_sphere;
  if (n_new <= 0 || n_points_ == 0) return;
  CellGrid fresh;
  double fresh_max = 0.0;
  for (int s = first_sphere; s < n_spheres(); ++s) fresh_max = std::max(fresh_max, sphere_radius_[s]);
  fresh.build(sphere_centre_.data() + 3 * static_cast<size_t>(first_sphere), n_new,
              2.0 * fresh_max);
  // Only points within reach of a new sphere can lose a pair: found from the reference positions
  // (they do not move) instead of testing every list. Each point's reach is that of its list at the
  // last rebuild (masks do not change the layout), computed at the first cut after it: scenes
  // without fracture never pay for it.
  if (reach_stale_) {
    reach_.resize(n_points_);
    double reach_max = 0.0;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : reach_max)
#endif
    for (int p = 0; p < n_points_; ++p) {
      reach_[p] = longest_reference_pair(&point_X0_[3 * static_cast<size_t>(p)], &indices_[offsets_[p]],
                                         offsets_[p + 1] - offsets_[p]);
      reach_max = std::max(reach_max, reach_[p]);
    }
    if (reach_max != reach_max_) point_grid_stale_ = true;
    reach_max_ = reach_max;
    reach_stale_ = false;
  }
  if (point_grid_stale_) {
    point_grid_X0_.build(point_X0_.data(), n_points_, std::max(reach_max_, 1e-12));
    point_grid_stale_ = false;
  }
  point_mark_.resize(n_points_, 0);
  // While a crack runs, a step's new spheres are looked up by both threads (serial, this search was
  // 0.9 % of the cracked step's samples with the other thread waiting): the thread that marks a point
  // first lists it, so every point near a new sphere is listed once whichever thread found it.
  // The work is shared by rows of cells, not by spheres: a step fails one to a few points, and with
  // a sphere per thread one thread searched alone (0.4 % of the cracked step with the other waiting).
  std::vector<int> near_points;
  sphere_rows_.clear();
  for (int s = first_sphere; s < n_spheres(); ++s)
    point_grid_X0_.for_each_row_within(&sphere_centre_[3 * static_cast<size_t>(s)], reach_max_ + sphere_radius_[s],
                                       [&](long row, int k_lo, int k_hi) { sphere_rows_.push_back({s, k_lo, k_hi, row}); });
  const int n_rows = static_cast<int>(sphere_rows_.size());
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n_rows >= 2 && n_points_ >= parallel_thresholds.heavy)
#endif
  {
    std::vector<int> found;
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(dynamic, 1) nowait
#endif
    for (int i = 0; i < n_rows; ++i) {
      const SphereRow& r = sphere_rows_[i];
      point_grid_X0_.for_each_within_row(&sphere_centre_[3 * static_cast<size_t>(r.sphere)],
                                         reach_max_ + sphere_radius_[r.sphere], r.row, r.k_lo, r.k_hi,
                                         [&](int p, double) {
                                           std::uint8_t was;
#ifdef OTM_HAVE_OPENMP
#pragma omp atomic capture
#endif
                                           {
                                             was = point_mark_[p];
                                             point_mark_[p] = 1;
                                           }
                                           if (!was) found.push_back(p);
                                         });
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    near_points.insert(near_points.end(), found.begin(), found.end());
  }
  // In the order the threads found them: the masking below does not depend on it, and only the
  // points that lost a pair are sorted at the end (they are fewer). While a crack runs, thousands of
  // points are near the new spheres at a step, and putting them in order first (a sort, or a scan of
  // every point's mark) was the longest serial piece of the cracked step after the sphere grid's
  // rebuild.
  const int n_near = static_cast<int>(near_points.size());
  // Blocked pairs are masked in place: the lists keep their layout, so whatever was built on it
  // (shape-function storage, the node -> entry transpose) stays valid. In chunks: only the points
  // whose reach meets a new sphere test their pairs, and they lie together in the list (static
  // shares left one thread most of them).
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n_near >= 256)
#endif
  {
    std::vector<int> near, pruned;
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(dynamic, 32) nowait
#endif
    for (int i = 0; i < n_near; ++i) {
      const int p = near_points[i];
      point_mark_[p] = 0;
      const double* Xp = &point_X0_[3 * static_cast<size_t>(p)];
      const int b = offsets_[p], e = offsets_[p + 1];
      near.clear();
      // reach_[p] bounds the reference length of every pair of p (masked or not): the spheres
      // found include all that can cut one.
      fresh.for_each_within(Xp, reach_[p] + fresh_max, [&](int s, double) { near.push_back(s + first_sphere); });
      if (near.empty()) continue;
      bool cut = false;
      for (int s = b; s < e; ++s) {
        if (blocked_[s]) continue;
        const double* Xj = &node_X0_[3 * static_cast<size_t>(indices_[s])];
        for (int q : near) {
          if (sphere_cuts(Xj, Xp, &sphere_centre_[3 * static_cast<size_t>(q)], sphere_radius_[q])) {
            blocked_[s] = 1;
            cut = true;
            break;
          }
        }
      }
      if (cut) pruned.push_back(p);
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    pruned_points_.insert(pruned_points_.end(), pruned.begin(), pruned.end());
  }
  std::sort(pruned_points_.begin(), pruned_points_.end());
  if (!pruned_points_.empty()) any_blocked_ = true;
}

bool SupportLists::update(const double* node_x, const double* point_x, const double* radius,
                          double skin, bool force) {
  if (!reference_set_) throw_invalid("SupportLists::update: set_reference was not called");
  if (!(skin >= 0.0) || !std::isfinite(skin)) {
    throw_invalid("SupportLists::update: skin = " + std::to_string(skin) +
                  ", expected a finite value >= 0");
  }
  // This check and the motion check below are a few flops per item and run at every step: a team
  // from parallel_thresholds.cheap items, as the other cheap loops (until session 31 from 2,000,000
  // entries, after a loaded machine's fork/joins had cost 13-15 ms per step; the paper's half model
  // then spent 0.12-0.17 ms of each step here on one thread while the other waited). A bad radius is
  // named afterwards, the first in index order, as a serial scan would.
  const bool threaded = n_points_ >= parallel_thresholds.cheap;
  bool radii_valid = true;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(&& : radii_valid) if (threaded)
#endif
  for (int p = 0; p < n_points_; ++p) radii_valid = radii_valid && radius[p] >= 0.0 && std::isfinite(radius[p]);
  if (!radii_valid)
    for (int p = 0; p < n_points_; ++p)
      if (!(radius[p] >= 0.0) || !std::isfinite(radius[p]))
        throw_invalid("SupportLists::update: radius[" + std::to_string(p) + "] = " + std::to_string(radius[p]) +
                      ", expected a finite value >= 0");
  bool need = force || dirty_;
  if (!need) {
    double dp2 = 0.0, growth = 0.0;
    const int nn = n_nodes_, np = n_points_;
    const double* pb = point_x_build_.data();
    const double* rb = radius_build_.data();
    bool nodes_finite = true;
    const double dn2 = largest_displacement2(node_x, node_x_build_.data(), nn, threaded, &nodes_finite);
    int bad = nodes_finite ? 0 : 1;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : dp2, growth) reduction(| : bad) if (threaded)
#endif
    for (int p = 0; p < np; ++p) {
      const double d0 = point_x[3 * p] - pb[3 * p], d1 = point_x[3 * p + 1] - pb[3 * p + 1],
                   d2 = point_x[3 * p + 2] - pb[3 * p + 2];
      const double dd = d0 * d0 + d1 * d1 + d2 * d2;
      if (!std::isfinite(dd)) bad |= 1;
      if (dd > dp2) dp2 = dd;
      const double g = radius[p] - rb[p];
      if (g > growth) growth = g;
    }
    // Non-finite positions: fall through to the rebuild, whose grid names the culprit.
    last_motion_ = std::sqrt(dn2) + std::sqrt(dp2) + growth;
    need = bad != 0 || !(last_motion_ <= skin_build_);
    // The bound charges the fastest node to every pair. Next to a crack a few nodes left with a
    // sliver of mass outrun all the others (3-4x the fastest point at 0.5 ms in the paper beam)
    // and would force a rebuild every few steps: their pairs are tested one by one instead.
    if (need && bad == 0) {
      const double point_motion = std::sqrt(dp2) + growth;
      need = !fast_nodes_keep_lists(node_x, point_x, radius, skin_build_ - point_motion, point_motion);
      if (!need) ++fast_node_checks_;
    }
  } else {
    last_motion_ = 0.0;
  }
  if (!need) return false;
  rebuild(node_x, point_x, radius, skin);
  return true;
}

void SupportLists::refresh_sphere_grid() {
  // Called by the fast-node check's threads too: one builds the grid, the others wait for it. The
  // flag is only written inside the critical section, after the grid is complete.
  int stale;
#ifdef OTM_HAVE_OPENMP
#pragma omp atomic read seq_cst
#endif
  stale = sphere_grid_stale_;
  if (!stale) return;
#ifdef OTM_HAVE_OPENMP
#pragma omp critical(otm_sphere_grid)
#endif
  if (sphere_grid_stale_) {
    sphere_grid_.build(sphere_centre_.data(), n_spheres(), 2.0 * sphere_radius_max_);
#ifdef OTM_HAVE_OPENMP
#pragma omp atomic write seq_cst
#endif
    sphere_grid_stale_ = 0;
  }
}

bool SupportLists::pair_blocked(int p, int a) {
  // As a rebuild tests a pair, with every rect and the spheres that can reach the segment.
  refresh_sphere_grid();
  const double* Xp = &point_X0_[3 * static_cast<size_t>(p)];
  const double* Xa = &node_X0_[3 * static_cast<size_t>(a)];
  std::vector<int> rect_ids(rects_.size()), sphere_ids;
  std::iota(rect_ids.begin(), rect_ids.end(), 0);
  if (!sphere_radius_.empty())
    sphere_grid_.for_each_within(Xp, longest_reference_pair(Xp, &a, 1) + sphere_radius_max_,
                                 [&](int s, double) { sphere_ids.push_back(s); });
  return blocked_by(Xa, Xp, rect_ids, sphere_ids);
}

void SupportLists::build_radius_classes() {
  double smallest = std::numeric_limits<double>::infinity();
  for (double r : radius_build_)
    if (r > 0.0) smallest = std::min(smallest, r);
  std::vector<int> point_class(n_points_, 0);
  int n_classes = 1;
  for (int p = 0; p < n_points_; ++p) {
    const double r = radius_build_[p];
    int k = 0;
    while (r >= smallest * std::ldexp(1.0, k + 1)) ++k;  // (0 and an empty set: class 0)
    point_class[p] = k;
    n_classes = std::max(n_classes, k + 1);
  }
  radius_classes_build_.assign(n_classes, RadiusClass{});
  for (int p = 0; p < n_points_; ++p) {
    RadiusClass& cls = radius_classes_build_[point_class[p]];
    cls.points.push_back(p);
    cls.radius_max = std::max(cls.radius_max, radius_build_[p]);
  }
  std::vector<double> x;
  for (RadiusClass& cls : radius_classes_build_) {
    x.resize(3 * cls.points.size());
    for (std::size_t i = 0; i < cls.points.size(); ++i)
      for (int d = 0; d < 3; ++d) x[3 * i + d] = point_x_build_[3 * static_cast<std::size_t>(cls.points[i]) + d];
    cls.grid.build(x.data(), static_cast<int>(cls.points.size()), std::max(cls.radius_max, 1e-12));
  }
  point_grid_build_stale_ = false;
}

bool SupportLists::fast_nodes_keep_lists(const double* node_x, const double* point_x, const double* radius,
                                         double allowance, double point_motion) {
  // A node that moved at most `allowance` (the skin less the points' motion) cannot have reached a
  // point it is not listed for; the others ("fast") are tested against every point that can now be
  // within its support radius. Many fast nodes: the rebuild is cheaper.
  if (!(allowance > 0.0)) return false;
  const int limit = std::max(16, n_nodes_ / 256);
  fast_nodes_.clear();
  const double* xb = node_x_build_.data();
  for (int a = 0; a < n_nodes_; ++a) {
    const double d0 = node_x[3 * a] - xb[3 * a], d1 = node_x[3 * a + 1] - xb[3 * a + 1],
                 d2 = node_x[3 * a + 2] - xb[3 * a + 2];
    if (d0 * d0 + d1 * d1 + d2 * d2 > allowance * allowance) {
      fast_nodes_.push_back(a);
      if (static_cast<int>(fast_nodes_.size()) > limit) return false;
    }
  }
  if (point_grid_build_stale_) build_radius_classes();
  // A point within radius[p] <= radius_build[p] + growth of a node now was within that plus its own
  // motion of it at the build (point_motion holds both): within its class's largest radius plus
  // point_motion.
  const bool have_groups = !node_group_.empty();
  const int n_fast = static_cast<int>(fast_nodes_.size());
  known_blocked_.resize(n_nodes_);
  // The answer is one flag, the same whatever order the nodes are tested in: threads share them
  // (next to a crack each costs a ball search and segment tests against the crack's spheres).
  int lists_kept = 1;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 1) reduction(& : lists_kept) if (n_fast >= 4)
#endif
  for (int i = 0; i < n_fast; ++i) {
    const int a = fast_nodes_[i];
    const double* xa = node_x + 3 * static_cast<size_t>(a);
    bool keep = true;
    // (The order of the tests changes only what known_blocked_ caches before a missing pair ends them.)
    for (const RadiusClass& cls : radius_classes_build_) {
      if (!keep) break;
      cls.grid.for_each_within(xa, cls.radius_max + point_motion, [&](int i, double) {
        const int p = cls.points[i];
        if (!keep || (have_groups && node_group_[a] != point_group_[p])) return;
        const double* xp = point_x + 3 * static_cast<size_t>(p);
        const double d[3] = {xp[0] - xa[0], xp[1] - xa[1], xp[2] - xa[2]};
        if (dot3(d, d) > radius[p] * radius[p]) return;
        if (std::binary_search(indices_.begin() + offsets_[p], indices_.begin() + offsets_[p + 1], a)) return;
        std::vector<int>& known = known_blocked_[a];  // this node is this thread's alone
        const auto at = std::lower_bound(known.begin(), known.end(), p);
        if (at != known.end() && *at == p) return;
        if (!pair_blocked(p, a)) {
          keep = false;  // a pair the lists lack
          return;
        }
        known.insert(at, p);
      });
    }
    if (!keep) lists_kept = 0;
  }
  return lists_kept != 0;
}

void SupportLists::rebuild(const double* node_x, const double* point_x, const double* radius,
                           double skin) {
  for (int p = 0; p < n_points_; ++p) {
    const double* q = point_x + 3 * static_cast<size_t>(p);
    if (!std::isfinite(q[0]) || !std::isfinite(q[1]) || !std::isfinite(q[2])) {
      throw_invalid("SupportLists::update: point " + std::to_string(p) +
                    " has a non-finite current position " + vec3(q));
    }
  }
  double mean_reach = 0.0;
  for (int p = 0; p < n_points_; ++p) mean_reach += radius[p] + skin;
  mean_reach = n_points_ > 0 ? mean_reach / n_points_ : 1.0;
  if (!(mean_reach > 0.0)) mean_reach = 1.0;
  // Cells of half the typical search radius: a query scans ~5^3 cells, ~3.7x the sphere's
  // volume (27 cells of the full radius would scan ~6.4x).
  try {
    node_grid_.build(node_x, n_nodes_, 0.5 * mean_reach);
  } catch (const std::invalid_argument& e) {
    throw_invalid(std::string("SupportLists::update: ") + e.what() + " (node positions)");
  }

  const int T = max_threads();
  thread_indices_.resize(T);
  thread_counts_.resize(T);
  const bool have_rects = !rects_.empty();
  const bool have_spheres = !sphere_radius_.empty();
  const bool have_groups = !node_group_.empty();
  // The last lists (still in indices_ until the concatenation below) hold every pair's verdict.
  const bool reuse = lists_valid_;
  const std::uint8_t* old_blocked = any_blocked_ ? blocked_.data() : nullptr;
  if (have_rects || have_spheres) blocked_nodes_.resize(n_points_);
  if (have_spheres) refresh_sphere_grid();
  int used_threads = 1;

#ifdef OTM_HAVE_OPENMP
#pragma omp parallel num_threads(T)
#endif
  {
#ifdef OTM_HAVE_OPENMP
    const int t = omp_get_thread_num();
    const int nt = omp_get_num_threads();
#pragma omp single
    used_threads = nt;
#else
    const int t = 0;
    const int nt = 1;
#endif
    int begin, end;
    block_range(n_points_, t, nt, begin, end);
    std::vector<int>& out = thread_indices_[t];
    std::vector<int>& counts = thread_counts_[t];
    out.clear();
    counts.assign(end - begin, 0);
    std::vector<int> cand, near_rects, near_spheres, blocked_now, merged;
    enum Verdict : std::uint8_t { unknown, kept, blocked };
    std::vector<std::uint8_t> status;
    for (int p = begin; p < end; ++p) {
      cand.clear();
      const double reach = radius[p] + skin;
      if (have_groups) {
        // Another body's nodes never support this point, however close they come (contact).
        const int g = point_group_[p];
        node_grid_.for_each_within(point_x + 3 * static_cast<size_t>(p), reach, [&](int j, double) {
          if (node_group_[j] == g) cand.push_back(j);
        });
      } else {
        node_grid_.for_each_within(point_x + 3 * static_cast<size_t>(p), reach,
                                   [&](int j, double) { cand.push_back(j); });
      }
      std::sort(cand.begin(), cand.end());
      if ((have_rects || have_spheres) && !cand.empty()) {
        // Blockers live in the reference configuration, so a pair that was in the last lists keeps
        // its verdict (masked: blocked by a sphere added since; not masked: blocked by none); only
        // the nodes new to the list are tested (the lists are sorted: one merge walk).
        status.assign(cand.size(), unknown);
        std::size_t n_unknown = cand.size();
        if (reuse) {
          n_unknown = 0;
          int k = offsets_[p];
          const int k_end = offsets_[p + 1];
          for (std::size_t c = 0; c < cand.size(); ++c) {
            while (k < k_end && indices_[k] < cand[c]) ++k;
            if (k < k_end && indices_[k] == cand[c])
              status[c] = (old_blocked && old_blocked[k]) ? blocked : kept;
            else
              ++n_unknown;
          }
        }
        // Pairs found blocked before (left out of the last lists) keep their verdict too.
        std::vector<int>& known = blocked_nodes_[p];
        if (n_unknown > 0 && !known.empty()) {
          for (std::size_t c = 0; c < cand.size(); ++c)
            if (status[c] == unknown && std::binary_search(known.begin(), known.end(), cand[c])) {
              status[c] = blocked;
              --n_unknown;
            }
        }
        if (n_unknown > 0) {
          const double* Xp = &point_X0_[3 * static_cast<size_t>(p)];
          const double lmax = longest_reference_pair(Xp, cand.data(), static_cast<int>(cand.size()));
          // Only blockers that can meet a segment of length <= lmax from Xp are tested.
          near_rects.clear();
          for (size_t k = 0; k < rects_.size(); ++k) {
            const double* c = rects_[k].centre;
            const double d[3] = {c[0] - Xp[0], c[1] - Xp[1], c[2] - Xp[2]};
            const double reach_k = lmax + rect_reach_[k];
            if (dot3(d, d) <= reach_k * reach_k) near_rects.push_back(static_cast<int>(k));
          }
          near_spheres.clear();
          if (have_spheres) {
            sphere_grid_.for_each_within(Xp, lmax + sphere_radius_max_,
                                         [&](int s, double) { near_spheres.push_back(s); });
          }
          for (size_t c = 0; c < cand.size(); ++c) {
            if (status[c] != unknown) continue;
            const double* Xj = &node_X0_[3 * static_cast<size_t>(cand[c])];
            status[c] = blocked_by(Xj, Xp, near_rects, near_spheres) ? blocked : kept;
          }
        }
        // Remember this point's blocked pairs (the ones just tested and those masked since the last
        // rebuild), then leave them out of its list.
        blocked_now.clear();
        for (size_t c = 0; c < cand.size(); ++c)
          if (status[c] == blocked) blocked_now.push_back(cand[c]);
        merged.clear();
        std::set_union(known.begin(), known.end(), blocked_now.begin(), blocked_now.end(), std::back_inserter(merged));
        known.swap(merged);
        size_t keep = 0;
        for (size_t c = 0; c < cand.size(); ++c)
          if (status[c] != blocked) cand[keep++] = cand[c];
        cand.resize(keep);
      }
      counts[p - begin] = static_cast<int>(cand.size());
      out.insert(out.end(), cand.begin(), cand.end());
    }
  }

  // Concatenate in thread (= point) order.
  previous_offsets_.swap(offsets_);
  offsets_.assign(n_points_ + 1, 0);
  long total = 0;
  int max_count = 0;
  for (int t = 0; t < used_threads; ++t) {
    int begin, end;
    block_range(n_points_, t, used_threads, begin, end);
    for (int p = begin; p < end; ++p) {
      const int c = thread_counts_[t][p - begin];
      max_count = std::max(max_count, c);
      total += c;
      if (total > std::numeric_limits<int>::max()) {
        throw std::length_error("SupportLists::update: more than " + std::to_string(total - 1) +
                                " support pairs overflow the int offsets");
      }
      offsets_[p + 1] = static_cast<int>(total);
    }
  }
  indices_.resize(total);
  for (int t = 0; t < used_threads; ++t) {
    int begin, end;
    block_range(n_points_, t, used_threads, begin, end);
    if (begin < end) {
      std::copy(thread_indices_[t].begin(), thread_indices_[t].end(),
                indices_.begin() + offsets_[begin]);
    }
  }
  max_count_ = max_count;
  blocked_.assign(indices_.size(), 0);
  any_blocked_ = false;
  reach_stale_ = true;
  lists_valid_ = true;
  node_x_build_.assign(node_x, node_x + 3 * static_cast<size_t>(n_nodes_));
  point_x_build_.assign(point_x, point_x + 3 * static_cast<size_t>(n_points_));
  radius_build_.assign(radius, radius + n_points_);
  skin_build_ = skin;
  point_grid_build_stale_ = true;
  dirty_ = false;
  ++rebuilds_;
}

}  // namespace otm
