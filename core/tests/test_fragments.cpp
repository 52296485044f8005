// Fragment count over hand-made support lists (otm/fragments.hpp), independent of the shape functions.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "otm/fragments.hpp"

namespace {

// A chain of 6 points: point p sees nodes p and p + 1 (7 nodes), so neighbours share one node.
struct Chain {
  std::vector<int> offsets{0, 2, 4, 6, 8, 10, 12};
  std::vector<int> indices{0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6};
  std::vector<double> N = std::vector<double>(12, 0.5);
  std::vector<std::int8_t> failed = std::vector<std::int8_t>(6, 0);
  int count(int* label = nullptr) {
    return otm::count_fragments(offsets.data(), offsets.data() + 1, indices.data(), N.data(), failed.data(), 6, 7, label);
  }
};

}  // namespace

TEST(Fragments, ChainIsOnePieceAndFailedPointsSplitIt) {
  Chain c;
  EXPECT_EQ(c.count(), 1);
  c.failed[2] = 1;  // 0-1 | 3-4-5
  EXPECT_EQ(c.count(), 2);
  c.failed[4] = 1;  // 0-1 | 3 | 5
  std::vector<int> label(6);
  EXPECT_EQ(c.count(label.data()), 3);
  EXPECT_EQ(label, (std::vector<int>{0, 0, -1, 1, -1, 2}));
  for (auto& f : c.failed) f = 1;
  EXPECT_EQ(c.count(), 0);
}

TEST(Fragments, ZeroShapeFunctionDoesNotLink) {
  // A candidate node outside the support radius (N = 0) is no link: points 2 and 3 share only node
  // 3, and point 3's entry for it is 0, so the chain splits there.
  Chain c;
  c.N[6] = 0.0;  // point 3, node 3
  EXPECT_EQ(c.count(), 2);
}

TEST(Fragments, EntriesPastTheEndDoNotLink) {
  // The solver keeps each point's shape functions at the front of its candidate range and passes the
  // ends: point 3's first entry (node 3) lies past its end here, so points 2 and 3 share no node.
  Chain c;
  std::vector<int> end(c.offsets.begin() + 1, c.offsets.end());
  int* label = nullptr;
  EXPECT_EQ(otm::count_fragments(c.offsets.data(), end.data(), c.indices.data(), c.N.data(), c.failed.data(), 6, 7, label), 1);
  c.indices[6] = 4;  // point 3 lists node 4 first, node 3 ...
  c.indices[7] = 3;
  end[3] = c.offsets[3] + 1;  // ... beyond its end
  EXPECT_EQ(otm::count_fragments(c.offsets.data(), end.data(), c.indices.data(), c.N.data(), c.failed.data(), 6, 7, label), 2);
}
