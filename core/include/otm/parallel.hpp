#pragma once
// When a loop is worth an OpenMP team. Loops over fewer items than these run on one thread: a
// fork/join costs microseconds on idle cores but up to a scheduler time slice (milliseconds) when
// another process holds one of them, which made a 2,000-point scene five times slower on two threads
// than on one (docs/performance.md). "Heavy" loops do about a microsecond per item (shape functions,
// stress, the update, the nodal sums, the erosion neighbourhoods), "cheap" ones a few nanoseconds
// (the time-step estimate, the nodal kick, the contact test).
namespace otm {

constexpr int parallel_min_heavy = 8192;
constexpr int parallel_min_cheap = 65536;

}  // namespace otm
