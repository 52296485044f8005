"""What two cores of this machine give over one, beside what the kernel gets from its second thread.

    python experiments/benchmarks/thread_ceiling.py [--repeat 3] [--start 1.2e-4] [--state-dir DIR]
        [--core PATH/_core...so] [--no-kernel]

Issue 6 asks for two threads about twice as fast as one. On a virtual machine two vCPUs need not give
twice one: the host may place them on the two hyperthreads of one core, and the memory bandwidth of
the socket is shared with other guests. So each repeat measures, in this order and with nothing else
of ours running:

- compute ceiling: numpy's exp over an array that stays in L1 (32 KB), in one process alone, then
  in two processes at once; the throughput ratio 2 t_one / t_two (2.0 when the two vCPUs do not share
  a core's arithmetic units);
- memory ceiling: the same for a copy of 64 MB arrays (far past the caches): 2.0 when each vCPU gets
  the bandwidth one had alone;
- kernel pair ceiling: paper_scene_bench.py on one thread from the saved state at --start (half
  model, the paper's resolution) alone, then two such runs at once (separate processes, each with its
  own copy of the state): 2.0 when the machine lets two copies of this very workload run side by side
  at the speed of one, whatever the copy benchmark above says about streaming;
- in-process pair ceiling: in_process_pair.py, the same two one-thread runs as two threads of one
  process (shared allocator, libgomp and page tables), against one alone;
- the kernel: the same on one thread and on two: the ratio of the wall ms per step (and that the
  state hashes agree).

The step mixes both kinds of work (the LME solves are arithmetic; the passes over N and grad N are
mostly memory traffic), so its speed-up is to be read against the ceilings of the same minute: the
kernel pairs' above all, which are what two cores give this workload when the two streams share
nothing but the machine, and then nothing but the process (session 26: both 1.9-2.0x, on a day the copy
ceiling read anywhere from 1.00x to 2.13x; so what one simulation misses of 2x on two threads is in how
it splits its own work: its serial code, its waits, the data its threads pass to each other, and until
session 29 the points both node parts walked).
Medians over the repeats are printed at the end. A benchmark: it asserts nothing.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paper_scene_bench import HALF_MODEL_OVERRIDES, round_trips_in  # noqa: E402  (beside this file)

BENCH = Path(__file__).resolve().parent / "paper_scene_bench.py"
IN_PROCESS_PAIR = Path(__file__).resolve().parent / "in_process_pair.py"
PAIR_RUN = re.compile(r"([\d.]+) ms/step alone, ([\d.]+) / ([\d.]+) ms/step two at once")
RUN = re.compile(r"([\d.]+) ms/step wall, ([\d.]+) ms/step CPU.*hash (\w+)")
COMPUTE_ELEMENTS = 4096          # 32 KB of doubles: the loop never leaves L1
COMPUTE_CALLS = 300_000
STREAM_BYTES = 64_000_000        # per array, far past the L2 of a core
STREAM_COPIES = 30


def _compute(start, out) -> None:
    x = np.linspace(-5.0, 0.0, COMPUTE_ELEMENTS)
    y = np.empty_like(x)
    np.exp(x, out=y)
    start.wait()
    t = time.perf_counter()
    for _ in range(COMPUTE_CALLS):
        np.exp(x, out=y)
    out.put(time.perf_counter() - t)


def _stream(start, out) -> None:
    a = np.ones(STREAM_BYTES // 8)
    b = np.empty_like(a)
    np.copyto(b, a)  # the pages touched before the clock starts
    start.wait()
    t = time.perf_counter()
    for _ in range(STREAM_COPIES):
        np.copyto(b, a)
    out.put(time.perf_counter() - t)


def throughput_ratio(work) -> tuple[float, float, float]:
    """(t_one, t_two, 2 t_one / t_two): work alone in one process, then in two at once (the slower
    of the two, both started together by a barrier)."""
    times = []
    for count in (1, 2):
        ctx = mp.get_context("fork")
        start, out = ctx.Barrier(count), ctx.Queue()
        procs = [ctx.Process(target=work, args=(start, out)) for _ in range(count)]
        for p in procs:
            p.start()
        elapsed = [out.get() for _ in procs]
        for p in procs:
            p.join()
        times.append(max(elapsed))
    return times[0], times[1], 2.0 * times[0] / times[1]


def kernel_command(threads: int, start: float, state: Path, core: Path | None, steps: int) -> list[str]:
    cmd = [sys.executable, str(BENCH), "--threads", str(threads), "--warmup", "5", "--steps", str(steps)]
    for override in HALF_MODEL_OVERRIDES:
        cmd += ["--set", override]
    if start > 0:
        cmd += ["--start", repr(start), "--state", str(state)]
    if core is not None:
        cmd += ["--core", str(core)]
    return cmd


def parse_kernel_run(threads: int, returncode: int, stdout: str, stderr: str) -> tuple[float, str]:
    m = RUN.search(stdout)
    if returncode != 0 or m is None:
        sys.exit(f"paper_scene_bench.py on {threads} thread(s) failed (rc {returncode}):\n{stdout}{stderr}")
    return float(m.group(1)), m.group(3)


def kernel_ms(threads: int, start: float, state: Path, core: Path | None, steps: int) -> tuple[float, str, str]:
    """ms per step, state hash and the thread round trips (before/after) of one run."""
    proc = subprocess.run(kernel_command(threads, start, state, core, steps), capture_output=True, text=True)
    return (*parse_kernel_run(threads, proc.returncode, proc.stdout, proc.stderr), round_trips_in(proc.stdout))


def kernel_pair_ms(start: float, state: Path, core: Path | None, steps: int) -> list[float]:
    """ms per step of each of two one-thread runs started together. Their timed steps overlap as long as
    the steps take longer than the difference of the two loading times (about a second): hence the
    longer runs of the pair ceiling."""
    cmd = kernel_command(1, start, state, core, steps)
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outputs = [p.communicate() for p in procs]
    return [parse_kernel_run(1, p.returncode, out, err)[0] for p, (out, err) in zip(procs, outputs)]


def in_process_pair_ms(start: float, state: Path, core: Path | None, steps: int) -> tuple[float, float, float]:
    """(alone, first, second) ms per step of in_process_pair.py."""
    cmd = [sys.executable, str(IN_PROCESS_PAIR), "--start", repr(start), "--state", str(state), "--steps", str(steps)]
    if core is not None:
        cmd += ["--core", str(core)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    m = PAIR_RUN.search(proc.stdout)
    if proc.returncode != 0 or m is None:
        sys.exit(f"in_process_pair.py failed (rc {proc.returncode}):\n{proc.stdout}{proc.stderr}")
    return float(m.group(1)), float(m.group(2)), float(m.group(3))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--start", type=float, default=1.2e-4, help="simulated start time of the kernel runs (s)")
    ap.add_argument("--state-dir", type=Path, default=Path(tempfile.gettempdir()))
    ap.add_argument("--core", type=Path, default=None, help="another build of the extension module")
    ap.add_argument("--no-kernel", action="store_true", help="the compute and memory ceilings only")
    ap.add_argument("--steps", type=int, default=20, help="timed steps of the kernel runs")
    ap.add_argument("--pair-steps", type=int, default=200,
                    help="timed steps of the kernel pair ceiling's runs (alone and two at once)")
    args = ap.parse_args()
    if args.repeat < 1 or args.start < 0:
        ap.error(f"--repeat {args.repeat}, --start {args.start}: expected a positive count and a time >= 0")
    if args.steps < 1 or args.pair_steps < 1:
        ap.error(f"--steps {args.steps}, --pair-steps {args.pair_steps}: expected positive step counts")
    if args.core is not None and not args.core.is_file():
        ap.error(f"--core: got {str(args.core)!r}; expected an existing _core extension module")
    args.state_dir.mkdir(parents=True, exist_ok=True)
    state = args.state_dir / f"paper_state_half_{args.start:g}.npz"
    rows: dict[str, list[float]] = {"compute": [], "memory": [], "kernel pair": [], "in-process pair": [],
                                    "kernel": []}
    for rep in range(args.repeat):
        t1, t2, r = throughput_ratio(_compute)
        rows["compute"].append(r)
        line = f"repeat {rep}: compute {t1:.2f} s alone, {t2:.2f} s two at once: {r:.2f}x"
        s1, s2, q = throughput_ratio(_stream)
        rows["memory"].append(q)
        gb = STREAM_COPIES * 2 * STREAM_BYTES / 1e9
        line += f"; memory {gb / s1:.1f} GB/s alone, {2 * gb / s2:.1f} GB/s both: {q:.2f}x"
        if not args.no_kernel:
            alone, _, _ = kernel_ms(1, args.start, state, args.core, args.pair_steps)
            pair = kernel_pair_ms(args.start, state, args.core, args.pair_steps)
            rows["kernel pair"].append(2 * alone / max(pair))
            line += (f"; kernel pair {alone:.1f} ms alone, {pair[0]:.1f} / {pair[1]:.1f} ms two at once:"
                     f" {alone / max(pair):.2f} of the speed alone each, {2 * alone / max(pair):.2f}x")
            if args.start > 0:  # (in_process_pair.py starts from a saved state)
                lone, first, second = in_process_pair_ms(args.start, state, args.core, args.pair_steps)
                rows["in-process pair"].append(2 * lone / max(first, second))
                line += (f"; in-process pair {lone:.1f} ms alone, {first:.1f} / {second:.1f} ms two at once:"
                         f" {2 * lone / max(first, second):.2f}x")
            one, h1, _ = kernel_ms(1, args.start, state, args.core, args.steps)
            two, h2, round_trips = kernel_ms(2, args.start, state, args.core, args.steps)
            rows["kernel"].append(one / two)
            line += (f"; kernel {one:.1f} ms one thread, {two:.1f} ms two: {one / two:.2f}x"
                     f" (hashes {'agree' if h1 == h2 else f'differ: {h1} / {h2}'}; the two-thread run's"
                     f" thread round trip {round_trips})")
        print(line, flush=True)
    print("medians: " + ", ".join(f"{k} {statistics.median(v):.2f}x" for k, v in rows.items() if v))


if __name__ == "__main__":
    main()
