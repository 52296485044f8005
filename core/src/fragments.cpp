// Union-find over the support lists: every node remembers the first intact point that reaches it,
// and every later point reaching the same node is joined to that one. One pass over the support
// entries, near-linear (path halving and union by size).
#include "otm/fragments.hpp"

#include <numeric>
#include <vector>

namespace otm {

namespace {

int find_root(std::vector<int>& parent, int p) {
  while (parent[p] != p) {
    parent[p] = parent[parent[p]];
    p = parent[p];
  }
  return p;
}

}  // namespace

int count_fragments(const int* begin, const int* end, const int* node, const double* N, const std::int8_t* failed,
                    int n_points, int n_nodes, int* label, int n_stride) {
  std::vector<int> parent(n_points), size(n_points, 1), first_point(n_nodes, -1);
  std::iota(parent.begin(), parent.end(), 0);
  int pieces = 0;
  for (int p = 0; p < n_points; ++p) {
    if (failed[p]) continue;
    ++pieces;
    for (int e = begin[p]; e < end[p]; ++e) {
      if (!(N[static_cast<std::size_t>(n_stride) * e] > 0.0)) continue;
      const int a = node[e];
      if (first_point[a] < 0) {
        first_point[a] = p;
        continue;
      }
      int r = find_root(parent, p), s = find_root(parent, first_point[a]);
      if (r == s) continue;
      if (size[r] < size[s]) std::swap(r, s);
      parent[s] = r;
      size[r] += size[s];
      --pieces;
    }
  }
  if (label) {
    std::vector<int> piece_of_root(n_points, -1);
    int next = 0;
    for (int p = 0; p < n_points; ++p) {
      if (failed[p]) {
        label[p] = -1;
        continue;
      }
      int& piece = piece_of_root[find_root(parent, p)];
      if (piece < 0) piece = next++;
      label[p] = piece;
    }
  }
  return pieces;
}

}  // namespace otm
