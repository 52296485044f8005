#pragma once
// When a loop is worth an OpenMP team. Loops over fewer items than these run on one thread: a
// fork/join costs microseconds on idle cores but up to a scheduler time slice (milliseconds) when
// another process holds one of them, which made a 2,000-point scene five times slower on two threads
// than on one (docs/performance.md). "Heavy" loops do about a microsecond per item (shape functions,
// stress, the update, the nodal sums, the erosion neighbourhoods) or tens of nanoseconds over every
// point (the spacing bound, the carry fill of the nodal sums, the erosion scans), "cheap" ones a few
// nanoseconds (the time-step estimate, the nodal kick, the contact test). A loop of about a tenth of a
// microsecond per item (the lagged time-step bound's exact point sums) takes heavy / 8. Cheap loops
// took a team from 65,536 items until session 31, which left the paper's half model (8,827 nodes,
// 40,164 points) a dozen serial loops in every step; from 8,192, as heavy ones, the second thread
// waits 8.5-9.5 % of its samples instead of 11.6-11.8 % and the two-thread step is 1-2 % shorter
// (docs/performance.md "Twenty-fourth part"), while a body too small for the heavy loops' team
// still runs every loop on one thread.
namespace otm {

struct ParallelThresholds {
  int heavy = 8192;
  int cheap = 8192;
  // The nodal sums run over blocks of the point index (solver.cpp, "Point blocks"): one block below
  // heavy points, else the largest power of two of blocks with at least block_points points each
  // (two at least, at most max_sum_blocks). The blocks, and so the order of the sums' additions, depend
  // on the body and these two numbers only, never on the threads; a pass over them uses at most one
  // thread per block.
  int block_points = 4096;
};
inline constexpr int max_sum_blocks = 64;

// Process-wide; changed only by tests (tests/test_threads.py sets 1, 1 so that every loop of a small
// scene runs in parallel, and a small block_points so that it has more blocks than threads) and
// benchmarks, never during a step. heavy and block_points change the blocks, and with them the
// round-off of the nodal sums.
inline ParallelThresholds parallel_thresholds;

// The time (ns) a cache line takes to go from one OpenMP thread to another and back, the median of
// batches of 1,000 round trips of two threads taking turns on one atomic word, after 1,000 untimed
// ones (the second thread wakes). It tells where the host put the two vCPUs: on this project's
// machines about 70 ns when they share a last-level cache, 300-370 ns when they do not, and the
// two-thread step is then about a fifth slower (docs/performance.md "Twentieth part"). Stops after
// about max_seconds (a busy machine that time-slices the two threads makes each turn a scheduler
// slice), and then, if no batch was complete, gives the mean over the round trips made. NaN when the
// region gets fewer than two threads (a build without OpenMP, or a call from inside another parallel
// region). For benchmarks; nothing in a step calls it.
double thread_round_trip_ns(int round_trips, double max_seconds);

// What a second thread can give at all, at this moment: `units` equal pieces of one kind of work
// handed out one at a time (schedule(dynamic, 1)) to a team of `threads`, the load that divides
// ideally. seconds is the region's wall time, from before the fork to after the join; its time on
// two threads over its time on one (0.5 at best) is the host's ceiling for that kind of work, to set
// beside the step's own ratio measured in the same minutes (interleaved_ab.py --ceilings): the host
// changes the two vCPUs' speed within minutes, and two processes run one after the other do not see
// the same machine. arithmetic: about 12,800 exponentials per unit on 64 numbers that stay in
// registers and L1 (the LME solve's kind of work, no memory traffic); stream: a sum over 256 KB of
// a 64 MB buffer per unit, the units walking the buffer in order, so that nearly every line comes from
// memory (the gather's kind). checksum adds the units' results in unit order: the same for any
// `threads`, which tells that every unit ran once. For benchmarks; nothing in a step calls it.
enum class ProbeKind { arithmetic, stream };
struct ProbeResult {
  double seconds = 0.0;
  double checksum = 0.0;
};
ProbeResult parallel_probe(ProbeKind kind, int units, int threads);

}  // namespace otm
