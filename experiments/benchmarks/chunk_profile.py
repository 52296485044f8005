"""Each function's CPU per step in the chunks of an interleaved_ab.py run, from one `perf record` of it.

    perf record -k CLOCK_MONOTONIC -F 1999 -o perf.data \\
        python experiments/benchmarks/interleaved_ab.py --mode threads=1 --mode threads=2 --pair \\
        --start 5e-4 --state FILE.npz --rounds 24 --chunk 20 --marks chunks.txt [--core BUILD/_core...so]
    python experiments/benchmarks/chunk_profile.py perf.data chunks.txt [--hz 1999] [--top 25]
        [--compare threads=2 --against pair]

interleaved_ab.py --marks writes every timed chunk's mode, first and last instant on CLOCK_MONOTONIC
and steps; with -k CLOCK_MONOTONIC perf stamps its samples on the same clock, so each sample falls in
one chunk (or between chunks, and is left out). Per kind of chunk this prints the steps, the wall time
and the CPU per step (samples over the sampling rate), and then, function by function, the CPU per
step in the chunks of --compare against those of --against and the difference, largest first;
libgomp's samples count as one row (the threads waiting for each other). A pair chunk's samples are
those of the simulation's own thread, the process's main thread (its companions step on other
threads), so that both sides are one simulation's work: divided over the threads of --compare, or
undivided beside its copies. The chunks of both kinds alternate within the same rounds, so the host's
minute-to-minute changes fall on both (docs/performance.md "Twenty-eighth part"). Built with symbols
(RelWithDebInfo), the kernel's functions have their names. A benchmark tool: it asserts nothing.
"""
from __future__ import annotations

import argparse
import bisect
import collections
import subprocess
from pathlib import Path
from typing import NamedTuple


class Chunk(NamedTuple):
    label: str
    begin: float
    end: float
    steps: int


def read_chunks(path: Path) -> list[Chunk]:
    """The chunks of an interleaved_ab.py --marks file, in time order."""
    chunks = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        try:
            label, begin, end, steps = fields[0], float(fields[1]), float(fields[2]), int(fields[3])
        except (IndexError, ValueError):
            raise SystemExit(f"chunk_profile: {path} line {number}: got {line!r}; expected "
                             "'MODE BEGIN END STEPS' as interleaved_ab.py --marks writes it") from None
        if not (end > begin and steps > 0):
            raise SystemExit(f"chunk_profile: {path} line {number}: got {line!r}; expected END > BEGIN and STEPS > 0")
        chunks.append(Chunk(label, begin, end, steps))
    if not chunks:
        raise SystemExit(f"chunk_profile: {path} holds no chunk; expected the --marks file of an interleaved_ab.py run")
    chunks.sort(key=lambda c: c.begin)
    for a, b in zip(chunks, chunks[1:]):
        if b.begin < a.end:
            raise SystemExit(f"chunk_profile: {path}: the chunks at {a.begin} and {b.begin} overlap; "
                             "expected the chunks of one run")
    return chunks


def function_of(symbol_and_dso: str) -> str:
    """A sample's function: libgomp as one row, else the symbol without its arguments."""
    if "libgomp" in symbol_and_dso:
        return "libgomp"
    symbol = symbol_and_dso.rsplit(" (", 1)[0] if symbol_and_dso.endswith(")") else symbol_and_dso
    anonymous = "otm::(anonymous namespace)::"
    if symbol.startswith(anonymous):
        return anonymous + symbol[len(anonymous):].split("(")[0]
    return symbol.split("(")[0] or "?"


def attribute(samples, chunks: list[Chunk]) -> dict[str, collections.Counter]:
    """Per chunk label, the samples per function: samples are (pid, tid, time, function); a pair
    chunk keeps only its process's main thread (tid == pid), the simulation's own."""
    begins = [c.begin for c in chunks]
    counts: dict[str, collections.Counter] = {c.label: collections.Counter() for c in chunks}
    for pid, tid, stamp, function in samples:
        i = bisect.bisect_right(begins, stamp) - 1
        if i < 0 or stamp > chunks[i].end:
            continue
        if chunks[i].label == "pair" and tid != pid:
            continue
        counts[chunks[i].label][function] += 1
    return counts


def read_samples(perf_data: Path):
    """(pid, tid, time, function) of every sample of a perf.data file."""
    try:
        done = subprocess.run(["perf", "script", "-i", str(perf_data), "-F", "pid,tid,time,ip,sym,dso", "--no-inline"],
                              capture_output=True, text=True)
    except FileNotFoundError:
        raise SystemExit("chunk_profile: no perf command; expected Linux perf (the one that recorded the profile)") from None
    if done.returncode != 0:
        raise SystemExit(f"chunk_profile: perf script could not read {perf_data}: {done.stderr.strip()[-300:]}")
    text = done.stdout
    samples = []
    for line in text.splitlines():
        fields = line.split(None, 3)
        if len(fields) < 3 or "/" not in fields[0]:
            continue
        pid, tid = (int(x) for x in fields[0].split("/"))
        stamp = float(fields[1].rstrip(":"))
        rest = fields[3] if len(fields) > 3 else "?"  # (after the address: the symbol and the dso)
        samples.append((pid, tid, stamp, function_of(rest)))
    return samples


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("perf_data", type=Path)
    ap.add_argument("marks", type=Path, help="the --marks file of the same interleaved_ab.py run")
    ap.add_argument("--hz", type=float, default=1999.0, help="the sampling rate given to perf record -F")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--compare", default="threads=2", help="the kind of chunk to compare (a mode, or pair)")
    ap.add_argument("--against", default="pair", help="the kind of chunk it is compared against")
    args = ap.parse_args()
    for name, path in (("perf_data", args.perf_data), ("marks", args.marks)):
        if not path.is_file():
            ap.error(f"{name}: got {str(path)!r}; expected an existing file")
    if not (args.hz > 0.0 and args.top >= 1):
        ap.error(f"--hz {args.hz}, --top {args.top}: expected a rate > 0 and a count >= 1")
    chunks = read_chunks(args.marks)
    labels = sorted({c.label for c in chunks})
    for option, label in (("--compare", args.compare), ("--against", args.against)):
        if label not in labels:
            ap.error(f"{option}: got {label!r}; expected one of the chunks' kinds in {args.marks}: {', '.join(labels)}")
    counts = attribute(read_samples(args.perf_data), chunks)
    steps = collections.Counter()
    wall = collections.Counter()
    for c in chunks:
        steps[c.label] += c.steps
        wall[c.label] += c.end - c.begin

    def per_step(label: str, n: float) -> float:
        return 1e3 * n / args.hz / steps[label]

    for label in labels:
        cpu = per_step(label, sum(counts[label].values()))
        print(f"{label}: {steps[label]} steps, {1e3 * wall[label] / steps[label]:.2f} ms wall and {cpu:.2f} ms CPU per step"
              + (" (the simulation's own thread)" if label == "pair" else ""), flush=True)
    a, b = counts[args.compare], counts[args.against]
    for option, label, samples in (("--compare", args.compare, a), ("--against", args.against, b)):
        if not samples:
            raise SystemExit(f"chunk_profile: {option} {label}: no sample of the profile falls in its chunks; expected "
                             "a perf record -k CLOCK_MONOTONIC of the run that wrote the marks")
    total_a, total_b = per_step(args.compare, sum(a.values())), per_step(args.against, sum(b.values()))
    print(f"CPU per step, {args.compare} over {args.against}: {total_a:.2f} / {total_b:.2f} = {total_a / total_b:.3f}; "
          f"without libgomp {total_a - per_step(args.compare, a['libgomp']):.2f} / "
          f"{total_b - per_step(args.against, b['libgomp']):.2f}", flush=True)
    rows = sorted(((per_step(args.compare, a[f]) - per_step(args.against, b[f]), f) for f in set(a) | set(b)),
                  reverse=True)
    print(f"  {'difference':>10} {args.compare:>10} {args.against:>10}  ms CPU per step, function", flush=True)
    # The largest differences, and a few of the most negative (what runs shorter divided).
    shown = rows[:args.top] + ([] if len(rows) <= 2 * args.top else rows[-max(1, args.top // 5):])
    for difference, f in shown:
        print(f"  {difference:+10.3f} {per_step(args.compare, a[f]):10.3f} {per_step(args.against, b[f]):10.3f}  {f}",
              flush=True)


if __name__ == "__main__":
    main()
