#include "otm/erosion.hpp"

#include <algorithm>
#include <cmath>

#include "otm/parallel.hpp"

namespace otm {

namespace {
// Relative slack of the per-point bound in evaluate (a few hundred ulp).
constexpr double bound_margin = 1e-13;
// Relative slack of the bound by sums (evaluate): its cell sums of m w add up to thousands of terms
// in any order, each sum within n ulp of the exact one; 1e-10 covers a million.
constexpr double sum_bound_margin = 1e-10;
// Neighbours of one list tested at a time in the neighbourhood sums.
constexpr int kListChunk = 256;
// Relative widening of a list's radius, so that rounding cannot drop a pair at distance ~eps + skin.
constexpr double kListRadiusMargin = 1e-12;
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
  skin_ = list_skin_fraction * max_epsilon_;
  xref_.clear();
  near_.assign(candidates_.size(), {});
  near_epoch_.assign(candidates_.size(), -1);
  near_mass_.assign((kMassRadii + 1) * candidates_.size(), 0.0);
  epoch_ = 0;
}

void EigenErosion::build_list(int i) {
  std::vector<int>& near = near_[i];
  near.clear();
  const bool by_body = !body_.empty();
  const double r = (epsilon_[i] + skin_) * (1.0 + kListRadiusMargin);
  double* mass = &near_mass_[(kMassRadii + 1) * static_cast<std::size_t>(i)];
  std::fill(mass, mass + kMassRadii + 1, 0.0);
  const double step = skin_ / kMassRadii;
  list_grid_.for_each_within(&xref_[3 * i], r, [&](int j, double d2) {
    if (by_body && body_[j] != body_[i]) return;
    near.push_back(j);
    // (rounding of d: a neighbour right at a radius may be left out, which only lowers the bound's mass)
    const double d = std::sqrt(d2) * (1.0 + kListRadiusMargin);
    for (int k = 0; k <= kMassRadii && d <= epsilon_[i] - k * step; ++k) mass[k] += cand_mass_[j];
  });
  std::sort(near.begin(), near.end());
  near_epoch_[i] = epoch_;
}

void EigenErosion::evaluate(const double* point_x, const double* point_mass, const double* tensile_energy,
                            const std::int8_t* failed, const std::function<bool(int)>& exempt,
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
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) reduction(max : ratio_bound) if (n >= parallel_thresholds.heavy)
#endif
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
  // The neighbour lists stay valid while no candidate has moved skin / 2 from the reference positions:
  // two points now within eps of each other were then within eps + skin. Past that, a new reference.
  const bool have_reference = xref_.size() == xc_.size();
  // (A non-finite position is named by the bound's grid below.)
  const double moved2 =
      have_reference ? largest_displacement2(xc_.data(), xref_.data(), n, n >= parallel_thresholds.heavy) : 0.0;
  const bool new_reference = !have_reference || 4.0 * moved2 > skin_ * skin_;
  if (new_reference) {
    xref_ = xc_;
    list_grid_.build(xref_.data(), n, max_epsilon_ + skin_);
    ++epoch_;
  }
  // The row of the lists' mass profiles that the bound by sums reads this step (below): the largest
  // radius eps - k skin / kMassRadii that stays inside eps - 2 d, d the largest move since the
  // reference; past the last row (or without a skin) no profile holds, and that bound is not tried.
  const double moved = new_reference ? 0.0 : std::sqrt(moved2);
  const int mass_row = skin_ > 0.0 ? static_cast<int>(std::ceil(2.0 * moved / (skin_ / kMassRadii))) : kMassRadii + 1;
  bound_grid_.assign_cells(xc_.data(), n, min_epsilon_);
  // Each candidate's mass and m w (0 when failed), read by the sums through the lists.
  cand_mass_.resize(n);
  cand_weighted_.resize(n);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel for schedule(static) if (n >= parallel_thresholds.cheap)
#endif
  for (int i = 0; i < n; ++i) {
    const int q = candidates_[i];
    cand_mass_[i] = point_mass[q];
    cand_weighted_[i] = failed[q] ? 0.0 : point_mass[q] * tensile_energy[q];
  }
  // The same bound per point: G_p <= C eps max w over the cells its neighbourhood touches. Once a
  // crack runs, the energy is high only about its tip, and most points are cleared by a few cell
  // maxima instead of a sum over the few hundred neighbours that decides nothing. The cells are as
  // small as the smallest neighbourhood (the finest mesh, where the crack runs), so that the box of
  // cells about a point is not much larger than its ball.
  // Each thread takes the maxima of its points into its own cells, then the largest over the threads:
  // no sort of the points into cells (a serial counting sort had been half a millisecond of every step
  // while the other thread waited), and a maximum is exact in any order.
  const int cells = bound_grid_.cell_count();
  cell_max_.assign(cells, 0.0);
  cell_sum_.assign(cells, 0.0);
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n >= parallel_thresholds.heavy)
#endif
  {
    std::vector<double> local(cells, 0.0), local_sum(cells, 0.0);
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static) nowait
#endif
    for (int i = 0; i < n; ++i) {
      const int q = candidates_[i];
      if (failed[q]) continue;
      const int c = bound_grid_.cell_of(i);
      local[c] = std::max(local[c], tensile_energy[q]);
      local_sum[c] += cand_weighted_[i];
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    for (int c = 0; c < cells; ++c) {
      cell_max_[c] = std::max(cell_max_[c], local[c]);
      cell_sum_[c] += local_sum[c];  // (in any order: only the bound reads them, with its margin)
    }
  }
  // A neighbourhood of the smallest eps spans the 3 x 3 x 3 cells about its point's cell: the maximum
  // over each such block, by three passes of a 3-wide running max, replaces 27 reads per point by one.
  // Where the block a point's ball touches is not that one (a larger eps, a ball flush with a cell
  // face) the cells are read one by one as before; either way the bound is the same number.
  const int dims[3] = {bound_grid_.dim(0), bound_grid_.dim(1), bound_grid_.dim(2)};
  block_max_ = cell_max_;
  block_sum_ = cell_sum_;
  // Each line along the axis is its own running max (and sum), so the lines of a pass are split among
  // the threads: the same numbers in any split (serial, the passes were 0.5 % of the cracked step
  // while the other thread waited). Some 60 ns per cell over the three passes: a team from heavy / 8
  // cells, for candidates enough to have one at all.
  for (int axis = 0; axis < 3; ++axis) {
    const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n >= parallel_thresholds.heavy && cells >= parallel_thresholds.heavy / 8)
#endif
    {
      std::vector<double> line(dims[axis]), line_sum(dims[axis]);
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(static)
#endif
      for (int u = 0; u < dims[a1]; ++u)
        for (int v = 0; v < dims[a2]; ++v) {
          int c[3];
          c[a1] = u;
          c[a2] = v;
          for (int w = 0; w < dims[axis]; ++w) {
            c[axis] = w;
            line[w] = block_max_[bound_grid_.cell_index(c[0], c[1], c[2])];
            line_sum[w] = block_sum_[bound_grid_.cell_index(c[0], c[1], c[2])];
          }
          for (int w = 0; w < dims[axis]; ++w) {
            double m = line[w], t = line_sum[w];
            if (w > 0) m = std::max(m, line[w - 1]), t += line_sum[w - 1];
            if (w + 1 < dims[axis]) m = std::max(m, line[w + 1]), t += line_sum[w + 1];
            c[axis] = w;
            block_max_[bound_grid_.cell_index(c[0], c[1], c[2])] = m;
            block_sum_[bound_grid_.cell_index(c[0], c[1], c[2])] = t;
          }
        }
    }
  }
  double max_ratio = 0.0;
  // The candidates that fail, listed by each thread and then sorted: a step fails a few of them, and a
  // serial scan of a flag per candidate afterwards was 0.2 % of the cracked step with the other
  // thread waiting.
  const std::size_t failed_before = newly_failed.size();
#ifdef OTM_HAVE_OPENMP
#pragma omp parallel if (n >= parallel_thresholds.heavy)
#endif
  {
    std::vector<int> failing;
#ifdef OTM_HAVE_OPENMP
#pragma omp for schedule(dynamic, 128) reduction(max : max_ratio) nowait
#endif
    for (int i = 0; i < n; ++i) {
      const int p = candidates_[i];
      if (failed[p]) continue;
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
      const int centre_cell = one_block ? bound_grid_.cell_index(centre[0], centre[1], centre[2]) : -1;
      if (one_block)
        w_near = block_max_[centre_cell];
      else
        bound_grid_.for_each_cell_within(&xc_[3 * i], eps, [&](int c) { w_near = std::max(w_near, cell_max_[c]); });
      const double bound = constant_[i] * eps * w_near / critical_[i];
      // The mass-weighted mean can round a few ulp above the largest w it averages: the margin keeps
      // every point that the exact sum could put at 1 (the decisions are those of the full sum).
      // An exempt point counts nowhere; only a bound that would raise the maximum needs the test.
      if (bound < 1.0 - bound_margin) {
        if (bound > max_ratio && !(exempt && exempt(p))) max_ratio = bound;
        continue;
      }
      if (exempt && exempt(p)) continue;
      std::vector<int>& near = near_[i];
      if (near_epoch_[i] != epoch_) build_list(i);
      // Where the largest w nearby does not clear the point, the sum often does: G_p <= C eps (sum of
      // m w over the cells the ball touches) / (mass certainly inside the ball). No candidate has moved
      // more than d since the reference positions, so every one within eps - 2 d of i there is within
      // eps of i now; the list's mass profile gives that mass at the nearest radius below (mass_row). The
      // paper half model's largest w leaves 2,900-7,600 of its 32,000 candidates per step to the exact
      // sums; with this bound the erosion phase took 8.2-8.4 s of the 1 ms against 11.8-12.1 s, the
      // same bits (docs/performance.md "Twentieth part"): the decisions stay the exact sums'
      // (sum_bound_margin), and a point the bound clears would not fail.
      if (mass_row <= kMassRadii) {
        const double inside = near_mass_[(kMassRadii + 1) * static_cast<std::size_t>(i) + mass_row];
        if (inside > 0.0) {
          double around = 0.0;
          if (one_block)
            around = block_sum_[centre_cell];
          else
            bound_grid_.for_each_cell_within(&xc_[3 * i], eps, [&](int c) { around += cell_sum_[c]; });
          const double sum_bound = constant_[i] * eps * around / (inside * critical_[i]);
          if (sum_bound < 1.0 - sum_bound_margin) {
            if (sum_bound > max_ratio) max_ratio = sum_bound;
            continue;
          }
        }
      }
      // The neighbours in ascending candidate order, so that the sums are Eq. (9)'s plain sums in index
      // order whatever the lists, the grids or the threads: each chunk's distance tests first, then the
      // neighbours inside the ball picked without a branch and summed. (The test and the sum in one loop
      // cost a mispredicted branch at every edge of the ball: ~200 neighbours among ~350 listed.)
      double mass = 0.0, weighted = 0.0;
      const double q0 = xc_[3 * i], q1 = xc_[3 * i + 1], q2 = xc_[3 * i + 2], r2 = eps * eps;
      const int listed = static_cast<int>(near.size());
      for (int chunk = 0; chunk < listed; chunk += kListChunk) {
        const int m = std::min(kListChunk, listed - chunk);
        const int* js = near.data() + chunk;
        double dist2[kListChunk];
        for (int t = 0; t < m; ++t) {
          const double* xj = &xc_[3 * static_cast<std::size_t>(js[t])];
          const double d0 = xj[0] - q0, d1 = xj[1] - q1, d2 = xj[2] - q2;
          dist2[t] = d0 * d0 + d1 * d1 + d2 * d2;
        }
        int hits[kListChunk];
        int n_hits = 0;
        for (int t = 0; t < m; ++t) {
          hits[n_hits] = js[t];
          n_hits += dist2[t] <= r2;
        }
        for (int h = 0; h < n_hits; ++h) {
          mass += cand_mass_[hits[h]];
          weighted += cand_weighted_[hits[h]];  // + 0 for a failed neighbour: the sum of the intact ones exactly
        }
      }
      const double release_rate = constant_[i] * eps * weighted / mass;
      const double ratio = release_rate / critical_[i];
      max_ratio = std::max(max_ratio, ratio);
      if (ratio >= 1.0) failing.push_back(p);
    }
#ifdef OTM_HAVE_OPENMP
#pragma omp critical
#endif
    newly_failed.insert(newly_failed.end(), failing.begin(), failing.end());
  }
  // (candidates_ ascend: in point order, as a scan of the candidates lists them)
  std::sort(newly_failed.begin() + failed_before, newly_failed.end());
  max_ratio_ = max_ratio;
}

}  // namespace otm
