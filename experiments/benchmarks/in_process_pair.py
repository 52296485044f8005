"""Two simulations of the paper scene in one process, each advanced by its own thread on one core.

    python experiments/benchmarks/in_process_pair.py [--start 5e-5] [--state FILE.npz] [--steps 300]
        [--core PATH/_core...so]

thread_ceiling.py's kernel pair runs two one-thread copies of the kernel in two processes; this runs
them in one: three simulations from the same state (half model at the paper's resolution, as
paper_scene_bench.py builds it), one timed alone, then the other two at once, each on a Python thread
of its own with one OpenMP thread (the extension releases the GIL while it advances). Both ratios near
one say that neither the machine nor anything the threads of one process share (the allocator,
libgomp, page tables) slows two streams of this kernel's work, so whatever one simulation loses on two
threads against twice one is in how it splits its own work between them. Prints the ms per step of
the run alone and of each of the two, and their state hashes, which agree: the two are the same run.
A benchmark: it asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import paper_scene_bench as bench  # noqa: E402  (beside this file)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--start", type=float, default=5e-5, metavar="T", help="simulated start time (s), > 0")
    ap.add_argument("--state", type=Path, default=None, metavar="FILE.npz",
                    help="the state at --start, kept and reused as paper_scene_bench.py does")
    ap.add_argument("--steps", type=int, default=300, help="timed steps of each run")
    ap.add_argument("--core", default=None, help="path of another build of otmfrac._core")
    args = ap.parse_args()
    if not args.start > 0.0 or args.steps < 1:
        ap.error(f"--start {args.start}, --steps {args.steps}: expected a time > 0 and a positive step count")
    if args.state is not None and args.state.suffix != ".npz":
        ap.error(f"--state: got {str(args.state)!r}; expected a .npz file")
    if os.environ.get("OMP_NUM_THREADS") != "1":
        # A thread started here takes the process's default team size, not the caller's
        # set_num_threads: only the environment gives every thread one OpenMP thread.
        os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, "OMP_NUM_THREADS": "1"})
    core = bench.load_core(args.core)
    core.set_num_threads(1)
    scene = bench.paper_scene()
    sims = [bench.prepare(scene, 5, args.start, args.state) for _ in range(3)]  # (5 warm-up steps, as there)

    def timed(sim, out: list, i: int) -> None:
        step0, t0 = sim.step, time.perf_counter()
        sim.advance(sim.time + sim.dt_next * (args.steps - 0.5))
        out[i] = 1e3 * (time.perf_counter() - t0) / (sim.step - step0)

    alone = [0.0]
    timed(sims[0], alone, 0)
    pair = [0.0, 0.0]
    threads = [threading.Thread(target=timed, args=(sims[1 + i], pair, i)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    hashes = [bench.state_hash(s) for s in sims]
    print(f"in-process pair: {alone[0]:.2f} ms/step alone, {pair[0]:.2f} / {pair[1]:.2f} ms/step two at once "
          f"(hashes {'agree' if len(set(hashes)) == 1 else 'differ: ' + ' / '.join(hashes)})", flush=True)


if __name__ == "__main__":
    main()
