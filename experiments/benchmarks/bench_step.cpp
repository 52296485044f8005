// Step benchmark of the C++ kernel alone (no Python): an elastic bar of Kuhn tetrahedra (material
// points at the centroids, as discretise/box.py builds it) falling at 1 m/s onto a rigid plane, timed
// by phase with Simulation::timers(). A benchmark, never a test: it prints, it asserts nothing.
//
// Phases are medians over the repeats, like the step time.
//
//   bench_step [--points 80000[,160000,...]] [--steps 8] [--threads 2] [--repeat 3]
//              [--order lex|morton|hilbert|random] [--gamma 3] [--tol 1e-4] [--skin 0.1]
//              [--fracture G_c]
//
// --fracture G_c (J/m^2, default 0 = off) makes the bar's material erode (Eq. 9, epsilon 2 h, C = 5) and
// fails a band of points one cell thick at mid-length before the run, so that the paths a cracked
// body takes (erosion pass, isolation check, the Gershgorin time-step bound) are timed too.
//
// --order permutes nodes and points of the lattice before the Simulation sees them: `lex` is the
// order discretise/box.py produces (x-major lattice order), `random` a shuffle (the worst case, what
// an unordered mesher output looks like to the caches), `morton` / `hilbert` the space-filling-curve
// orders of src/otmfrac/discretise/ordering.py (same keys: 21 bits per axis over the bounding box).
//
// Beside every run a fixed reference kernel (a streaming 3x3 matrix product over an array as large as
// the point set, repeated) is timed, so that `ratio` = step time / reference time cancels most of the
// machine's load: compare ratios between builds, raw milliseconds only within one command. `cpu` is the
// process's CPU time (user + system, all threads) per step: on a machine shared with other jobs it
// does not count the time the scheduler gave them, so on one thread it is the steadier A/B measure.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

#include "otm/solver.hpp"

namespace {

using Clock = std::chrono::steady_clock;

struct Lattice {
  std::vector<double> node_x, node_h, point_x, point_volume, point_h;
  std::vector<int> point_material;
  int n_nodes = 0, n_points = 0;
};

// The six Kuhn tetrahedra of the unit cube share its main diagonal; tetrahedron (a, b, c) walks
// 0 -> e_a -> e_a + e_b -> (1, 1, 1). Only centroids are needed here, so orientation does not matter.
Lattice build_bar(int nx, int ny, int nz, double h) {
  Lattice L;
  const int sx = (ny + 1) * (nz + 1), sy = nz + 1;
  L.n_nodes = (nx + 1) * (ny + 1) * (nz + 1);
  L.node_x.resize(3 * static_cast<std::size_t>(L.n_nodes));
  for (int i = 0; i <= nx; ++i)
    for (int j = 0; j <= ny; ++j)
      for (int k = 0; k <= nz; ++k) {
        const std::size_t a = static_cast<std::size_t>(i) * sx + j * sy + k;
        L.node_x[3 * a] = i * h;
        L.node_x[3 * a + 1] = j * h;
        L.node_x[3 * a + 2] = k * h;
      }
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  L.n_points = 6 * nx * ny * nz;
  L.point_x.reserve(3 * static_cast<std::size_t>(L.n_points));
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k)
        for (const auto& perm : perms) {
          int c[3] = {0, 0, 0};
          double sum[3] = {0, 0, 0};
          for (int v = 0; v < 4; ++v) {
            if (v > 0) c[perm[v - 1]] = 1;
            for (int d = 0; d < 3; ++d) sum[d] += c[d];
          }
          L.point_x.push_back((i + 0.25 * sum[0]) * h);
          L.point_x.push_back((j + 0.25 * sum[1]) * h);
          L.point_x.push_back((k + 0.25 * sum[2]) * h);
        }
  L.node_h.assign(L.n_nodes, h);
  L.point_h.assign(L.n_points, h);
  L.point_volume.assign(L.n_points, h * h * h / 6.0);
  L.point_material.assign(L.n_points, 0);
  return L;
}

// 21-bit integer coordinates over the bounding box, as ordering.py computes them.
void quantise(const std::vector<double>& x, std::vector<std::uint32_t>& q) {
  const std::size_t n = x.size() / 3;
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d) {
      lo[d] = std::min(lo[d], x[3 * i + d]);
      hi[d] = std::max(hi[d], x[3 * i + d]);
    }
  const double span = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1e-300});
  const double scale = ((1u << 21) - 1) / span;  // one scale for all axes: the curve keeps aspect
  q.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d)
      q[3 * i + d] = static_cast<std::uint32_t>(std::floor((x[3 * i + d] - lo[d]) * scale));
}

std::uint64_t spread3(std::uint32_t v) {
  std::uint64_t x = v & 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

std::uint64_t morton_key(const std::uint32_t* c) {
  return spread3(c[0]) << 2 | spread3(c[1]) << 1 | spread3(c[2]);
}

// Skilling's transform (AIP Conf. Proc. 707, 2004) of the coordinates to the Hilbert index's
// transposed form, whose bits interleaved like a Morton key give the Hilbert key.
std::uint64_t hilbert_key(const std::uint32_t* c) {
  std::uint32_t X[3] = {c[0], c[1], c[2]};
  const std::uint32_t M = 1u << 20;
  for (std::uint32_t Q = M; Q > 1; Q >>= 1) {
    const std::uint32_t P = Q - 1;
    for (int i = 0; i < 3; ++i) {
      if (X[i] & Q) {
        X[0] ^= P;
      } else {
        const std::uint32_t t = (X[0] ^ X[i]) & P;
        X[0] ^= t;
        X[i] ^= t;
      }
    }
  }
  for (int i = 1; i < 3; ++i) X[i] ^= X[i - 1];
  std::uint32_t t = 0;
  for (std::uint32_t Q = M; Q > 1; Q >>= 1)
    if (X[2] & Q) t ^= Q - 1;
  for (int i = 0; i < 3; ++i) X[i] ^= t;
  return morton_key(X);
}

std::vector<int> order_of(const std::vector<double>& x, const std::string& how, unsigned seed) {
  const int n = static_cast<int>(x.size() / 3);
  std::vector<int> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  if (how == "lex") return perm;
  if (how == "random") {
    std::mt19937 rng(seed);
    std::shuffle(perm.begin(), perm.end(), rng);
    return perm;
  }
  std::vector<std::uint32_t> q;
  quantise(x, q);
  std::vector<std::uint64_t> key(n);
  for (int i = 0; i < n; ++i) key[i] = how == "morton" ? morton_key(&q[3 * i]) : hilbert_key(&q[3 * i]);
  std::stable_sort(perm.begin(), perm.end(), [&](int a, int b) { return key[a] < key[b]; });
  return perm;
}

template <class T>
std::vector<T> permute(const std::vector<T>& v, const std::vector<int>& perm, int width) {
  std::vector<T> out(v.size());
  for (std::size_t i = 0; i < perm.size(); ++i)
    for (int d = 0; d < width; ++d) out[width * i + d] = v[width * static_cast<std::size_t>(perm[i]) + d];
  return out;
}

void apply_order(Lattice& L, const std::string& how) {
  if (how != "lex" && how != "random" && how != "morton" && how != "hilbert")
    throw std::invalid_argument("--order: got '" + how + "'; expected lex, morton, hilbert or random");
  const std::vector<int> pn = order_of(L.node_x, how, 1);
  const std::vector<int> pp = order_of(L.point_x, how, 2);
  L.node_x = permute(L.node_x, pn, 3);
  L.node_h = permute(L.node_h, pn, 1);
  L.point_x = permute(L.point_x, pp, 3);
  L.point_h = permute(L.point_h, pp, 1);
  L.point_volume = permute(L.point_volume, pp, 1);
}

// Fixed workload: 20 passes of a 3x3 matrix product over n matrices (streams ~ the point state).
double reference_kernel(int n) {
  std::vector<double> a(9 * static_cast<std::size_t>(n));
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = 0.5 + 0.25 * std::sin(0.37 * static_cast<double>(i));
  const auto t0 = Clock::now();
  for (int rep = 0; rep < 20; ++rep) {
    for (int p = 0; p < n; ++p) {
      double* m = &a[9 * static_cast<std::size_t>(p)];
      double r[9];
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r[3 * i + j] = 0.5 * (m[3 * i] * m[j] + m[3 * i + 1] * m[3 + j] + m[3 * i + 2] * m[6 + j]);
      for (int i = 0; i < 9; ++i) m[i] = r[i];
    }
  }
  const double sec = std::chrono::duration<double>(Clock::now() - t0).count();
  volatile double sink = a[0];
  (void)sink;
  return sec;
}

// FNV-1a over the bytes of an array: two builds whose runs give the same hash gave bitwise the
// same state (the check that a performance change left the results alone).
std::uint64_t fnv1a(const double* x, std::size_t n, std::uint64_t h = 1469598103934665603ULL) {
  const unsigned char* b = reinterpret_cast<const unsigned char*>(x);
  for (std::size_t i = 0; i < n * sizeof(double); ++i) h = (h ^ b[i]) * 1099511628211ULL;
  return h;
}

double cpu_seconds() {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + ru.ru_stime.tv_sec + 1e-6 * (ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

std::vector<long> parse_list(const std::string& s, const char* key) {
  std::vector<long> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (end == item.c_str() || *end != '\0' || v <= 0)
      throw std::invalid_argument(std::string(key) + ": got '" + item + "'; expected positive integers, comma separated");
    out.push_back(v);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<long> sizes = {80000};
  int steps = 8, threads = 2, repeat = 3;
  std::string order = "lex";
  double gamma = 3.0, tol = 1e-4, skin = 0.1, fracture = 0.0;  // the scene defaults; skin = the runner's SKIN_FRACTION
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (i + 1 >= argc) throw std::invalid_argument(a + ": missing value");
      const std::string v = argv[++i];
      if (a == "--points") sizes = parse_list(v, "--points");
      else if (a == "--steps") steps = static_cast<int>(parse_list(v, "--steps").at(0));
      else if (a == "--threads") threads = static_cast<int>(parse_list(v, "--threads").at(0));
      else if (a == "--repeat") repeat = static_cast<int>(parse_list(v, "--repeat").at(0));
      else if (a == "--order") order = v;
      else if (a == "--gamma") gamma = std::stod(v);
      else if (a == "--tol") tol = std::stod(v);
      else if (a == "--skin") skin = std::stod(v);
      else if (a == "--fracture") fracture = std::stod(v);
      else throw std::invalid_argument("unknown option " + a);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_step: %s\n", e.what());
    return 2;
  }
#ifdef OTM_HAVE_OPENMP
  omp_set_num_threads(threads);
#else
  threads = 1;
#endif
  for (long target : sizes) {
    // The bar of step_benchmark.py: 4n x n x n cells of 10 mm, 6 points per cell.
    const int n = std::max(2, static_cast<int>(std::lround(std::cbrt(target / 6.0 / 4.0))));
    const double h = 0.01;
    Lattice L = build_bar(4 * n, n, n, h);
    try {
      apply_order(L, order);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "bench_step: %s\n", e.what());
      return 2;
    }
    std::vector<double> per_step, ratios, cpu_per_step;
    std::array<std::vector<double>, otm::n_phases> phase_runs;  // per repeat; the median is printed
    double newton = 0.0, support = 0.0, init_s = 0.0;
    long rebuilds = 0;
    int n_failed = 0;
    std::uint64_t state_hash = 0;
    for (int r = 0; r < repeat; ++r) {
      otm::Material m;
      m.density = 2368.0;
      m.youngs_modulus = 31e9;
      m.poisson_ratio = 0.2;
      if (fracture > 0.0) {
        m.fracture = true;
        m.fracture_energy = fracture;
        m.epsilon = 2.0 * h;
        m.erosion_constant = 5.0;
      }
      otm::SolverSettings s;
      s.lme.gamma = gamma;
      s.lme.support_tolerance = tol;
      s.skin_fraction = skin;
      otm::Simulation sim(L.node_x.data(), L.node_h.data(), L.n_nodes, L.point_x.data(), L.point_volume.data(),
                          L.point_h.data(), L.point_material.data(), L.n_points, {m}, s);
      std::vector<double> v(3 * static_cast<std::size_t>(L.n_nodes), 0.0);
      for (int a = 0; a < L.n_nodes; ++a) v[3 * a + 2] = -1.0;
      sim.set_node_velocity(v.data());
      otm::RigidBody floor;
      floor.name = "floor";
      floor.shape = otm::RigidShape::plane;
      floor.point = Eigen::Vector3d::Zero();
      floor.direction = Eigen::Vector3d::UnitZ();
      sim.add_rigid(floor);
      otm::Instability err;
      const auto ti = Clock::now();
      if (!sim.initialise(err)) {
        std::fprintf(stderr, "bench_step: initialise failed: %s\n", err.cause.c_str());
        return 1;
      }
      if (fracture > 0.0) {
        const double mid = 0.5 * 4 * n * h;
        std::vector<int> band;
        for (int p = 0; p < L.n_points; ++p)
          if (std::abs(L.point_x[3 * p] - mid) < 0.5 * h) band.push_back(p);
        if (!sim.fail_points(band, err)) {
          std::fprintf(stderr, "bench_step: fail_points failed: %s\n", err.cause.c_str());
          return 1;
        }
      }
      init_s = std::chrono::duration<double>(Clock::now() - ti).count();
      const auto t0 = sim.timers();
      const double cpu0 = cpu_seconds();
      const auto start = Clock::now();
      if (!sim.advance(sim.dt_next() * (steps - 0.5), nullptr, 1000000, err)) {
        std::fprintf(stderr, "bench_step: advance failed: %s\n", err.cause.c_str());
        return 1;
      }
      const double wall = std::chrono::duration<double>(Clock::now() - start).count() / sim.step();
      cpu_per_step.push_back((cpu_seconds() - cpu0) / sim.step());
      const double ref = reference_kernel(L.n_points);
      per_step.push_back(wall);
      ratios.push_back(wall / ref);
      const auto t1 = sim.timers();
      for (int k = 0; k < otm::n_phases; ++k) phase_runs[k].push_back((t1[k] - t0[k]) / sim.step());
      newton = sim.newton_mean();
      support = sim.mean_support_size();
      rebuilds = sim.support_rebuilds();
      n_failed = sim.n_failed();
      state_hash = fnv1a(sim.node_x(), 3 * static_cast<std::size_t>(L.n_nodes));
      state_hash = fnv1a(sim.point_F(), 9 * static_cast<std::size_t>(L.n_points), state_hash);
    }
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    const double ms = median(per_step) * 1e3;
    std::printf("points %d nodes %d threads %d order %s gamma %.2f skin %.2f: %.1f ms/step (runs:", L.n_points,
                L.n_nodes, threads, order.c_str(), gamma, skin, ms);
    for (double t : per_step) std::printf(" %.1f", t * 1e3);
    std::printf("), %.3f us/point/step, cpu %.1f ms/step, ratio %.3f, Newton %.2f/point/step, support %.1f nodes, rebuilds %ld, "
                "failed %d, initialise %.2f s, peak RSS %.0f MB, state hash %016llx\n",
                ms * 1e3 / L.n_points, median(cpu_per_step) * 1e3, median(ratios), newton, support, rebuilds, n_failed, init_s, ru.ru_maxrss / 1024.0,
                static_cast<unsigned long long>(state_hash));
    std::printf("  phases (ms/step):");
    for (int k = 0; k < otm::n_phases; ++k) std::printf(" %s %.1f", otm::phase_names[k], median(phase_runs[k]) * 1e3);
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}
