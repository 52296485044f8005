#include "otm/erosion.hpp"

#include <algorithm>
#include <cmath>
#include <exception>

#include "otm/parallel.hpp"

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

namespace otm {

namespace {
// Relative slack of the per-point bound in evaluate (a few hundred ulp).
constexpr double bound_margin = 1e-13;
// Slots of one cell row tested at a time in the neighbourhood sums.
constexpr int kRowChunk = 256;
}  // namespace

void EigenErosion::configure(std::vector<int> candidates, std::vector<double> epsilon,
                             std::vector<double> constant, std::vector<double> critical, std::vector<int> body) {
  candidates_ = std::move(candidates);
  // One body (the usual case): no per-neighbour test.
  body_.clear();
  for (int b : body)
    if (b != body.front()) { body_ = std::move(body); break; }
  epsilon_ = std::move(epsilon);
  constant_ = std::move(constant);
  critical_ = std::move(critical);
  max_epsilon_ = 0.0;
  min_epsilon_ = epsilon_.empty() ? 0.0 : epsilon_.front();
  for (double e : epsilon_) {
    max_epsilon_ = std::max(max_epsilon_, e);
    min_epsilon_ = std::min(min_epsilon_, e);
  }
  xc_.resize(3 * candidates_.size());
  decide_.resize(candidates_.size());
}

void EigenErosion::evaluate(const double* point_x, const double* point_mass, const double* tensile_energy,
                            const std::int8_t* failed, const std::uint8_t* exempt,
                            std::vector<int>& newly_failed) {
  const int n = static_cast<int>(candidates_.size());
  if (n == 0) return;
  // Cheap exit: no neighbourhood average can exceed the largest energy present.
  double w_max = 0.0, ratio_bound = 0.0;
  // A maximum is exact in any order: the bits do not depend on the thread count.
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : w_max) if (n >= parallel_thresholds.heavy)
#endif
  for (int i = 0; i < n; ++i) {
    const int p = candidates_[i];
    if (!failed[p]) w_max = std::max(w_max, tensile_energy[p]);
  }
  for (int i = 0; i < n; ++i) ratio_bound = std::max(ratio_bound, constant_[i] * epsilon_[i] * w_max / critical_[i]);
  max_ratio_ = 0.0;
  if (ratio_bound < 1.0) {
    max_ratio_ = ratio_bound;  // an upper bound only
    return;
  }
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n >= parallel_thresholds.heavy)
#endif
  for (int i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d) xc_[3 * i + d] = point_x[3 * candidates_[i] + d];
  // The two grids (cells of the largest eps for the sums, of the smallest for the bound) are
  // independent counting sorts, each serial: built side by side they cost one instead of two.
  {
    std::exception_ptr failure[2];
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel sections num_threads(2) if (n >= parallel_thresholds.heavy && omp_get_max_threads() > 1)
#endif
    {
#ifdef OTM_HAVE_OPENMP
#pragma omp section
#endif
      {
        try { grid_.build(xc_.data(), n, max_epsilon_); } catch (...) { failure[0] = std::current_exception(); }
      }
#ifdef OTM_HAVE_OPENMP
#pragma omp section
#endif
      {
        try { bound_grid_.build(xc_.data(), n, min_epsilon_); } catch (...) { failure[1] = std::current_exception(); }
      }
    }
    for (const std::exception_ptr& f : failure)
      if (f) std::rethrow_exception(f);
  }
  // Each candidate's mass and m w (0 when failed) in the grid's slot order: the sums below read them
  // in sequence beside the positions instead of through two indirections per neighbour.
  slot_mass_.resize(n);
  slot_weighted_.resize(n);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n >= parallel_thresholds.cheap)
#endif
  for (int s = 0; s < n; ++s) {
    const int q = candidates_[grid_.item(s)];
    slot_mass_[s] = point_mass[q];
    slot_weighted_[s] = failed[q] ? 0.0 : point_mass[q] * tensile_energy[q];
  }
  // The same bound per point: G_p <= C eps max w over the cells its neighbourhood touches. Once a
  // crack runs, the energy is high only about its tip, and most points are cleared by a few cell
  // maxima instead of a sum over the few hundred neighbours that decides nothing. The cells are as
  // small as the smallest neighbourhood (the finest mesh, where the crack runs), so that the box of
  // cells about a point is not much larger than its ball; the sums keep grid_ (their order, and so
  // their bits, stay those of the plain sums).
  const int cells = bound_grid_.cell_count();
  cell_max_.assign(cells, 0.0);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n >= parallel_thresholds.heavy)
#endif
  for (int c = 0; c < cells; ++c) {
    double m = 0.0;
    for (int s = bound_grid_.cell_begin(c); s < bound_grid_.cell_end(c); ++s) {
      const int q = candidates_[bound_grid_.item(s)];
      if (!failed[q]) m = std::max(m, tensile_energy[q]);
    }
    cell_max_[c] = m;
  }
  // A neighbourhood of the smallest eps spans the 3 x 3 x 3 cells about its point's cell: the maximum
  // over each such block, by three passes of a 3-wide running max, replaces 27 reads per point by one.
  // Where the block a point's ball touches is not that one (a larger eps, a ball flush with a cell
  // face) the cells are read one by one as before; either way the bound is the same number.
  const int dims[3] = {bound_grid_.dim(0), bound_grid_.dim(1), bound_grid_.dim(2)};
  block_max_ = cell_max_;
  std::vector<double> line;
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    line.resize(dims[axis]);
    for (int u = 0; u < dims[a1]; ++u)
      for (int v = 0; v < dims[a2]; ++v) {
        int c[3];
        c[a1] = u;
        c[a2] = v;
        for (int w = 0; w < dims[axis]; ++w) {
          c[axis] = w;
          line[w] = block_max_[bound_grid_.cell_index(c[0], c[1], c[2])];
        }
        for (int w = 0; w < dims[axis]; ++w) {
          double m = line[w];
          if (w > 0) m = std::max(m, line[w - 1]);
          if (w + 1 < dims[axis]) m = std::max(m, line[w + 1]);
          c[axis] = w;
          block_max_[bound_grid_.cell_index(c[0], c[1], c[2])] = m;
        }
      }
  }
  double max_ratio = 0.0;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(dynamic, 128) reduction(max : max_ratio) if (n >= parallel_thresholds.heavy)
#endif
  for (int i = 0; i < n; ++i) {
    decide_[i] = 0;
    const int p = candidates_[i];
    if (failed[p] || (exempt && exempt[p])) continue;
    const double eps = epsilon_[i];
    double w_near = 0.0;
    int lo[3], hi[3], centre[3];
    bool one_block = bound_grid_.cell_block(&xc_[3 * i], eps, lo, hi);
    for (int k = 0; k < 3 && one_block; ++k) {
      // The block is the 3-neighbourhood of one cell, clipped to the grid.
      if (hi[k] - lo[k] == 2) centre[k] = lo[k] + 1;
      else if (hi[k] - lo[k] == 1 && lo[k] == 0) centre[k] = 0;
      else if (hi[k] - lo[k] == 1 && hi[k] == dims[k] - 1) centre[k] = hi[k];
      else if (hi[k] == lo[k] && dims[k] == 1) centre[k] = 0;
      else one_block = false;
    }
    if (one_block)
      w_near = block_max_[bound_grid_.cell_index(centre[0], centre[1], centre[2])];
    else
      bound_grid_.for_each_cell_within(&xc_[3 * i], eps, [&](int c) { w_near = std::max(w_near, cell_max_[c]); });
    const double bound = constant_[i] * eps * w_near / critical_[i];
    // The mass-weighted mean can round a few ulp above the largest w it averages: the margin keeps
    // every point that the exact sum could put at 1 (the decisions are those of the full sum).
    if (bound < 1.0 - bound_margin) {
      max_ratio = std::max(max_ratio, bound);
      continue;
    }
    double mass = 0.0, weighted = 0.0;
    const bool by_body = !body_.empty();
    // The neighbours in the order for_each_slot_within gives them (cell rows of the block, slots in
    // order), so the sums are those of that loop bit for bit: each row's distance tests first, in a
    // loop the compiler vectorises over the slot-ordered coordinates, then the slots inside the ball
    // picked without a branch and summed. (The test and the sum in one loop cost a mispredicted
    // branch at every edge of the ball: a neighbourhood is ~200 points among ~1,300 tested.)
    const double q0 = xc_[3 * i], q1 = xc_[3 * i + 1], q2 = xc_[3 * i + 2], r2 = eps * eps;
    const double* X = grid_.slot_coordinates(0);
    const double* Y = grid_.slot_coordinates(1);
    const double* Z = grid_.slot_coordinates(2);
    grid_.for_each_row_within(&xc_[3 * i], eps, [&](int begin, int end) {
      for (int chunk = begin; chunk < end; chunk += kRowChunk) {
        const int m = std::min(kRowChunk, end - chunk);
        double dist2[kRowChunk];
#pragma omp simd
        for (int t = 0; t < m; ++t) {
          const double d0 = X[chunk + t] - q0, d1 = Y[chunk + t] - q1, d2 = Z[chunk + t] - q2;
          dist2[t] = d0 * d0 + d1 * d1 + d2 * d2;
        }
        int hits[kRowChunk];
        int n_hits = 0;
        for (int t = 0; t < m; ++t) {
          hits[n_hits] = chunk + t;
          n_hits += dist2[t] <= r2;
        }
        for (int h = 0; h < n_hits; ++h) {
          const int slot = hits[h];
          if (by_body && body_[grid_.item(slot)] != body_[i]) continue;
          mass += slot_mass_[slot];
          weighted += slot_weighted_[slot];  // + 0 for a failed neighbour: the sum of the intact ones exactly
        }
      }
    });
    const double release_rate = constant_[i] * eps * weighted / mass;
    const double ratio = release_rate / critical_[i];
    max_ratio = std::max(max_ratio, ratio);
    if (ratio >= 1.0) decide_[i] = 1;
  }
  max_ratio_ = max_ratio;
  for (int i = 0; i < n; ++i)
    if (decide_[i]) newly_failed.push_back(candidates_[i]);
}

}  // namespace otm
