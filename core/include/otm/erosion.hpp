#pragma once
// Eigen-erosion (Pandolfi & Ortiz 2012; Pandolfi, Li & Ortiz 2013; Li, Pandolfi & Ortiz 2015),
// Eq. (9) of the seed paper: G_p = C eps / m_p sum_{q in B_eps(x_p)} m_q W_q, with m_p the mass of
// the eps-neighbourhood. W is taken per unit reference volume and the average is mass-weighted, so
// G_p = C eps <w>_p has units of J/m^2 (the paper's "per unit mass" W needs a density factor for the
// printed formula to be an energy per area; the mass-weighted mean of w carries it).
#include <cstdint>
#include <functional>
#include <vector>

#include "otm/neighbours.hpp"

namespace otm {

class EigenErosion {
 public:
  // The neighbour lists hold the candidates within eps + skin of the reference positions, skin = this
  // times the largest eps. Wider lists last longer (a new set is due once a candidate has moved
  // skin / 2) but test more pairs per sum, as (1 + fraction)^3: 1.7 times the ball at 0.2, 1.16 at
  // 0.05. Over the paper's 1 ms the erosion phase took 0.9 of its time at 0.05 and at 0.02 against
  // 0.2: the lists are made only for the few points the bound leaves, so the more frequent sets cost
  // less than the shorter lists save (docs/performance.md "Eighteenth part"). The sums are the same
  // bits at any skin.
  static constexpr double list_skin_fraction = 0.05;

  // candidates: the points that may fail (fracture material, inside the fracture region).
  // epsilon, constant, critical: per candidate. body (per candidate, may be empty): a neighbourhood
  // holds only candidates of the point's own body.
  void configure(std::vector<int> candidates, std::vector<double> epsilon, std::vector<double> constant,
                 std::vector<double> critical, std::vector<int> body = {});
  bool active() const { return !candidates_.empty(); }
  const std::vector<int>& candidates() const { return candidates_; }
  // Decides, from the state given (all points judged on the same state, so the outcome does not
  // depend on their order), which intact candidates fail now. Appends their indices to newly_failed.
  // exempt (may be empty): whether point p may not fail this step (in a contact zone); asked only of
  // the points the bound does not clear, from several threads at once.
  void evaluate(const double* point_x, const double* point_mass, const double* tensile_energy,
                const std::int8_t* failed, const std::function<bool(int)>& exempt, std::vector<int>& newly_failed);
  // The largest G_p / G_c of the last evaluate: exact when some point reached G_c (every point
  // that can is summed exactly), else an upper bound below 1 (points that cannot fail are only
  // bounded, by the largest w near them).
  double last_max_release_rate() const { return max_ratio_; }

 private:
  // Fills near_[i]: the candidates (of i's body) within eps_i + skin of i at the reference positions.
  void build_list(int i);

  std::vector<int> candidates_;
  std::vector<double> epsilon_, constant_, critical_;
  std::vector<int> body_;
  std::vector<double> xc_;  // candidate positions, gathered
  // Neighbour lists (Verlet lists) for the sums: candidate i's is made, in ascending order, the first
  // time i needs a sum after the reference positions xref_ were taken, and serves until some candidate
  // has moved skin_ / 2 from them. Only the points near a crack tip ever need one.
  std::vector<double> xref_;
  CellGrid list_grid_;  // xref_ in cells of the largest eps + skin_
  std::vector<std::vector<int>> near_;
  std::vector<long> near_epoch_;  // the reference (epoch_) near_[i] was made for; -1: none
  // With each list, the mass of the candidates within eps_i - k skin / kMassRadii of i at the
  // reference positions, k = 0 .. kMassRadii (kMassRadii + 1 per candidate, row-major): a lower bound
  // of the mass of i's ball while no candidate has moved more than k skin / (2 kMassRadii) since.
  static constexpr int kMassRadii = 10;
  std::vector<double> near_mass_;
  long epoch_ = 0;
  double skin_ = 0.0;
  CellGrid bound_grid_;  // the per-point bound (cells of the smallest epsilon)
  std::vector<double> cell_max_;  // largest intact w per cell of bound_grid_
  std::vector<double> block_max_;  // cell_max_'s largest over each cell and its (up to) 26 neighbours
  std::vector<double> cell_sum_, block_sum_;  // the same with the sums of m w of the intact candidates
  std::vector<double> cand_mass_, cand_weighted_;  // m and m w (0 failed) per candidate
  double max_epsilon_ = 0.0, min_epsilon_ = 0.0;
  double max_ratio_ = 0.0;
};

}  // namespace otm
