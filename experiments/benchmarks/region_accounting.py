"""Each OpenMP region's time per step: one thread, divided over N, and N undivided copies at once.

    python experiments/benchmarks/region_accounting.py [--threads 2] [--start 5e-4] [--state FILE.npz]
        [--rounds 12] [--chunk 20] [--seed 0] [--top 14] [--keep DIR] [--core PATH/_core...so]

Every chunk of --chunk steps runs from the same saved state (the state at --start, as
paper_scene_bench.py builds it, after five steps), under one of four modes, every mode once per round
in an order drawn at random for that round (--seed):
  solo        the simulation on one thread;
  divided     the simulation on --threads threads, the way it runs;
  pair        --threads copies at once, each on one thread (Python threads of their own; the
              extension releases the GIL), each left to run at its own pace;
  in step     the same copies, all starting every step together (a barrier per step), so that they
              run the same phases at the same moments, as the divided threads do.
region_accounting.c, loaded with LD_PRELOAD (this script builds it with the C compiler `cc` and
restarts itself with it), adds up per parallel region the wall time, each thread's time in the
region's body and, of that, its time waiting in barriers and critical sections; and the time between
one region's join and the next fork (serial code, while the other threads idle). No sampling: the
numbers are times, to a microsecond per step.

Printed, per region (the largest first): one copy's working time per step (the threads' time in the
region less their waits, all threads together in the divided mode) in each mode, and over solo. The
pair's and in step's ratios are what the host does to N busy vCPUs for this very work (N copies
cannot wait for each other); divided over pair is what dividing it costs beyond that. Then the
divided mode's waits per region (its threads' idle time: at the barriers and between their body's
end and the join) and the serial gaps between regions (docs/performance.md "Twenty-ninth part").
With --keep DIR the raw records stay there (one file per mode). The kernel's functions have names
and lines in a build with line tables (RelWithDebInfo); elsewhere they are offsets.
A benchmark tool: it asserts nothing.
"""
from __future__ import annotations

import argparse
import collections
import ctypes
import hashlib
import os
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_scene_bench as bench  # noqa: E402  (beside this file)

SHIM_SOURCE = Path(__file__).resolve().with_name("region_accounting.c")
MODES = ("solo", "divided", "pair", "in step")
PRELOADED = "OTMFRAC_REGION_ACCOUNTING"  # set in the restarted process's environment


class Region(NamedTuple):
    module: str
    offset: str
    calls: int
    wall_ns: int
    busy_ns: tuple[int, ...]    # per place in the team
    waited_ns: tuple[int, ...]  # of busy_ns, in barriers and critical sections

    @property
    def working_ns(self) -> int:
        return sum(b - w for b, w in zip(self.busy_ns, self.waited_ns))

    def idle_ns(self, team: int) -> int:
        """The team's threads' time in the region not working: waits, and the time from a body's
        end (or before its start) to the join."""
        return team * self.wall_ns - self.working_ns


class Gap(NamedTuple):
    module: str
    before: str
    after: str
    count: int
    ns: int


class Records(NamedTuple):
    accounted_ns: int
    regions: dict[tuple[str, str], Region]
    gaps: dict[tuple[str, str, str], Gap]


def read_records(path: Path) -> Records:
    """The records region_accounting_write wrote for one set (a mode)."""
    lines = path.read_text().splitlines()
    head = lines[0].split() if lines else []
    if len(head) != 4 or head[0] != "accounted" or head[2] != "threads":
        raise ValueError(f"{path}: first line {lines[0] if lines else ''!r}; expected 'accounted NS threads T'")
    threads = int(head[3])
    regions: dict[tuple[str, str], Region] = {}
    gaps: dict[tuple[str, str, str], Gap] = {}
    for number, line in enumerate(lines[1:], start=2):
        f = line.split()
        if f and f[0] == "region" and len(f) == 5 + 2 * threads:
            times = [int(x) for x in f[5:]]
            regions[(f[1], f[2])] = Region(f[1], f[2], int(f[3]), int(f[4]), tuple(times[0::2]), tuple(times[1::2]))
        elif f and f[0] == "gap" and len(f) == 6:
            gaps[(f[1], f[2], f[3])] = Gap(f[1], f[2], f[3], int(f[4]), int(f[5]))
        else:
            raise ValueError(f"{path}:{number}: {line!r}; expected a region line of {5 + 2 * threads} fields "
                             "or a gap line of 6")
    return Records(int(head[1]), regions, gaps)


NAME_WIDTH = 54  # the report's region-name columns: a list_ascending<caller#n> name and its file:line
FUNCTION_NOISE = re.compile(r"\(.*|\s*\[clone.*")
# A template's regions (list_ascending's, one per caller) differ only in the lambda they take: named
# by the function that wrote it and the lambda's number there, list_ascending<add_crack_mass#2>.
LAMBDA_ARGUMENT = re.compile(r"<[\w:]*?(\w+)\([^()]*\)(?: const)?::\{lambda\([^()]*\)#(\d+)\}>")
RETURN_TYPE = re.compile(r"^[\w:<>]+ (?=[\w:]+(?:<[^<>]*>)?\()")


def short_function_name(function: str) -> str:
    """addr2line's demangled name without namespaces, return type and arguments."""
    function = function.replace("(anonymous namespace)::", "").replace("otm::Simulation::", "").replace("otm::", "")
    function = LAMBDA_ARGUMENT.sub(r"<\1#\2>", function)
    function = RETURN_TYPE.sub("", function)
    return FUNCTION_NOISE.sub("", function)


def region_names(modules: dict[str, set[str]]) -> dict[tuple[str, str], str]:
    """'function file:line' per (module, offset), by addr2line; the offset where it knows nothing."""
    names: dict[tuple[str, str], str] = {}
    for module, offsets in modules.items():
        ordered = sorted(offsets)
        text = ""
        if module != "?" and shutil.which("addr2line") and Path(module).exists():
            text = subprocess.run(["addr2line", "-f", "-C", "-e", module, *ordered],
                                  capture_output=True, text=True).stdout
        lines = text.splitlines()
        for i, offset in enumerate(ordered):
            function, place = (lines[2 * i], lines[2 * i + 1]) if len(lines) >= 2 * len(ordered) else ("??", "??")
            if function == "??":
                names[(module, offset)] = f"{Path(module).name}+{offset}"
                continue
            names[(module, offset)] = f"{short_function_name(function)} {place.rsplit('/', 1)[-1].split(' ')[0]}"
    return names


class RegionRow(NamedTuple):
    key: tuple[str, str]
    working_us: dict[str, float]  # per mode: one copy's working time per step
    idle_us: float                # divided: its threads' idle time per step
    wall_us: float                # divided: the region's wall time per step


def region_rows(records: dict[str, Records], steps: dict[str, int], team: int) -> list[RegionRow]:
    """Per region, largest solo time first. steps: per mode the steps its records hold (the pair modes'
    steps are every copy's: one copy's time is the records' over them)."""
    keys = set().union(*(r.regions for r in records.values()))
    rows = []
    for key in keys:
        working = {}
        for mode, r in records.items():
            region = r.regions.get(key)
            working[mode] = 1e-3 * region.working_ns / steps[mode] if region else 0.0
        divided = records.get("divided", Records(0, {}, {})).regions.get(key)
        idle = 1e-3 * divided.idle_ns(team) / steps["divided"] if divided else 0.0
        wall = 1e-3 * divided.wall_ns / steps["divided"] if divided else 0.0
        rows.append(RegionRow(key, working, idle, wall))
    return sorted(rows, key=lambda row: -row.working_us.get("solo", 0.0))


def serial_us(records: Records, steps: int) -> float:
    """Per step, the time between regions (one thread works, the others idle): accounted less the regions' walls."""
    return 1e-3 * (records.accounted_ns - sum(r.wall_ns for r in records.regions.values())) / steps


def shim_library(cache: Path | None = None) -> Path:
    """region_accounting.c built with `cc` ($CC) into `cache` (default: the user's cache directory), named
    by the source's hash."""
    source = SHIM_SOURCE.read_bytes()
    if cache is None:
        cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "otmfrac" / "region_accounting"
    library = cache / f"region_accounting-{hashlib.blake2b(source, digest_size=8).hexdigest()}.so"
    if library.exists():
        return library
    compiler = shutil.which(os.environ.get("CC", "cc"))
    if compiler is None:
        raise SystemExit(f"region_accounting: no C compiler ({os.environ.get('CC', 'cc')!r} not on PATH) to build "
                         f"{SHIM_SOURCE}")
    cache.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=cache) as scratch:
        partial = Path(scratch) / library.name
        built = subprocess.run([compiler, "-O2", "-shared", "-fPIC", "-o", str(partial), str(SHIM_SOURCE),
                                "-ldl", "-lpthread"], capture_output=True, text=True)
        if built.returncode != 0:
            raise SystemExit(f"region_accounting: {compiler} could not build {SHIM_SOURCE}:\n{built.stderr}")
        partial.replace(library)
    return library


def restart_preloaded() -> None:
    """Runs this script again with the shim preloaded (it must come before libgomp)."""
    library = shim_library()
    environment = dict(os.environ)
    environment["LD_PRELOAD"] = ":".join(filter(None, [str(library), environment.get("LD_PRELOAD", "")]))
    environment[PRELOADED] = str(library)
    sys.stdout.flush()
    os.execve(sys.executable, [sys.executable, *sys.argv], environment)


def shim_interface() -> ctypes.CDLL:
    lib = ctypes.CDLL(None)
    if not hasattr(lib, "region_accounting_start"):
        raise SystemExit(f"region_accounting: {os.environ.get(PRELOADED)} is not loaded in this process "
                         "(LD_PRELOAD was dropped?)")
    lib.region_accounting_start.argtypes = [ctypes.c_int]
    lib.region_accounting_write.argtypes = [ctypes.c_char_p, ctypes.c_int]
    return lib


def run_modes(args, core, lib) -> tuple[dict[str, list[float]], int]:
    """The rounds; returns per mode each chunk's ms per step (a pair mode's: at the copies' summed rate), and the points."""
    scene = bench.paper_scene(args.full, args.scale)
    core.set_num_threads(args.threads)
    sims = [bench.prepare(scene, 5, args.start, args.state) for _ in range(args.threads)]
    start_state = sims[0].save_state()
    order_of_rounds = random.Random(args.seed)
    chunk_ms: dict[str, list[float]] = {mode: [] for mode in MODES}

    def step(sim) -> None:
        lib.region_accounting_step_boundary()
        sim.advance(sim.time + sim.dt_next * 0.5)

    def undivided(mode: str) -> None:
        core.set_num_threads(1 if mode == "solo" else args.threads)
        sim = sims[0]
        sim.load_state(start_state)
        step(sim)  # untimed: the blocks' rows and lists are rebuilt after a load
        lib.region_accounting_start(MODES.index(mode))
        begin = time.perf_counter()
        for _ in range(args.chunk):
            step(sim)
        chunk_ms[mode].append(1e3 * (time.perf_counter() - begin) / args.chunk)
        lib.region_accounting_stop()

    def copies(mode: str) -> None:
        in_step = threading.Barrier(args.threads) if mode == "in step" else None
        # Accounting starts once every copy has loaded the state and made its untimed step.
        ready = threading.Barrier(args.threads, action=lambda: lib.region_accounting_start(MODES.index(mode)))
        elapsed = [0.0] * args.threads
        failures: list[BaseException] = []

        def copy(i: int) -> None:
            try:
                core.set_num_threads(1)  # (each Python thread's own OpenMP team)
                sims[i].load_state(start_state)
                step(sims[i])
                ready.wait()
                begin = time.perf_counter()
                for _ in range(args.chunk):
                    if in_step is not None:
                        in_step.wait()
                    step(sims[i])
                elapsed[i] = time.perf_counter() - begin
            except BaseException as error:  # noqa: BLE001  (re-raised below)
                failures.append(error)
                ready.abort()
                if in_step is not None:
                    in_step.abort()

        others = [threading.Thread(target=copy, args=(i,)) for i in range(1, args.threads)]
        for other in others:
            other.start()
        copy(0)
        for other in others:
            other.join()
        lib.region_accounting_stop()
        if failures:
            raise RuntimeError(f"a copy of the {mode} chunk failed: {failures[0]!r}") from failures[0]
        # A copy's step at the copies' throughput, not the first copy's alone (bench.divided_step).
        chunk_ms[mode].append(1e3 * len(elapsed) * bench.divided_step(elapsed) / args.chunk)

    for _ in range(args.rounds):
        order = list(MODES)
        order_of_rounds.shuffle(order)
        for mode in order:
            (undivided if mode in ("solo", "divided") else copies)(mode)
    return chunk_ms, sims[0].n_points


def report(records: dict[str, Records], chunk_ms: dict[str, list[float]], args, points: int) -> None:
    n = args.threads
    steps = {mode: args.rounds * args.chunk * (n if mode in ("pair", "in step") else 1) for mode in MODES}
    print(f"{args.rounds} rounds of {args.chunk} steps per mode in random order (seed {args.seed}), every chunk "
          f"from the state at t = {args.start:g} s ({points} points); {n} threads / copies")
    print("  ms per step over the rounds (for pair and in step a copy's at their summed rate): median and mean, and the median of its "
          "ratio to solo in the same round")
    for mode in MODES:
        ratios = [a / b for a, b in zip(chunk_ms[mode], chunk_ms["solo"])]
        print(f"    {mode:8s} {statistics.median(chunk_ms[mode]):7.2f} {statistics.fmean(chunk_ms[mode]):7.2f}   "
              f"{statistics.median(ratios):.3f}")
    rows = region_rows(records, steps, n)
    modules: dict[str, set[str]] = collections.defaultdict(set)
    for r in records.values():
        for region in r.regions.values():
            modules[region.module].add(region.offset)
        for gap in r.gaps.values():
            modules[gap.module].update((gap.before, gap.after))
    names = region_names(modules)
    print("  per region: one copy's working time (us per step; divided: its threads together), then over solo,")
    print("  and the divided mode's idle time (its threads', us per step)")
    print(f"    {'region':{NAME_WIDTH}s} {'solo':>8s} {'divided':>8s} {'pair':>8s} {'in step':>8s}   {'divided':>7s} "
          f"{'pair':>6s} {'in step':>7s}  {'idle':>6s}")
    for row in rows[:args.top]:
        solo = row.working_us["solo"]
        times = " ".join(f"{row.working_us[m]:8.1f}" for m in MODES[1:])
        ratios = " ".join(f"{row.working_us[m] / solo:7.3f}" if solo else f"{'-':>7s}" for m in MODES[1:])
        print(f"    {names.get(row.key, row.key[1])[:NAME_WIDTH]:{NAME_WIDTH}s} {solo:8.1f} {times}   {ratios}  {row.idle_us:6.1f}")
    total = {m: sum(row.working_us[m] for row in rows) for m in MODES}
    print(f"    {'all regions':{NAME_WIDTH}s} {total['solo']:8.1f} " + " ".join(f"{total[m]:8.1f}" for m in MODES[1:]) + "   "
          + " ".join(f"{total[m] / total['solo']:7.3f}" for m in MODES[1:]))
    print(f"  divided over pair, all regions' working time: {total['divided'] / total['pair']:.3f}; "
          f"over in step: {total['divided'] / total['in step']:.3f}")
    divided = records["divided"]
    idle = sum(row.idle_us for row in rows)
    cpu = total["divided"] + idle
    serial = serial_us(divided, steps["divided"])
    wall = 1e-3 * divided.accounted_ns / steps["divided"]
    print(f"  divided: idle in regions {idle:.0f} us per step ({100 * idle / cpu:.1f} % of its threads' time in "
          f"them); between regions {serial:.0f} us per step of wall ({100 * serial / wall:.1f} %) with one thread")
    print("  the divided mode's longest serial gaps (us per step), after one region and before the next:")
    gaps = sorted(divided.gaps.values(), key=lambda g: -g.ns)[:8]
    for gap in gaps:
        print(f"    {1e-3 * gap.ns / steps['divided']:7.1f}  after {names.get((gap.module, gap.before), gap.before)[:NAME_WIDTH]:{NAME_WIDTH}s}"
              f" before {names.get((gap.module, gap.after), gap.after)[:NAME_WIDTH]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    bench.add_alternation_arguments(ap, rounds=12, chunk=20, threads=2, unit="mode")
    ap.add_argument("--top", type=int, default=14, help="regions to print")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR", help="keep the records (one file per mode) in DIR")
    ap.add_argument("--core", default=None, help="path of another build of otmfrac._core")
    args = ap.parse_args()
    bench.check_alternation_arguments(ap, args)
    if args.threads < 2:
        ap.error(f"--threads {args.threads}: expected 2 or more (one thread is the solo mode)")
    if args.threads > 8:
        ap.error(f"--threads {args.threads}: expected at most 8 (region_accounting.c keeps 8 places per team)")
    if args.top < 1:
        ap.error(f"--top {args.top}: expected an integer >= 1")
    if args.keep is not None and not args.keep.is_dir():
        ap.error(f"--keep: got {str(args.keep)!r}; expected an existing directory")
    if PRELOADED not in os.environ:
        restart_preloaded()
    lib = shim_interface()
    core = bench.load_core(args.core)
    lib.region_accounting_reset()
    chunk_ms, points = run_modes(args, core, lib)
    keep = args.keep or Path(tempfile.mkdtemp(prefix="region_accounting-"))
    records = {}
    for mode in MODES:
        path = keep / f"{mode.replace(' ', '_')}.txt"
        if lib.region_accounting_write(str(path).encode(), MODES.index(mode)) != 0:
            raise SystemExit(f"region_accounting: could not write {path}")
        records[mode] = read_records(path)
    if args.keep is None:
        shutil.rmtree(keep)
    report(records, chunk_ms, args, points)


if __name__ == "__main__":
    main()
