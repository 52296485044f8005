"""Two or more settings of one running simulation, alternated in chunks of steps in one process.

    python experiments/benchmarks/interleaved_ab.py --mode threads=1 --mode threads=2
        [--start 5e-5] [--state FILE.npz] [--rounds 12] [--chunk 25] [--seed 0] [--phases] [--ceilings] [--pair]
        [--marks FILE] [--core PATH/_core...so]
    python experiments/benchmarks/interleaved_ab.py --threads 2 --mode block_points=20082 --mode block_points=4096
    python experiments/benchmarks/interleaved_ab.py --full --scale 0.48 --start 0 --mode threads=1 --mode threads=2

The host of this project's machine changes its speed by a factor of two within minutes, so two
runs one after the other (ab_builds.py, thread_ceiling.py) can differ by more than what is compared.
Here one simulation of the paper scene (half model at the paper's resolution, or with --full the
whole beam, and with --scale S every mesh length times S; from the saved state at --start, or from
t = 0 with --start 0, as paper_scene_bench.py builds it) advances in chunks of --chunk steps, each chunk under one
mode, every mode once per round in an order drawn at random for that round (--seed); one step before each chunk is
left untimed (the point blocks' rows are rebuilt there when block_points changes), and every step of a chunk
is timed on its own.

The order is random because the step is not: every 80-130 steps a support-list rebuild or a new
reference of the erosion lists makes one or two steps cost several times the others (5-7 % of the run's
time, from the moving, cracked and broken states alike). With the order of the modes reversed every other
round (this script until session 31), rounds of two modes and 20-25 steps repeat every four chunks,
about the period of those steps, so they fell on one mode again and again: two identical settings read
0.88-0.94 from the broken state. Printed per mode are the median step and, over the rounds, the median
and quartiles of its ratio to the first mode in the same round, for two statistics of a chunk: its
median step (the typical step, which the few expensive steps do not move) and its mean step (all the
work, expensive steps included: noisier, since a chunk holds one of them or none). With --phases,
each phase of Simulation.timers() is printed the same way (its chunk's median per step, the median
over the rounds and the median of its ratio to the first mode): which phases a setting moves.

Each round starts with the cache-line round trip between two threads (paper_scene_bench.py's
probe, 20,000 round trips): the host moves the two vCPUs between a shared last-level cache (about
70-100 ns) and separate ones (300-450 ns) from one minute to the next, and the gain of a second
thread differs between the two, so where both occur the ratios are also printed for the rounds of each placement
(apart: a round trip of 200 ns or more).

With --ceilings (the modes must then include threads=1 and one other thread count N), each round also
runs the core's parallel_probe (otm/parallel.hpp) on one thread and on N, at a random place among the
chunks: a load of one kind that divides ideally, handed out in small units to the same OpenMP team.
Its N-thread time over its one-thread time is what the host gives a second thread at that moment
(0.5 on two threads is all of it), for arithmetic (exponentials in registers, the LME solve's kind of
work) and for a memory stream (the gather's kind). Printed are the medians and quartiles of those
ratios over the rounds, and per round the step's own ratio (threads=N over threads=1 by the chunks'
median step) divided by each ceiling of the same round: 1.0 means the step got from the extra threads
all that the host gave that kind of work in those seconds.

With --pair (the same thread modes), each round also has a chunk in which N one-thread copies of the
step run at once: the simulation on one thread and, beside it on Python threads of their own, N - 1
companions built from the same state, each also on one OpenMP thread (the extension releases the
GIL while it advances), stepping until the chunk is over. Every copy's median step there (a
companion's over its steps within the simulation's timed chunk) gives its rate; one step divided
ideally over the N vCPUs at those rates would take 1 / (sum of the rates), and that over the threads=1
step of the same round is what the host gives N streams of exactly this work (its arithmetic and its
memory traffic in its proportions) when nothing is divided: the ceiling for this kernel's own mix, 1/N
when the copies do not slow each other. Until session 37 only the simulation's own steps were timed
(N times its median step over the threads=1 step), which leaves out what the host takes from the
companions' vCPUs; it is printed too, as the pair's timed copy. Per ceiling, r is the correlation
over the rounds of the step's ratio with the ceiling's: near 1 when the ceiling follows what the step
meets from round to round, near 0 when the ceiling's own noise or a different load decides it.

With --marks FILE, every timed chunk is written to FILE as it ends: its mode (or "pair"), its first and
last instant on CLOCK_MONOTONIC (the clock of `perf record -k CLOCK_MONOTONIC`) and its steps, so that
chunk_profile.py can put a profile's samples into the chunks they fell in (docs/performance.md
"Twenty-eighth part": the CPU of each function per step, divided against the pair, in the same rounds).

Modes: threads=N (the OpenMP threads of the steps: the second thread's gain without the minutes
between two runs), block_points=N (the point blocks' size, otm/parallel.hpp; it changes their number
and so the round-off of the nodal sums: the runs part in their last bits, which over a few hundred
steps moves no cost), cheap=N (the size from which the loops of a few nanoseconds per item get a
team, otm/parallel.hpp: the same bits). All modes run the same simulation, so the state moves on through the rounds.
A benchmark: it asserts nothing.
"""
from __future__ import annotations

import argparse
import random
import statistics
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import paper_scene_bench as bench  # noqa: E402  (beside this file)

MODE_KEYS = ("threads", "block_points", "cheap")
# A round trip (ns) from which the two vCPUs count as on separate last-level caches.
APART_NS = 200.0


def parse_mode(text: str) -> tuple[str, int]:
    key, _, value = text.partition("=")
    if key not in MODE_KEYS or not value.isdigit() or int(value) < 1:
        raise argparse.ArgumentTypeError(
            f"--mode {text!r}: expected KEY=N with KEY one of {', '.join(MODE_KEYS)} and N an integer >= 1")
    return key, int(value)


def copies_ceiling(solo_ms: float, copies_ms: list[float]) -> float:
    """What N one-thread copies at once, each at its median step copies_ms[i], say the host gives N
    threads: one step divided ideally over their vCPUs at the rates they got, 1 / sum(1 / t_i), over the
    one-thread step solo_ms of the same round (1/N when every copy ran at solo speed; above it when the
    host slowed any of them)."""
    return bench.divided_step(copies_ms) / solo_ms


def median_and_quartiles(values: list[float]) -> str:
    """'median (first quartile-third quartile)' of the values, to three places (one value: itself thrice)."""
    q = statistics.quantiles(values, n=4) if len(values) > 1 else [values[0]] * 3
    return f"{statistics.median(values):.3f} ({q[0]:.3f}-{q[2]:.3f})"


def phase_parts(shown: list[dict[str, float]], over: list[dict[str, float]], under: list[dict[str, float]],
                factor: float = 1.0) -> str:
    """Each phase's median ms per step over the rounds of `shown`, and in parentheses the median over the
    rounds of factor times `over`'s phase over `under`'s (rounds where `under`'s phase took no time left out)."""
    parts = []
    for phase in shown[0]:
        ms = statistics.median(c[phase] for c in shown)
        ratios = [factor * a[phase] / b[phase] for a, b in zip(over, under) if b[phase] > 0.0]
        parts.append(f"{phase} {ms:.3f}" + (f" ({statistics.median(ratios):.2f})" if ratios else ""))
    return ", ".join(parts)


def correlation(xs: list[float], ys: list[float]) -> str:
    """Pearson's r of two series, formatted; 'n/a' where fewer than three pairs or either series is constant."""
    if len(xs) < 3 or len(set(xs)) < 2 or len(set(ys)) < 2:
        return "n/a"
    return f"{statistics.correlation(xs, ys):.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", dest="modes", type=parse_mode, action="append", required=True, metavar="KEY=N")
    bench.add_alternation_arguments(ap, rounds=12, chunk=25, threads=1, unit="mode")
    ap.add_argument("--phases", action="store_true",
                    help="also each phase's ms per step (Simulation.timers) per mode, and its ratio to the first mode's")
    ap.add_argument("--ceilings", action="store_true",
                    help="also the host's ceiling for the extra threads in every round (parallel_probe); "
                         "needs the modes threads=1 and threads=N")
    ap.add_argument("--pair", action="store_true",
                    help="also, in every round, N one-thread copies of the step at once (the ceiling for the "
                         "kernel's own mix of work); needs the modes threads=1 and threads=N")
    ap.add_argument("--marks", type=Path, default=None, metavar="FILE",
                    help="write each timed chunk's mode, start and end (CLOCK_MONOTONIC, s) and steps to FILE")
    ap.add_argument("--core", default=None, help="path of another build of otmfrac._core")
    args = ap.parse_args()
    if len(args.modes) < 2:
        ap.error(f"--mode given {len(args.modes)} time(s); expected at least two modes to compare")
    thread_modes = sorted(v for k, v in args.modes if k == "threads")
    for option, wanted in (("--ceilings", args.ceilings), ("--pair", args.pair)):
        if wanted and (len(thread_modes) != 2 or thread_modes[0] != 1):
            ap.error(f"{option} with the thread modes {thread_modes}: expected exactly threads=1 and one "
                     "threads=N with N > 1 among the modes")
    bench.check_alternation_arguments(ap, args)
    if args.marks is not None and not args.marks.parent.is_dir():
        ap.error(f"--marks: got {str(args.marks)!r}; expected a file in an existing directory")
    names = [f"{k}={v}" for k, v in args.modes]
    if len(set(names)) < len(names):
        ap.error(f"--mode: {', '.join(names)}: expected every mode once")
    core = bench.load_core(args.core)
    if args.ceilings and not hasattr(core, "parallel_probe"):
        ap.error(f"--ceilings: the build {core.__file__} has no parallel_probe (built before session 34)")
    heavy, cheap, block_points = core.get_parallel_thresholds()
    scene = bench.paper_scene(args.full, args.scale)
    core.set_num_threads(args.threads)
    sim = bench.prepare(scene, 5, args.start, args.state)
    # The pair's companions: the same state, stepped only while the simulation runs its pair chunk.
    companions = [bench.prepare(scene, 5, args.start, args.state) for _ in range(thread_modes[-1] - 1)] if args.pair else []

    def apply(mode: tuple[str, int]) -> None:
        core.set_num_threads(mode[1] if mode[0] == "threads" else args.threads)
        core.set_parallel_thresholds(heavy, mode[1] if mode[0] == "cheap" else cheap,
                                     mode[1] if mode[0] == "block_points" else block_points)

    # Per mode and round, the ms of each timed step.
    steps_ms: dict[str, list[list[float]]] = {name: [] for name in names}
    # With --phases: per mode and round, each phase's median ms over the chunk's steps.
    phase_ms: dict[str, list[dict[str, float]]] = {name: [] for name in names}
    # With --ceilings: per kind and round, the probe's N-thread seconds over its one-thread seconds.
    ceiling: dict[str, list[float]] = {kind: [] for kind in bench.PROBE_UNITS} if args.ceilings else {}
    # With --pair: per round, each copy's median step among N one-thread copies (the simulation's first,
    # the only one timed until session 37).
    pair_copies_ms: list[list[float]] = []
    # With --pair and --phases: per round, each phase's median ms of the simulation among the copies.
    pair_phase_ms: list[dict[str, float]] = []
    marks = args.marks.open("w") if args.marks is not None else None

    def mark(label: str, begin: float, steps: int) -> None:
        if marks is not None:
            marks.write(f"{label} {begin:.9f} {time.clock_gettime(time.CLOCK_MONOTONIC):.9f} {steps}\n")
            marks.flush()

    window = [0.0, 0.0]  # the last timed chunk's first and last instant (perf_counter)

    def timed_chunk(label: str) -> tuple[list[float], list[dict[str, float]]]:
        """One untimed step (a rebuild of the blocks' rows lands there), then --chunk steps timed one by one."""
        sim.advance(sim.time + sim.dt_next * 0.5)
        begin = time.clock_gettime(time.CLOCK_MONOTONIC)
        chunk, phases = [], []
        window[0] = time.perf_counter()
        for _ in range(args.chunk):
            before = sim.timers() if args.phases else None
            t0 = time.perf_counter()
            sim.advance(sim.time + sim.dt_next * 0.5)  # one step
            chunk.append(1e3 * (time.perf_counter() - t0))
            if args.phases:
                after = sim.timers()
                phases.append({k: 1e3 * (after[k] - before[k]) for k in after})
        window[1] = time.perf_counter()
        mark(label, begin, args.chunk)
        return chunk, phases

    def pair_chunk() -> tuple[list[float], list[dict[str, float]], float]:
        """timed_chunk on one thread with the companions stepping beside it, each on one thread, throughout;
        also each companion's median step (ms) among its steps within the timed chunk."""
        apply(("threads", 1))
        done = threading.Event()
        failures: list[BaseException] = []
        # Per companion, each step's first and last instant: the host can slow a companion's vCPU without
        # the simulation's own steps showing it (in session 37 a companion took up to 1.7 times the
        # simulation's step in the same chunk), so every copy's rate goes into the pair's ceiling.
        spans: list[list[tuple[float, float]]] = [[] for _ in companions]

        def companion(i: int, other) -> None:
            try:
                core.set_num_threads(1)  # (a thread's own OpenMP team size)
                while not done.is_set():
                    t0 = time.perf_counter()
                    other.advance(other.time + other.dt_next * 0.5)
                    spans[i].append((t0, time.perf_counter()))
            except BaseException as error:  # noqa: BLE001  (re-raised in the main thread below)
                failures.append(error)

        workers = [threading.Thread(target=companion, args=(i, other)) for i, other in enumerate(companions)]
        for worker in workers:
            worker.start()
        try:
            chunk, phases = timed_chunk("pair")
        finally:
            done.set()
            for worker in workers:
                worker.join()
        if failures:
            raise RuntimeError(f"a companion of the pair chunk failed: {failures[0]!r}") from failures[0]
        companions_ms = []
        for steps in spans:
            inside = [1e3 * (b - a) for a, b in steps if a >= window[0] and b <= window[1]]
            # A companion that finished no step inside the chunk took at least the chunk per step.
            companions_ms.append(statistics.median(inside) if inside else 1e3 * (window[1] - window[0]))
        return chunk, phases, companions_ms
    round_trip_ns: list[float] = []
    order_of_rounds = random.Random(args.seed)
    try:
        for _ in range(args.rounds):
            round_trip_ns.append(bench.thread_round_trip(core))
            order = (list(zip(names, args.modes)) + [(None, kind) for kind in ceiling]
                     + ([(None, "pair")] if args.pair else []))
            order_of_rounds.shuffle(order)
            for name, mode in order:
                if mode == "pair":
                    chunk, phases, companions_ms = pair_chunk()
                    pair_copies_ms.append([statistics.median(chunk), *companions_ms])
                    if args.phases:
                        pair_phase_ms.append({k: statistics.median(step[k] for step in phases) for k in phases[0]})
                    continue
                if name is None:  # a probe: its two thread counts back to back, the order drawn too
                    ceiling[mode].append(bench.host_ceiling(core, mode, thread_modes[-1], order_of_rounds))
                    continue
                apply(mode)
                chunk, phases = timed_chunk(name)
                steps_ms[name].append(chunk)
                if args.phases:
                    phase_ms[name].append({k: statistics.median(step[k] for step in phases) for k in phases[0]})
    finally:
        core.set_parallel_thresholds(heavy, cheap, block_points)
        if marks is not None:
            marks.close()
    first = names[0]
    print(f"{args.rounds} rounds of {args.chunk} steps per mode in random order (seed {args.seed}) from t = "
          f"{args.start:g} s (to t = {sim.time * 1e3:.4f} ms, {sim.n_points} points)", flush=True)
    placements = [("all rounds", list(range(args.rounds)))]
    known = [r for r in range(args.rounds) if round_trip_ns[r] == round_trip_ns[r]]
    if known:
        print(f"  thread round trip at the rounds' starts: {', '.join(f'{round_trip_ns[r]:.0f}' for r in known)} ns",
              flush=True)
        shared = [r for r in known if round_trip_ns[r] < APART_NS]
        apart = [r for r in known if round_trip_ns[r] >= APART_NS]
        if shared and apart:  # (one placement throughout: its rounds are all rounds)
            placements += [("vCPUs sharing a cache", shared), ("vCPUs apart", apart)]
    for label, rounds in placements:
        print(f"  {label} ({len(rounds)} rounds):", flush=True)
        for name in names:
            chunks = [steps_ms[name][r] for r in rounds]
            line = [f"    {name}: median step {statistics.median(t for c in chunks for t in c):.2f} ms;"]
            for stat, of_chunk in (("chunks' median step", statistics.median), ("chunks' mean step", statistics.fmean)):
                ratios = [of_chunk(steps_ms[name][r]) / of_chunk(steps_ms[first][r]) for r in rounds]
                line.append(f"over {first} by {stat}: {median_and_quartiles(ratios)}")
            print(" ".join(line[:1]) + " " + "; ".join(line[1:]), flush=True)
    # With --ceilings or --pair the thread modes are threads=1 and threads=n.
    n = thread_modes[-1] if thread_modes else 1
    one, many = "threads=1", f"threads={n}"
    if args.ceilings or args.pair:
        step = [statistics.median(steps_ms[many][r]) / statistics.median(steps_ms[one][r]) for r in range(args.rounds)]
        if args.pair:
            solo = [statistics.median(steps_ms[one][r]) for r in range(args.rounds)]
            ceiling["pair"] = [copies_ceiling(solo[r], pair_copies_ms[r]) for r in range(args.rounds)]
            ceiling["pair's timed copy"] = [pair_copies_ms[r][0] / (n * solo[r]) for r in range(args.rounds)]
        print(f"  the ceilings ({many}'s time over {one}'s, per round; {1 / n:.2f} is all "
              f"of the extra threads), and the step's {many} over {one} by chunks' median step divided by them:",
              flush=True)
        labels = {"pair": f"pair ({n} one-thread copies of the step at once, all their rates)",
                  "pair's timed copy": "pair's timed copy (the simulation's own median step among them, as until session 37)"}
        for kind, ratios in ceiling.items():
            own = [a / b for a, b in zip(step, ratios)]
            what = labels.get(kind) or f"{kind} ({bench.PROBE_UNITS[kind]} units)"
            print(f"    {what}: {median_and_quartiles(ratios)}; the step over it {median_and_quartiles(own)}; "
                  f"r {correlation(step, ratios)}", flush=True)
        kinds = list(ceiling)
        print(f"    per round, the step's ratio / {' / '.join(kinds)}: "
              + ", ".join(" / ".join(f"{x:.3f}" for x in (step[r], *(ceiling[k][r] for k in kinds)))
                          for r in range(args.rounds)), flush=True)
    if args.phases:
        # The chunks' median of each phase, then the median over the rounds: the typical step's phases.
        print(f"  phases (ms per step, median over all rounds; in parentheses over {first}'s of the same round):",
              flush=True)
        for name in names:
            print(f"    {name}: " + phase_parts(phase_ms[name], phase_ms[name], phase_ms[first]), flush=True)
        if args.pair:
            # A phase divided ideally takes on N threads 1/N of what it takes on one thread beside N - 1
            # copies (the same host, the same memory traffic): N times its N-thread time over that, 1.0
            # for an ideal division, is what dividing it costs, phase by phase.
            print(f"    pair (the simulation on one thread beside {n - 1} copies): "
                  + phase_parts(pair_phase_ms, phase_ms[many], pair_phase_ms, factor=n), flush=True)
            print(f"      (in parentheses {n} times {many}'s phase over this one's, per round: 1.00 is an ideal "
                  "division of that phase)", flush=True)


if __name__ == "__main__":
    main()
