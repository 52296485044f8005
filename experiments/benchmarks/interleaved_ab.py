"""Two or more settings of one running simulation, alternated in chunks of steps in one process.

    python experiments/benchmarks/interleaved_ab.py --mode threads=1 --mode threads=2
        [--start 5e-5] [--state FILE.npz] [--rounds 12] [--chunk 25] [--core PATH/_core...so]
    python experiments/benchmarks/interleaved_ab.py --threads 2 --mode block_points=20082 --mode block_points=4096
    python experiments/benchmarks/interleaved_ab.py --full --scale 0.48 --start 0 --mode threads=1 --mode threads=2

The host of this project's machine changes its speed by a factor of two within minutes, so two
runs one after the other (ab_builds.py, thread_ceiling.py) can differ by more than what is compared.
Here one simulation of the paper scene (half model at the paper's resolution, or with --full the
whole beam, and with --scale S every mesh length times S; from the saved state at --start, or from
t = 0 with --start 0, as paper_scene_bench.py builds it) advances in chunks of --chunk steps, each chunk under one
mode, the modes in turn and their order reversed every other round; one step before each chunk is
left untimed (the point blocks' rows are rebuilt there when block_points changes). Each round gives
every mode's ms per step a few tenths of a second apart, so that a slow spell falls on all of them:
printed are each mode's median and the median and quartiles over the rounds of its ratio to the
first mode's time of the same round.

Modes: threads=N (the OpenMP threads of the steps: the second thread's gain without the minutes
between two runs), block_points=N (the point blocks' size, otm/parallel.hpp; it changes their number
and so the round-off of the nodal sums: the runs part in their last bits, which over a few hundred
steps moves no cost). All modes run the same simulation, so the state moves on through the rounds.
A benchmark: it asserts nothing.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import paper_scene_bench as bench  # noqa: E402  (beside this file)

MODE_KEYS = ("threads", "block_points")


def parse_mode(text: str) -> tuple[str, int]:
    key, _, value = text.partition("=")
    if key not in MODE_KEYS or not value.isdigit() or int(value) < 1:
        raise argparse.ArgumentTypeError(
            f"--mode {text!r}: expected KEY=N with KEY one of {', '.join(MODE_KEYS)} and N an integer >= 1")
    return key, int(value)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", dest="modes", type=parse_mode, action="append", required=True, metavar="KEY=N")
    ap.add_argument("--threads", type=int, default=1, help="threads where no mode sets them")
    ap.add_argument("--start", type=float, default=5e-5, metavar="T", help="simulated start time (s), >= 0")
    ap.add_argument("--full", action="store_true", help="the full model instead of the half")
    ap.add_argument("--scale", type=float, default=1.0, metavar="S",
                    help="the paper's mesh lengths times S (0.63 and 0.48 give about 2.5x and 4x the points)")
    ap.add_argument("--state", type=Path, default=None, metavar="FILE.npz",
                    help="the state at --start, kept and reused as paper_scene_bench.py does")
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--chunk", type=int, default=25, help="timed steps per mode and round")
    ap.add_argument("--core", default=None, help="path of another build of otmfrac._core")
    args = ap.parse_args()
    if len(args.modes) < 2:
        ap.error(f"--mode given {len(args.modes)} time(s); expected at least two modes to compare")
    if not (args.start >= 0.0 and args.scale > 0.0) or args.rounds < 1 or args.chunk < 1 or args.threads < 1:
        ap.error(f"--start {args.start}, --scale {args.scale}, --rounds {args.rounds}, --chunk {args.chunk}, "
                 f"--threads {args.threads}: expected a time >= 0, a scale > 0 and integers >= 1")
    if args.state is not None and args.state.suffix != ".npz":
        ap.error(f"--state: got {str(args.state)!r}; expected a .npz file")
    core = bench.load_core(args.core)
    heavy, cheap, block_points = core.get_parallel_thresholds()
    import otmfrac

    scene = otmfrac.scene.load_scene(bench.SCENE, bench.paper_mesh(args.scale) + ([] if args.full else bench.HALF_MODEL_OVERRIDES))
    core.set_num_threads(args.threads)
    sim = bench.prepare(scene, 5, args.start, args.state)

    def apply(mode: tuple[str, int]) -> None:
        core.set_num_threads(mode[1] if mode[0] == "threads" else args.threads)
        core.set_parallel_thresholds(heavy, cheap, mode[1] if mode[0] == "block_points" else block_points)

    names = [f"{k}={v}" for k, v in args.modes]
    times: dict[str, list[float]] = {name: [] for name in names}
    try:
        for r in range(args.rounds):
            order = list(zip(names, args.modes))
            for name, mode in (order if r % 2 == 0 else order[::-1]):
                apply(mode)
                sim.advance(sim.time + sim.dt_next * 1.5)  # untimed: a rebuild of the blocks' rows lands here
                step0, t0 = sim.step, time.perf_counter()
                sim.advance(sim.time + sim.dt_next * (args.chunk - 0.5))
                times[name].append(1e3 * (time.perf_counter() - t0) / (sim.step - step0))
    finally:
        core.set_parallel_thresholds(heavy, cheap, block_points)
    first = names[0]
    print(f"{args.rounds} rounds of {args.chunk} steps per mode from t = {args.start:g} s "
          f"(to t = {sim.time * 1e3:.4f} ms, {sim.n_points} points)", flush=True)
    for name in names:
        ratios = [a / b for a, b in zip(times[name], times[first])]
        q = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else [ratios[0]] * 3
        print(f"  {name}: median {statistics.median(times[name]):.2f} ms/step; over {first} per round: "
              f"median {statistics.median(ratios):.3f}, quartiles {q[0]:.3f}-{q[2]:.3f}", flush=True)


if __name__ == "__main__":
    main()
