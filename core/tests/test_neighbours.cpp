// Tests of the cell list and the support lists (otm/neighbours.hpp), against brute force.
#include <gtest/gtest.h>

#include <cstdint>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <random>
#include <stdexcept>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "otm/neighbours.hpp"
#include "otm/parallel.hpp"

#ifdef OTM_HAVE_OPENMP
#include <omp.h>
#endif

namespace {

std::vector<double> random_cloud(int n, std::mt19937& rng, double lo = 0.0, double hi = 1.0) {
  std::uniform_real_distribution<double> u(lo, hi);
  std::vector<double> x(3 * n);
  for (double& v : x) v = u(rng);
  return x;
}

double dist2(const double* a, const double* b) {
  const double d0 = a[0] - b[0], d1 = a[1] - b[1], d2 = a[2] - b[2];
  return d0 * d0 + d1 * d1 + d2 * d2;
}

// Brute-force crossing test written independently of the library's: the segment a + t (b - a)
// meets the plane at t in (0, 1) and the meeting point, projected on each unit edge, lies
// within the half length (the test rects have orthogonal edges).
bool brute_crosses(const double* a, const double* b, const otm::Rect& r) {
  const double* e1 = r.half_edge1;
  const double* e2 = r.half_edge2;
  double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                 e1[0] * e2[1] - e1[1] * e2[0]};
  double num = 0.0, den = 0.0;
  for (int k = 0; k < 3; ++k) {
    num += n[k] * (r.centre[k] - a[k]);
    den += n[k] * (b[k] - a[k]);
  }
  if (den == 0.0) return false;
  const double t = num / den;
  if (!(t > 0.0 && t < 1.0)) return false;
  double p[3];
  for (int k = 0; k < 3; ++k) p[k] = a[k] + t * (b[k] - a[k]) - r.centre[k];
  double l1 = 0, l2 = 0, s1 = 0, s2 = 0;
  for (int k = 0; k < 3; ++k) {
    l1 += e1[k] * e1[k];
    l2 += e2[k] * e2[k];
    s1 += p[k] * e1[k];
    s2 += p[k] * e2[k];
  }
  return std::fabs(s1) <= l1 && std::fabs(s2) <= l2;
}

// Brute-force sphere test: sample-free closest point by projection, written as a minimum
// over the clamped parameter.
bool brute_sphere(const double* a, const double* b, const double* c, double r) {
  double ab2 = 0, t = 0;
  for (int k = 0; k < 3; ++k) {
    ab2 += (b[k] - a[k]) * (b[k] - a[k]);
    t += (c[k] - a[k]) * (b[k] - a[k]);
  }
  t = ab2 > 0 ? std::min(1.0, std::max(0.0, t / ab2)) : 0.0;
  double d2 = 0;
  for (int k = 0; k < 3; ++k) {
    const double q = a[k] + t * (b[k] - a[k]) - c[k];
    d2 += q * q;
  }
  return d2 < r * r;
}

struct Scene {
  std::vector<double> X0_nodes, X0_points, radius;
  std::vector<otm::Rect> rects;
  std::vector<double> sphere_c, sphere_r;
};

// The expected list of point p: nodes within reach in the current configuration, not
// blocked in the reference one.
std::vector<int> brute_list(const Scene& sc, const std::vector<double>& x_nodes,
                            const std::vector<double>& x_points, int p, double reach) {
  std::vector<int> out;
  const int n = static_cast<int>(x_nodes.size() / 3);
  for (int j = 0; j < n; ++j) {
    if (dist2(&x_nodes[3 * j], &x_points[3 * p]) > reach * reach) continue;
    const double* A = &sc.X0_nodes[3 * j];
    const double* B = &sc.X0_points[3 * p];
    bool blocked = false;
    for (const auto& r : sc.rects) blocked = blocked || brute_crosses(A, B, r);
    // A sphere does not cut the supports of a point lying inside it (see sphere_cuts).
    for (size_t s = 0; s < sc.sphere_r.size(); ++s)
      blocked = blocked || (dist2(B, &sc.sphere_c[3 * s]) >= sc.sphere_r[s] * sc.sphere_r[s] &&
                            brute_sphere(A, B, &sc.sphere_c[3 * s], sc.sphere_r[s]));
    if (!blocked) out.push_back(j);
  }
  return out;
}

// The pairs of p that support it: its list without the entries a sphere masked.
std::vector<int> list_of(const otm::SupportLists& sl, int p) {
  std::vector<int> out;
  const std::uint8_t* blocked = sl.blocked();
  for (int e = sl.offsets()[p]; e < sl.offsets()[p + 1]; ++e)
    if (!blocked || !blocked[e]) out.push_back(sl.indices()[e]);
  return out;
}

long visible_pairs(const otm::SupportLists& sl) {
  long n = 0;
  for (int p = 0; p < sl.n_points(); ++p) n += static_cast<long>(list_of(sl, p).size());
  return n;
}

TEST(CellGrid, MatchesBruteForce) {
  std::mt19937 rng(1);
  const int n = 3000;
  const std::vector<double> x = random_cloud(n, rng, -0.2, 0.7);
  const std::vector<double> q = random_cloud(300, rng, -0.4, 0.9);  // some queries outside
  for (double cell : {0.03, 0.1, 1e-6}) {  // 1e-6: the cell cap must kick in
    otm::CellGrid g;
    g.build(x.data(), n, cell);
    for (int i = 0; i < 300; ++i) {
      const double r = 0.02 + 0.1 * (i % 7) / 7.0;
      std::vector<int> got, want;
      g.for_each_within(&q[3 * i], r, [&](int j, double d2) {
        got.push_back(j);
        // d2 passed to the callback is the squared distance (same formula: exact match).
        EXPECT_DOUBLE_EQ(d2, dist2(&x[3 * j], &q[3 * i]));
      });
      for (int j = 0; j < n; ++j)
        if (dist2(&x[3 * j], &q[3 * i]) <= r * r) want.push_back(j);
      std::sort(got.begin(), got.end());
      ASSERT_EQ(got, want) << "query " << i << " cell " << cell;
    }
  }
  otm::CellGrid g;
  EXPECT_THROW(g.build(x.data(), n, 0.0), std::invalid_argument);
  std::vector<double> bad = x;
  bad[7] = std::nan("");
  EXPECT_THROW(g.build(bad.data(), n, 0.1), std::invalid_argument);
}

TEST(CellGrid, AssignedCellsAreTheCellsBuildSortsInto) {
  // assign_cells gives the geometry and the cell of each point without sorting: compared with the
  // cells whose slot ranges build() puts each point in, and with the cell block about a point, which
  // must hold that point's own cell. 20,000 points, so that the cell loop runs on the threads too.
  std::mt19937 rng(3);
  const int n = 20000;
  const std::vector<double> x = random_cloud(n, rng, -0.2, 0.7);
  for (double cell : {0.02, 0.1, 1e-6}) {
    otm::CellGrid sorted, assigned;
    sorted.build(x.data(), n, cell);
    assigned.assign_cells(x.data(), n, cell);
    ASSERT_EQ(assigned.cell_count(), sorted.cell_count());
    std::vector<int> cell_of_sorted(n, -1);
    for (int c = 0; c < sorted.cell_count(); ++c)
      for (int s = sorted.cell_begin(c); s < sorted.cell_end(c); ++s) cell_of_sorted[sorted.item(s)] = c;
    for (int i = 0; i < n; ++i) {
      ASSERT_EQ(assigned.cell_of(i), cell_of_sorted[i]) << "point " << i << " cell " << cell;
      int lo[3], hi[3];
      ASSERT_TRUE(assigned.cell_block(&x[3 * i], 0.0, lo, hi));
      const int c = assigned.cell_of(i), d1 = assigned.dim(1), d2 = assigned.dim(2);
      const int own[3] = {c / (d1 * d2), (c / d2) % d1, c % d2};
      for (int k = 0; k < 3; ++k) ASSERT_TRUE(lo[k] <= own[k] && own[k] <= hi[k]) << "point " << i;
    }
  }
  otm::CellGrid g;
  std::vector<double> bad = x;
  bad[7] = std::nan("");
  EXPECT_THROW(g.assign_cells(bad.data(), n, 0.1), std::invalid_argument);
}

// Random cloud, a notch-like rect and some spheres.
Scene make_scene(std::mt19937& rng, int n_nodes, int n_points) {
  Scene sc;
  sc.X0_nodes = random_cloud(n_nodes, rng);
  sc.X0_points = random_cloud(n_points, rng);
  std::uniform_real_distribution<double> u(0.05, 0.09);
  sc.radius.resize(n_points);
  for (double& r : sc.radius) r = u(rng);
  return sc;
}

// The first point with x in (x_lo, x_hi) that lies within 0.3 of the unit box's mid-line in y and
// z (clear of the box's faces), or -1.
int first_point_in_slab(const Scene& sc, double x_lo, double x_hi) {
  const int np = static_cast<int>(sc.X0_points.size() / 3);
  for (int q = 0; q < np; ++q) {
    const double* x = &sc.X0_points[3 * q];
    if (x[0] > x_lo && x[0] < x_hi && std::abs(x[1] - 0.5) < 0.3 && std::abs(x[2] - 0.5) < 0.3) return q;
  }
  return -1;
}

TEST(SupportLists, MatchesBruteForceAndSkinLogic) {
  std::mt19937 rng(2);
  const int nn = 4000, np = 1500;
  Scene sc = make_scene(rng, nn, np);
  const double skin = 0.02;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 1);
  int maxc = 0;
  for (int p = 0; p < np; ++p) {
    // The lists hold exactly the nodes within radius + skin (sorted, as brute force is).
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
    maxc = std::max(maxc, sl.count(p));
  }
  EXPECT_EQ(sl.max_count(), maxc);

  // Motion below skin/2 for both sets (random directions, |d| < 0.45 skin each): no rebuild,
  // and the kept lists still contain every node within radius at the new positions.
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto move = [&](std::vector<double>& x, double amount) {
    for (size_t i = 0; i < x.size() / 3; ++i) {
      double d[3] = {u(rng), u(rng), u(rng)};
      const double len = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) + 1e-300;
      for (int k = 0; k < 3; ++k) x[3 * i + k] += amount * d[k] / len;
    }
  };
  move(xn, 0.45 * skin);
  move(xp, 0.45 * skin);
  EXPECT_FALSE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 1);
  EXPECT_LE(sl.last_motion(), skin);
  for (int p = 0; p < np; ++p) {
    const std::vector<int> have = list_of(sl, p);
    for (int j : brute_list(sc, xn, xp, p, sc.radius[p]))
      ASSERT_TRUE(std::binary_search(have.begin(), have.end(), j)) << "point " << p << " node " << j;
  }
  // A further 0.3 skin of node motion: total > skin: rebuild, lists exact again.
  move(xn, 0.3 * skin);
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 2);
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
  // Growing one radius by more than the skin forces a rebuild too.
  std::vector<double> grown = sc.radius;
  grown[10] += 1.5 * skin;
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), grown.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 3);
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), grown.data(), skin, /*force=*/true));
  EXPECT_EQ(sl.rebuilds(), 4);
}

TEST(SupportLists, GroupsKeepBodiesApartThroughTheSkinLogic) {
  // Two interleaved bodies (group = index parity): each list must be exactly the brute-force list
  // restricted to the point's own group, after the first build, after a no-rebuild move (kept lists
  // still cover every same-group node within radius) and after a rebuild.
  std::mt19937 rng(5);
  const int nn = 3000, np = 1200;
  Scene sc = make_scene(rng, nn, np);
  const double skin = 0.02;
  std::vector<int> ng(nn), pg(np);
  for (int i = 0; i < nn; ++i) ng[i] = i % 2;
  for (int p = 0; p < np; ++p) pg[p] = (p / 3) % 2;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  sl.set_groups(ng, pg);
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  auto own = [&](std::vector<int> all, int p) {
    all.erase(std::remove_if(all.begin(), all.end(), [&](int j) { return ng[j] != pg[p]; }), all.end());
    return all;
  };
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), own(brute_list(sc, xn, xp, p, sc.radius[p] + skin), p)) << "point " << p;
  for (double& v : xn) v += 0.4 * skin / std::sqrt(3.0);
  EXPECT_FALSE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  for (int p = 0; p < np; ++p) {
    const std::vector<int> have = list_of(sl, p);
    for (int j : own(brute_list(sc, xn, xp, p, sc.radius[p]), p))
      ASSERT_TRUE(std::binary_search(have.begin(), have.end(), j)) << "point " << p << " node " << j;
    for (int j : have) ASSERT_EQ(ng[j], pg[p]) << "point " << p << " node " << j;
  }
  for (double& v : xn) v += 0.8 * skin / std::sqrt(3.0);
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), own(brute_list(sc, xn, xp, p, sc.radius[p] + skin), p)) << "point " << p;
  EXPECT_THROW(sl.set_groups(std::vector<int>(nn - 1, 0), pg), std::invalid_argument);
}

TEST(SupportLists, FastNodesAreTestedInsteadOfRebuilding) {
  // A few nodes moving far more than the skin (light nodes at a crack face) break the motion bound;
  // update() then tests their pairs: (1) nodes moved to where no point they lack lies within a
  // support radius keep the lists (no rebuild), and the lists still hold every node within the
  // radius; (2) a node moved onto a point across a notch (the pair is blocked) keeps them too;
  // (3) one moved onto a point it is not listed for forces the rebuild, after which the lists are
  // exact again.
  std::mt19937 rng(9);
  const int nn = 4000, np = 1500;
  Scene sc = make_scene(rng, nn, np);
  sc.rects.push_back({{0.5, 0.5, 0.5}, {0.0, 0.5, 0.0}, {0.0, 0.0, 0.5}});  // the plane x = 0.5
  const double skin = 0.02;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  sl.set_blockers(sc.rects);
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  auto covers = [&]() {
    for (int p = 0; p < np; ++p) {
      const std::vector<int> have = list_of(sl, p);
      for (int j : brute_list(sc, xn, xp, p, sc.radius[p]))
        if (!std::binary_search(have.begin(), have.end(), j)) return false;
    }
    return true;
  };
  // (1) Three nodes pushed 3 skins along +z from above the box top, where no point is near.
  int moved = 0;
  for (int a = 0; a < nn && moved < 3; ++a)
    if (xn[3 * a + 2] > 0.97) {
      xn[3 * a + 2] += 3.0 * skin + 1.0;
      ++moved;
    }
  ASSERT_EQ(moved, 3);
  EXPECT_FALSE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 1);
  EXPECT_EQ(sl.fast_node_checks(), 1);
  EXPECT_TRUE(covers());
  // (2) A node from x < 0.48 put on a point at x > 0.6, every point within reach of which lies across
  // the plane: all its new pairs are blocked, the lists stay valid.
  const int across = first_point_in_slab(sc, 0.6, 0.65);
  int node = -1;
  ASSERT_GE(across, 0);
  for (int a = 0; a < nn && node < 0; ++a)
    if (sc.X0_nodes[3 * a] < 0.48 && std::abs(sc.X0_nodes[3 * a + 1] - sc.X0_points[3 * across + 1]) < 0.05 &&
        std::abs(sc.X0_nodes[3 * a + 2] - sc.X0_points[3 * across + 2]) < 0.05 &&
        std::abs(sc.X0_nodes[3 * a] - sc.X0_points[3 * across]) > sc.radius[across] + skin)
      node = a;
  ASSERT_GE(node, 0);
  for (int k = 0; k < 3; ++k) xn[3 * node + k] = xp[3 * across + k];
  EXPECT_FALSE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 1);
  EXPECT_TRUE(covers());
  // (3) A node from the same side put on a point that does not list it: rebuild.
  int target = -1, stranger = -1;
  for (int p = 0; p < np && target < 0; ++p)
    if (sc.X0_points[3 * p] < 0.4 && sc.X0_points[3 * p + 2] < 0.9) target = p;
  ASSERT_GE(target, 0);
  const std::vector<int> listed = list_of(sl, target);
  for (int a = 0; a < nn && stranger < 0; ++a)
    if (sc.X0_nodes[3 * a] < 0.45 && xn[3 * a + 2] < 1.0 && !std::binary_search(listed.begin(), listed.end(), a))
      stranger = a;
  ASSERT_GE(stranger, 0);
  for (int k = 0; k < 3; ++k) xn[3 * stranger + k] = xp[3 * target + k];
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 2);
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
}

TEST(SupportLists, FastNodesSeeTheSpheresAddedSinceTheLastRebuild) {
  // The grid of the crack's spheres is built only when a pair test reads it, and the fast-node check's
  // threads may be the first to read it after new spheres came. A node moved onto a point whose every
  // pair with it crosses a sphere added after the last rebuild must keep the lists (no rebuild): a
  // check that read a grid without that sphere would find the pairs open and rebuild.
  std::mt19937 rng(9);
  const int nn = 4000, np = 1500;
  Scene sc = make_scene(rng, nn, np);  // support radii 0.05-0.09 in the unit box
  const double skin = 0.02;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  auto add = [&](const double* c, double r) {
    sl.add_sphere_blockers(c, &r, 1);
    sc.sphere_c.insert(sc.sphere_c.end(), c, c + 3);
    sc.sphere_r.push_back(r);
  };
  // A first sphere far from what follows, then a rebuild, which builds the grid with it.
  const double corner[3] = {0.1, 0.1, 0.1};
  add(corner, 0.02);
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin, true));
  // A point p at x in (0.7, 0.75) and a node at x < 0.38 level with it (within 0.02 in y and z); a
  // sphere of radius 0.1 centred at x = 0.5 level with p. Every point within 0.09 of p lies outside
  // it (x > 0.61), and the reference segment from the node to any of them passes within 0.06 of
  // its centre at x = 0.5: the sphere cuts all the node's new pairs.
  const int p = first_point_in_slab(sc, 0.7, 0.75);
  int node = -1;
  ASSERT_GE(p, 0);
  for (int a = 0; a < nn && node < 0; ++a)
    if (sc.X0_nodes[3 * a] < 0.38 && sc.X0_nodes[3 * a] > 0.3 &&
        std::abs(sc.X0_nodes[3 * a + 1] - sc.X0_points[3 * p + 1]) < 0.02 &&
        std::abs(sc.X0_nodes[3 * a + 2] - sc.X0_points[3 * p + 2]) < 0.02)
      node = a;
  ASSERT_GE(node, 0);
  const double centre[3] = {0.5, sc.X0_points[3 * p + 1], sc.X0_points[3 * p + 2]};
  add(centre, 0.1);
  for (int k = 0; k < 3; ++k) xn[3 * node + k] = xp[3 * p + k];
  EXPECT_FALSE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  EXPECT_EQ(sl.rebuilds(), 2);
  EXPECT_EQ(sl.fast_node_checks(), 1);
  // Not vacuous: the node now lies within the support radius of p and of its neighbours, and only
  // the new sphere keeps it out of their lists.
  int near = 0;
  for (int q = 0; q < np; ++q) {
    if (dist2(&xn[3 * node], &xp[3 * q]) > sc.radius[q] * sc.radius[q]) continue;
    ++near;
    EXPECT_TRUE(brute_sphere(&sc.X0_nodes[3 * node], &sc.X0_points[3 * q], centre, 0.1)) << "point " << q;
  }
  EXPECT_GT(near, 0);
  for (int q = 0; q < np; ++q) {
    const std::vector<int> have = list_of(sl, q);
    for (int j : brute_list(sc, xn, xp, q, sc.radius[q]))
      ASSERT_TRUE(std::binary_search(have.begin(), have.end(), j)) << "point " << q << " lacks node " << j;
  }
}

TEST(SupportLists, RectBlockersUseReferencePositions) {
  std::mt19937 rng(3);
  const int nn = 4000, np = 1500;
  Scene sc = make_scene(rng, nn, np);
  // A notch: plane x = 0.5, y in [0.2, 0.8], z in [0, 0.4]; and a tilted rect.
  sc.rects.push_back({{0.5, 0.5, 0.2}, {0.0, 0.3, 0.0}, {0.0, 0.0, 0.2}});
  const double s = std::sqrt(0.5);
  sc.rects.push_back({{0.25, 0.7, 0.7}, {0.1 * s, 0.0, 0.1 * s}, {0.0, 0.15, 0.0}});
  const double skin = 0.01;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  sl.set_blockers(sc.rects);
  // Current positions: a shear of the reference, so current and reference segments differ
  // and only the reference decides visibility.
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  for (size_t i = 0; i < xn.size() / 3; ++i) xn[3 * i] += 0.05 * xn[3 * i + 2];
  for (size_t i = 0; i < xp.size() / 3; ++i) xp[3 * i] += 0.05 * xp[3 * i + 2];
  sl.update(xn.data(), xp.data(), sc.radius.data(), skin);
  long removed = 0;
  for (int p = 0; p < np; ++p) {
    const std::vector<int> want = brute_list(sc, xn, xp, p, sc.radius[p] + skin);
    ASSERT_EQ(list_of(sl, p), want) << "point " << p;
    Scene open = sc;
    open.rects.clear();
    removed += static_cast<long>(brute_list(open, xn, xp, p, sc.radius[p] + skin).size() - want.size());
  }
  // Non-vacuous: the rects cut pairs (estimate: ~1500 x 0.24 m^2 points near the notch,
  // each with ~0.3 node across it within ~0.08 m: ~100; measured 162).
  EXPECT_GT(removed, 50);
  // A second rebuild takes the verdicts of the pairs the first left out (it remembers them) and must
  // give the same lists.
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin, true));
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
  // Changing the blockers makes the next update rebuild, and forgets the verdicts of the old ones:
  // with the notch taken away, the pairs it cut are back.
  sl.set_blockers({sc.rects[1]});
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  Scene tilted_only = sc;
  tilted_only.rects.erase(tilted_only.rects.begin());
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(tilted_only, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
  sl.set_blockers({});
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin));
  otm::Rect flat{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  EXPECT_THROW(sl.set_blockers({flat}), std::invalid_argument);
}

TEST(SupportLists, SphereBlockersPruneAndPersist) {
  std::mt19937 rng(4);
  const int nn = 4000, np = 1500;
  Scene sc = make_scene(rng, nn, np);
  const double skin = 0.01;
  otm::SupportLists sl;
  sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
  std::vector<double> xn = sc.X0_nodes, xp = sc.X0_points;
  sl.update(xn.data(), xp.data(), sc.radius.data(), skin);
  const long before = sl.total_pairs();
  // "Failed points": 40 material points become blockers of radius 0.01-0.02, in two batches.
  std::uniform_real_distribution<double> ur(0.01, 0.02);
  for (int batch = 0; batch < 2; ++batch) {
    std::vector<double> c, r;
    for (int i = 0; i < 20; ++i) {
      const int p = 37 * (i + 20 * batch) + 5;
      c.insert(c.end(), &sc.X0_points[3 * p], &sc.X0_points[3 * p] + 3);
      r.push_back(ur(rng));
    }
    std::vector<std::size_t> size_before(np);
    for (int p = 0; p < np; ++p) size_before[p] = list_of(sl, p).size();
    const long layout_before = sl.total_pairs();
    sl.add_sphere_blockers(c.data(), r.data(), 20);
    sc.sphere_c.insert(sc.sphere_c.end(), c.begin(), c.end());
    sc.sphere_r.insert(sc.sphere_r.end(), r.begin(), r.end());
    EXPECT_EQ(sl.rebuilds(), 1);  // masked in place, no rebuild
    EXPECT_EQ(sl.total_pairs(), layout_before);  // the layout stays
    std::vector<int> shrunk;
    for (int p = 0; p < np; ++p) {
      ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
      if (list_of(sl, p).size() < size_before[p]) shrunk.push_back(p);
    }
    EXPECT_EQ(sl.pruned_points(), shrunk);  // exactly the points that lost a pair
  }
  EXPECT_LT(visible_pairs(sl), before);  // non-vacuous: the spheres cut pairs
  // A point inside a sphere keeps its supports (the sphere is centred on point 5 itself).
  EXPECT_GT(sl.count(5), 0);
  // After a rebuild the spheres still apply.
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin, true));
  EXPECT_EQ(sl.blocked(), nullptr);  // the rebuild leaves blocked pairs out instead of masking them
  EXPECT_EQ(sl.total_pairs(), visible_pairs(sl));
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
  // A rebuild takes the verdicts of pairs it already had from the last lists and tests only the new
  // ones: after a motion that brings new nodes into the lists (and more spheres, masked first) the
  // lists must still be the brute-force ones.
  std::uniform_real_distribution<double> move(-0.02, 0.02);
  for (double& v : xn) v += move(rng);
  for (double& v : xp) v += move(rng);
  std::vector<double> c2, r2;
  for (int i = 0; i < 10; ++i) {
    const int p = 53 * i + 11;
    c2.insert(c2.end(), &sc.X0_points[3 * p], &sc.X0_points[3 * p] + 3);
    r2.push_back(ur(rng));
  }
  sl.add_sphere_blockers(c2.data(), r2.data(), 10);
  sc.sphere_c.insert(sc.sphere_c.end(), c2.begin(), c2.end());
  sc.sphere_r.insert(sc.sphere_r.end(), r2.begin(), r2.end());
  EXPECT_TRUE(sl.update(xn.data(), xp.data(), sc.radius.data(), skin, true));
  for (int p = 0; p < np; ++p)
    ASSERT_EQ(list_of(sl, p), brute_list(sc, xn, xp, p, sc.radius[p] + skin)) << "point " << p;
  const double bad_r = -1.0;
  EXPECT_THROW(sl.add_sphere_blockers(sc.X0_points.data(), &bad_r, 1), std::invalid_argument);
}

TEST(SupportLists, SameListsForAnyThreadCount) {
#ifdef OTM_HAVE_OPENMP
  std::mt19937 rng(5);
  const int nn = 3000, np = 1000;
  Scene sc = make_scene(rng, nn, np);
  std::vector<int> off[2], idx[2];
  const int before = omp_get_max_threads();
  for (int k = 0; k < 2; ++k) {
    omp_set_num_threads(k == 0 ? 1 : 3);
    otm::SupportLists sl;
    sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
    sl.set_blockers({{{0.5, 0.5, 0.5}, {0.0, 0.4, 0.0}, {0.0, 0.0, 0.4}}});
    sl.update(sc.X0_nodes.data(), sc.X0_points.data(), sc.radius.data(), 0.01);
    off[k].assign(sl.offsets(), sl.offsets() + np + 1);
    idx[k].assign(sl.indices(), sl.indices() + sl.total_pairs());
  }
  omp_set_num_threads(before);
  EXPECT_EQ(off[0], off[1]);
  EXPECT_EQ(idx[0], idx[1]);
#else
  GTEST_SKIP() << "built without OpenMP";
#endif
}

TEST(SupportLists, BadInputThrows) {
  otm::SupportLists sl;
  std::vector<double> x(30, 0.5), r(10, 0.1);
  EXPECT_THROW(sl.update(x.data(), x.data(), r.data(), 0.01), std::invalid_argument);
  sl.set_reference(x.data(), 10, x.data(), 10);
  EXPECT_THROW(sl.update(x.data(), x.data(), r.data(), -0.01), std::invalid_argument);
  r[3] = std::nan("");
  EXPECT_THROW(sl.update(x.data(), x.data(), r.data(), 0.01), std::invalid_argument);
  r[3] = 0.1;
  std::vector<double> bad = x;
  bad[4] = std::nan("");
  EXPECT_THROW(sl.update(bad.data(), x.data(), r.data(), 0.01), std::invalid_argument);
  // After a good build, a NaN appearing in the motion is caught too (no silent keep).
  EXPECT_TRUE(sl.update(x.data(), x.data(), r.data(), 0.01));
  EXPECT_THROW(sl.update(bad.data(), x.data(), r.data(), 0.01), std::invalid_argument);
}

// Every loop of these classes on a team however few its items (thresholds 1), restored on exit.
struct AllLoopsParallel {
  otm::ParallelThresholds before = otm::parallel_thresholds;
  AllLoopsParallel() { otm::parallel_thresholds.heavy = otm::parallel_thresholds.cheap = 1; }
  ~AllLoopsParallel() { otm::parallel_thresholds = before; }
};

std::string what_of(const std::function<void()>& call) {
  try {
    call();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(nothing thrown)";
}

TEST(SupportLists, BadInputIsNamedByItsFirstIndexOnAnyThreadCount) {
  // The box of a cell grid and the radius check of the lists run as reductions; the item they name
  // must still be the first bad one in index order (what a serial scan names), whichever thread met
  // which. Two bad items far apart, so that with three threads they fall in different shares.
  const AllLoopsParallel all;
  std::mt19937 rng(8);
  const int n = 3000;
  std::vector<double> x = random_cloud(n, rng);
  x[3 * 2500 + 1] = std::nan("");
  x[3 * 7] = std::numeric_limits<double>::infinity();
  std::vector<double> r(n, 0.05);
  r[2400] = -1.0;
  r[11] = std::nan("");
#ifdef OTM_HAVE_OPENMP
  const int before = omp_get_max_threads();
  for (int threads : {1, 3}) {
    omp_set_num_threads(threads);
#else
  for (int threads : {1}) {
#endif
    otm::CellGrid g;
    const std::string grid = what_of([&] { g.build(x.data(), n, 0.1); });
    EXPECT_NE(grid.find("point 7 has a non-finite position"), std::string::npos) << threads << " threads: " << grid;
    std::vector<double> good = random_cloud(n, rng);
    otm::SupportLists sl;
    sl.set_reference(good.data(), n, good.data(), n);
    const std::string lists = what_of([&] { sl.update(good.data(), good.data(), r.data(), 0.01); });
    EXPECT_NE(lists.find("radius[11] = nan"), std::string::npos) << threads << " threads: " << lists;
  }
#ifdef OTM_HAVE_OPENMP
  omp_set_num_threads(before);
#endif
}

TEST(SupportLists, SpherePruningIsTheSameOnAnyThreadCount) {
  // The search for the points near new spheres runs on a team (each point listed by the thread that
  // marks it first): the masks and the pruned points, in ascending order, must not depend on it.
  const AllLoopsParallel all;
  std::mt19937 rng(9);
  const int nn = 20000, np = 1500;  // about 40 nodes per support
  Scene sc = make_scene(rng, nn, np);
  std::vector<double> c, rad;
  for (int i = 0; i < 30; ++i) {
    const int p = 31 * i + 3;
    c.insert(c.end(), &sc.X0_points[3 * p], &sc.X0_points[3 * p] + 3);
    rad.push_back(0.02 + 0.0005 * i);
  }
  std::vector<std::uint8_t> masks[2];
  std::vector<int> pruned[2];
#ifdef OTM_HAVE_OPENMP
  const int before = omp_get_max_threads();
#endif
  for (int k = 0; k < 2; ++k) {
#ifdef OTM_HAVE_OPENMP
    omp_set_num_threads(k == 0 ? 1 : 3);
#endif
    otm::SupportLists sl;
    sl.set_reference(sc.X0_nodes.data(), nn, sc.X0_points.data(), np);
    sl.update(sc.X0_nodes.data(), sc.X0_points.data(), sc.radius.data(), 0.01);
    sl.add_sphere_blockers(c.data(), rad.data(), 30);
    ASSERT_NE(sl.blocked(), nullptr);
    masks[k].assign(sl.blocked(), sl.blocked() + sl.total_pairs());
    pruned[k] = sl.pruned_points();
  }
#ifdef OTM_HAVE_OPENMP
  omp_set_num_threads(before);
#endif
  EXPECT_GT(pruned[0].size(), 50u);  // non-vacuous: the spheres cut the supports of many points (81)
  EXPECT_TRUE(std::is_sorted(pruned[1].begin(), pruned[1].end()));
  EXPECT_EQ(pruned[0], pruned[1]);
  EXPECT_EQ(masks[0], masks[1]);
}

// Micro-benchmark (not a test): rebuild time at the beam's scale. Run with
//   build/helper-lme/core/otmcore_tests --gtest_also_run_disabled_tests --gtest_filter='*SupportListsBenchmark*'
TEST(SupportListsBenchmark, DISABLED_RebuildTime) {
  // ~27k nodes on a jittered lattice of h = 5 mm filling 0.3 x 0.1 x 0.1 m, and 100k points.
  const double h = 0.005;
  const int nx = 61, ny = 21, nz = 21;
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  std::vector<double> nodes;
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j)
      for (int k = 0; k < nz; ++k) {
        nodes.push_back(h * (i + u(rng)));
        nodes.push_back(h * (j + u(rng)));
        nodes.push_back(h * (k + u(rng)));
      }
  const int nn = static_cast<int>(nodes.size() / 3);
  const int np = 100000;
  std::uniform_real_distribution<double> ux(0, h * (nx - 1)), uy(0, h * (ny - 1)), uz(0, h * (nz - 1));
  std::vector<double> pts(3 * np);
  for (int p = 0; p < np; ++p) {
    pts[3 * p] = ux(rng);
    pts[3 * p + 1] = uy(rng);
    pts[3 * p + 2] = uz(rng);
  }
  // gamma 1.8, tolerance 1e-6: support radius 2.77 h; skin 0.25 h.
  std::vector<double> radius(np, 2.77 * h);
  otm::SupportLists sl;
  sl.set_reference(nodes.data(), nn, pts.data(), np);
  sl.set_blockers({{{0.15, 0.05, 0.02}, {0.0, 0.06, 0.0}, {0.0, 0.0, 0.02}}});
  const int reps = 5;
  const auto t0 = std::chrono::steady_clock::now();
  for (int r = 0; r < reps; ++r) sl.update(nodes.data(), pts.data(), radius.data(), 0.25 * h, true);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / reps;
  const auto t1 = std::chrono::steady_clock::now();
  for (int r = 0; r < reps; ++r) sl.update(nodes.data(), pts.data(), radius.data(), 0.25 * h);
  const double check = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count() / reps;
  std::printf("%d nodes, %d points, mean list %.1f, max %d: rebuild %.1f ms, no-rebuild check %.2f ms\n",
              nn, np, double(sl.total_pairs()) / np, sl.max_count(), 1e3 * sec, 1e3 * check);
}

}  // namespace
