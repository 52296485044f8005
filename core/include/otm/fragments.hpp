#pragma once
// Pieces of a broken body: the connected components of the intact material points, two points
// being connected when some node carries a nonzero shape function at both (they share a node of
// their supports). Failed points carry no stress and link nothing.
#include <cstdint>

namespace otm {

// offsets (n_points + 1) and indices: each point's support nodes; N: the shape function of each
// support entry (0 outside the support radius); failed: nonzero for a failed point. Returns the
// number of pieces; when label is not null, also each point's piece, 0 .. pieces - 1 numbered in
// the order of their first point (-1 for a failed point).
// N of entry e is N[n_stride * e] (the solver keeps N interleaved with grad N).
int count_fragments(const int* offsets, const int* indices, const double* N, const std::int8_t* failed,
                    int n_points, int n_nodes, int* label = nullptr, int n_stride = 1);

}  // namespace otm
