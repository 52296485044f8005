#pragma once
// Pieces of a broken body: the connected components of the intact material points, two points
// being connected when some node carries a nonzero shape function at both (they share a node of
// their supports). Failed points carry no stress and link nothing.
#include <cstdint>

namespace otm {

// Point p's support nodes are node[begin[p] .. end[p] - 1], N[n_stride e] the shape function of entry
// e (entries with N = 0 link nothing); failed: nonzero for a failed point. Returns the number of
// pieces; when label is not null, also each point's piece, 0 .. pieces - 1 numbered in the order of
// their first point (-1 for a failed point). A CSR list is begin = offsets, end = offsets + 1.
int count_fragments(const int* begin, const int* end, const int* node, const double* N, const std::int8_t* failed,
                    int n_points, int n_nodes, int* label = nullptr, int n_stride = 1);

}  // namespace otm
