"""What the main thread was doing while the other OpenMP thread waited, from a `perf record` profile.

    mkfifo /tmp/ctl
    perf record -F 999 -D -1 --control=fifo:/tmp/ctl -o perf.data \\
        python experiments/benchmarks/paper_scene_bench.py --threads 2 --perf-control /tmp/ctl \\
        --start 5e-4 --state /tmp/paper_state_half.npz --set symmetry=[y] \\
        --set materials.hsc.fracture.region.max=[0.015,0.06,0.098] --warmup 5 --steps 300
    python experiments/benchmarks/spin_attribution.py perf.data [--top 30] [--core PATH/_core...so]
        [--waiting worker|main]

With two threads the step's wall time is the main thread's; the worker spins in libgomp (OMP's
active wait) whenever the main thread runs serial code or is still busy in its share of a parallel
loop. Each of the worker's samples inside libgomp is matched with the main thread's sample nearest
in time, and the main thread's innermost frame in the extension module is resolved with addr2line
(inlined calls included) to the outermost function and its source line. The counts say where the
second core idles: serial loops, and parallel loops whose shares are unequal. With --waiting main
the roles swap: the main thread's samples in libgomp, matched with the worker's nearest sample, say
which of the worker's shares the main thread waited for at a barrier (the other direction of the
same imbalance, which the worker's waits alone do not show). Needs a build with
symbols and line tables (`-Ccmake.build-type=RelWithDebInfo`); the numbers are samples, not times.
A benchmark tool: it asserts nothing.
"""
from __future__ import annotations

import argparse
import bisect
import collections
import re
import subprocess
from pathlib import Path


# A sample's line: tid and time, then its one frame when recorded without call graphs (no -g); with
# them the frames follow on lines of their own.
SAMPLE = re.compile(r"^\s*(\d+)\s+([\d.]+):\s*(\S.*)?$")


def read_samples(perf_data: Path) -> list[tuple[int, float, list[tuple[str, str]]]]:
    """(tid, time, [(ip, symbol and dso), ...] innermost first) for every sample."""
    text = subprocess.run(["perf", "script", "-i", str(perf_data), "-F", "tid,time,ip,sym,dso", "--no-inline"],
                          capture_output=True, text=True, check=True).stdout
    samples: list[tuple[int, float, list[tuple[str, str]]]] = []
    for line in text.splitlines():
        header = SAMPLE.match(line)
        if header:  # (the tid is right-aligned: a sample's line may start with spaces, a frame's with a tab)
            frame = header.group(3)
            ip, _, rest = frame.partition(" ") if frame else ("", "", "")
            samples.append((int(header.group(1)), float(header.group(2)), [(ip, rest)] if frame else []))
        elif line.strip() and samples:
            ip, _, rest = line.strip().partition(" ")
            samples[-1][2].append((ip, rest))
    return samples


MMAP = re.compile(r"PERF_RECORD_MMAP2? \d+/\d+: \[0x([0-9a-f]+)\(0x[0-9a-f]+\) @ 0x([0-9a-f]+) .*\]: r-xp (\S+)$")


def module_mapping(perf_data: Path, core: Path | None) -> tuple[int, int, Path] | None:
    """(load address, file offset, path) of the extension module's code, from the profile's mmap events.

    perf script prints run-time addresses; addr2line wants the module's own, which link_offset finds
    for the code segment at that file offset."""
    text = subprocess.run(["perf", "script", "-i", str(perf_data), "--show-mmap-events", "-F", "tid"],
                          capture_output=True, text=True, check=True).stdout
    for line in text.splitlines():
        m = MMAP.search(line)
        if not m:
            continue
        path = Path(m.group(3))
        if (core is not None and path.resolve() == core.resolve()) or (
                core is None and path.parent.name == "otmfrac" and path.name.startswith("_core.")):
            return int(m.group(1), 16), int(m.group(2), 16), path
    return None


def link_offset(module: Path, file_offset: int) -> int:
    """The module's own address of the code segment that starts at file_offset (readelf's LOAD rows)."""
    rows = subprocess.run(["readelf", "-lW", str(module)], capture_output=True, text=True, check=True).stdout
    for row in rows.splitlines():
        cols = row.split()
        if cols and cols[0] == "LOAD" and int(cols[1], 16) == file_offset:
            return int(cols[2], 16)
    raise SystemExit(f"spin_attribution: no LOAD segment at file offset {file_offset:#x} in {module}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("perf_data", type=Path)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--core", type=Path, default=None,
                    help="the extension module that was profiled (default: the one the samples name)")
    ap.add_argument("--waiting", choices=("worker", "main"), default="worker",
                    help="whose waits in libgomp to attribute to what the other thread was doing")
    args = ap.parse_args()
    if not args.perf_data.is_file():
        ap.error(f"perf_data: got {str(args.perf_data)!r}; expected a file written by perf record")
    samples = read_samples(args.perf_data)
    by_thread = collections.Counter(tid for tid, _, _ in samples)
    if len(by_thread) < 2:
        raise SystemExit("spin_attribution: the profile holds fewer than two threads; record a run with --threads 2")
    # The main thread is the process's first (its tid is the pid, the smallest); the worker the busiest other.
    main_tid = min(tid for tid in by_thread if by_thread[tid] > 0.1 * max(by_thread.values()))
    worker_tid = max((tid for tid in by_thread if tid != main_tid), key=by_thread.__getitem__)
    waiter_tid, busy_tid = (worker_tid, main_tid) if args.waiting == "worker" else (main_tid, worker_tid)
    busy_samples = [s for s in samples if s[0] == busy_tid]
    busy_times = [s[1] for s in busy_samples]
    mapping = module_mapping(args.perf_data, args.core)
    if mapping is None:
        raise SystemExit("spin_attribution: the profile has no mapping of the extension module"
                         + (f" {args.core}" if args.core else " (otmfrac/_core...so); pass --core"))
    start, file_offset, core = mapping
    to_module = link_offset(core, file_offset) - start
    frames: list[str | None] = []
    waiter_total = 0
    for tid, stamp, stack in samples:
        if tid != waiter_tid:
            continue
        waiter_total += 1
        if not stack or "libgomp" not in stack[0][1]:
            continue
        i = bisect.bisect_left(busy_times, stamp)
        j = min((k for k in (i - 1, i) if 0 <= k < len(busy_samples)), key=lambda k: abs(busy_times[k] - stamp))
        inside = [ip for ip, where in busy_samples[j][2] if where.endswith(f"({core})")]
        frames.append(f"{int(inside[0], 16) + to_module:x}" if inside and int(inside[0], 16) >= start else None)
    waiting = len(frames)
    other = "main" if args.waiting == "worker" else "worker"
    print(f"{args.waiting} {waiter_tid}: {waiter_total} samples, {waiting} waiting in libgomp "
          f"({100.0 * waiting / max(1, waiter_total):.1f} %); {other} {busy_tid} meanwhile outside the module "
          f"in {frames.count(None)}")
    addresses = sorted({f for f in frames if f})
    if not addresses:
        return
    out = subprocess.run(["addr2line", "-f", "-C", "-i", "-a", "-e", str(core)] + [f"0x{a}" for a in addresses],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    resolved: dict[str, str] = {}
    current, chain = None, []
    for line in out + ["0x"]:
        if line.startswith("0x"):
            if current is not None and len(chain) >= 2:
                # addr2line -i: (function, file:line) pairs from the innermost inlined call outwards.
                resolved[current] = f"{chain[-2][:70]}  {chain[-1].rsplit('/', 1)[-1]}"
            current, chain = line[2:].lstrip("0"), []
        else:
            chain.append(line)
    counts = collections.Counter(resolved.get(f.lstrip("0"), "?") for f in frames if f)
    for where, n in counts.most_common(args.top):
        print(f"{n:6d}  {where}")


if __name__ == "__main__":
    main()
