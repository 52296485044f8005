"""Interleaved A/B of kernel builds on the paper-resolution drop-weight scene, from saved states.

    python experiments/benchmarks/ab_builds.py --build base=PATH/_core...so --build head=PATH/_core...so
        [--start 5e-5,1.2e-4] [--repeat 3] [--threads 2] [--steps 20] [--state-dir DIR] [--full]

Runs paper_scene_bench.py once per (repeat, start time, build), in that nesting, so that the builds
alternate and slow phases of a shared machine fall on both; prints each run (wall and process CPU ms
per step, Newton iterations per point over the timed steps, the state hash, the share of the machine's
CPU time the hypervisor stole during the run, the thread round trip before and after the timed steps
(paper_scene_bench.py: where the host had put the two vCPUs), the phases) and then the median and range per start time
and build, with each phase's median. The states at each start time are kept in DIR
(default: the system's temporary directory) as paper_state_<T>.npz and reused; the first build to
run makes them. The half model (`symmetry: [y]`) with the fracture band raised to 98 mm (the
paper-resolution setting of the scene file) unless --full. Builds are extension modules made from `git
archive` snapshots (docs/performance.md "Reproduce the comparisons"). A benchmark: it asserts
nothing.
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paper_scene_bench import HALF_MODEL_OVERRIDES, round_trips_in  # noqa: E402  (beside this file)

BENCH = Path(__file__).resolve().parent / "paper_scene_bench.py"
RUN = re.compile(r"([\d.]+) ms/step wall, ([\d.]+) ms/step CPU.*Newton ([\d.]+)/point/step.*hash (\w+)")


def cpu_ticks() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs from /proc/stat (Linux), else None: a run during which the
    hypervisor gave the machine's CPUs to others (steal) is slower for reasons outside the build."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    return (fields[7] if len(fields) > 7 else 0), sum(fields)


def parse_build(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not Path(path).is_file():
        raise argparse.ArgumentTypeError(f"got {text!r}; expected NAME=PATH of an existing _core extension module")
    return name, Path(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", dest="builds", type=parse_build, action="append", required=True, metavar="NAME=PATH")
    ap.add_argument("--start", default="5e-5,1.2e-4", metavar="T1,T2,...",
                    help="simulated start times (s); 0 times the first steps after impact")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--state-dir", type=Path, default=Path(tempfile.gettempdir()))
    ap.add_argument("--full", action="store_true", help="the full model instead of the half")
    args = ap.parse_args()
    try:
        starts = [float(v) for v in args.start.split(",")]
    except ValueError:
        ap.error(f"--start: got {args.start!r}; expected comma-separated times in seconds")
    if any(t < 0 for t in starts) or args.repeat < 1 or args.threads < 1 or args.steps < 1:
        ap.error(f"--start {args.start}, --repeat {args.repeat}, --threads {args.threads}, --steps {args.steps}: "
                 "expected times >= 0 and positive counts")
    args.state_dir.mkdir(parents=True, exist_ok=True)
    overrides = [] if args.full else HALF_MODEL_OVERRIDES
    runs: dict[tuple[float, str], list[tuple[float, str]]] = {}
    for rep in range(args.repeat):
        for start in starts:
            for name, core in args.builds:
                cmd = [sys.executable, str(BENCH), "--threads", str(args.threads), "--warmup", "5",
                       "--steps", str(args.steps), "--core", str(core)]
                for o in overrides:
                    cmd += ["--set", o]
                if start > 0:
                    tag = f"{'full' if args.full else 'half'}_{start:g}"
                    cmd += ["--start", repr(start), "--state", str(args.state_dir / f"paper_state_{tag}.npz")]
                before = cpu_ticks()
                proc = subprocess.run(cmd, capture_output=True, text=True)
                after = cpu_ticks()
                steal = (100.0 * (after[0] - before[0]) / max(1, after[1] - before[1])
                         if before and after else float("nan"))
                m = RUN.search(proc.stdout)
                if proc.returncode != 0 or m is None:
                    sys.exit(f"{name} at {start:g} s failed (rc {proc.returncode}):\n{proc.stdout}{proc.stderr}")
                phases = re.search(r"phases \(ms/step\): (.*)", proc.stdout).group(1)
                by_phase = {k: float(v) for k, v in re.findall(r"(\w+) ([\d.]+)", phases)}
                runs.setdefault((start, name), []).append((float(m.group(1)), m.group(4), by_phase,
                                                           float(m.group(2))))
                print(f"repeat {rep} start {start:g} s {name}: {m.group(1)} ms/step ({m.group(2)} CPU), "
                      f"Newton {m.group(3)}, hash {m.group(4)}, steal {steal:.1f} %, "
                      f"thread round trip {round_trips_in(proc.stdout)}\n    {phases}", flush=True)
    print("median (range) ms/step:")
    for (start, name), v in runs.items():
        ms = [x[0] for x in v]
        cpu = [x[3] for x in v]
        print(f"  start {start:g} s {name}: {statistics.median(ms):.1f} ({min(ms):.1f}-{max(ms):.1f}), "
              f"CPU {statistics.median(cpu):.1f} ({min(cpu):.1f}-{max(cpu):.1f}), hashes {sorted({x[1] for x in v})}")
        # Each phase's median over the runs (not the phases of the median run): a change to one
        # phase shows even when the others drift.
        print("    phase medians: " + ", ".join(f"{k} {statistics.median(x[2][k] for x in v):.1f}"
                                              for k in v[0][2]))


if __name__ == "__main__":
    main()
