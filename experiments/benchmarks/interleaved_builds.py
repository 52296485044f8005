"""Two builds of the kernel in one process, each advancing its own simulation of the same state, in
alternating chunks of steps.

    python experiments/benchmarks/interleaved_builds.py --baseline BASE/_core...so [--core PATH/_core...so]
        [--swapped BASE_PLAIN/_core...so CORE_ISOLATED/_core...so]
        [--threads 2] [--start 5e-5] [--state FILE.npz] [--full] [--scale S] [--rounds 24] [--chunk 20] [--seed 0]

The baseline is a build with its own pybind11 registry, so that its types do not clash with the
other build's (two builds of the same bindings in one process otherwise stop with "type ... is
already registered"): from a checkout of the baseline's revision in BASE,

    cmake -S BASE -B BASE/build -DSKBUILD=ON -DOTM_PYBIND11_ISOLATE=ON \\
        -Dpybind11_DIR=$(python -m pybind11 --cmakedir) -DCMAKE_PREFIX_PATH=$(python -m cmeel cmake)
    cmake --build BASE/build        # BASE/build/bindings/_core....so

(that option changes nothing but the registry's name). The other build is the installed otmfrac._core, or
--core. Each builds the paper scene (the half model at the paper's resolution, as paper_scene_bench.py, or
with --full the whole beam, and with --scale S every mesh length times S, as interleaved_ab.py)
and brings it to --start (from the saved state when given); then every round times --chunk steps of
each build, in an order drawn at random per round (--seed), one untimed step before each chunk.

Why: run after run (ab_builds.py) the host of this project's machine changes its speed by more than a
change to the kernel moves it, and interleaved_ab.py alternates settings of one build only. Here
both kernels meet the same minutes of the host, step for step. Printed: each build's median step and,
over the rounds, the median and quartiles of the ratio of the chunks' median steps (the build over
the baseline), and whether the two simulations ended in the same state (the state hash of
paper_scene_bench.py): two kernels meant to give the same bits must, and two that part do different work
after a while, which the ratio then includes.

The two roles are not alike: a build compared with an isolated copy of the same source read 1.017,
0.987 and 0.992 from the three states (session 32) and 1.033 from the moving one (session 33), so a
change of 1-2 % is within what the roles alone give. With --swapped, the comparison is run a second
time in a new process with the roles exchanged: the baseline's source built without the option
(BASE_PLAIN) as the build, and the build's source built with it (CORE_ISOLATED) as the baseline.
Whatever factor the roles contribute appears in the first ratio and inverted in the second, so the
geometric mean sqrt(first / second) is the build over the baseline without it, and sqrt(first *
second) is the roles' factor, both printed. A benchmark: it asserts nothing.
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import random
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_scene_bench as bench  # noqa: E402


def load_isolated(path: Path):
    """The extension module at `path` loaded beside otmfrac._core (under another name)."""
    spec = importlib.util.spec_from_file_location("otm_baseline._core", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as error:
        if "already registered" not in str(error):
            raise
        raise SystemExit(f"interleaved_builds.py: --baseline {path}: {error}; expected a build with its own "
                         "pybind11 registry (configure it with -DOTM_PYBIND11_ISOLATE=ON)") from None
    return module


def simulation(core, scene, start: float, state: Path | None):
    """The scene brought to `start` by `core` (the runner builds with whichever module is otmfrac._core)."""
    import otmfrac
    sys.modules["otmfrac._core"] = core
    otmfrac._core = core
    return bench.prepare(scene, 5, start, state)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", type=Path, required=True, metavar="PATH",
                    help="the reference build of otmfrac._core, configured with -DOTM_PYBIND11_ISOLATE=ON")
    ap.add_argument("--core", type=Path, default=None, metavar="PATH",
                    help="the build compared with it (default: the installed otmfrac._core)")
    ap.add_argument("--swapped", type=Path, nargs=2, default=None, metavar=("BASE_PLAIN", "CORE_ISOLATED"),
                    help="the same two sources built the other way round: the comparison again with the roles "
                         "exchanged, and the geometric mean of the two")
    bench.add_alternation_arguments(ap, rounds=24, chunk=20, threads=2, unit="build")
    args = ap.parse_args()
    paths = [("--baseline", args.baseline), ("--core", args.core)]
    if args.swapped is not None:
        paths += [("--swapped BASE_PLAIN", args.swapped[0]), ("--swapped CORE_ISOLATED", args.swapped[1])]
        if args.core is None:
            ap.error("--swapped: expected --core as well (the installed module has no isolated twin to name)")
    for key, path in paths:
        if path is not None and not path.is_file():
            ap.error(f"{key}: got {str(path)!r}; expected the file of a build of otmfrac._core")
    if args.core is not None and args.core.resolve() == args.baseline.resolve():
        ap.error(f"--core and --baseline: both {str(args.baseline)!r}; expected two different builds")
    if args.swapped is not None and args.swapped[0].resolve() == args.swapped[1].resolve():
        ap.error(f"--swapped: both {str(args.swapped[0])!r}; expected two different builds")
    bench.check_alternation_arguments(ap, args)

    build = bench.load_core(None if args.core is None else str(args.core))
    baseline = load_isolated(args.baseline)
    scene = bench.paper_scene(args.full, args.scale)
    names = ("baseline", "build")
    cores = {"baseline": baseline, "build": build}
    for core in cores.values():
        core.set_num_threads(args.threads)
    # (the build's last: otmfrac._core is the build again afterwards)
    sims = {name: simulation(cores[name], scene, args.start, args.state) for name in names}

    chunk_median_ms: dict[str, list[float]] = {name: [] for name in names}
    order_of_rounds = random.Random(args.seed)
    for _ in range(args.rounds):
        order = list(names)
        order_of_rounds.shuffle(order)
        for name in order:
            sim = sims[name]
            sim.advance(sim.time + sim.dt_next * 0.5)  # untimed
            chunk = []
            for _ in range(args.chunk):
                t0 = time.perf_counter()
                sim.advance(sim.time + sim.dt_next * 0.5)  # one step
                chunk.append(1e3 * (time.perf_counter() - t0))
            chunk_median_ms[name].append(statistics.median(chunk))
    ratios = [b / a for a, b in zip(chunk_median_ms["baseline"], chunk_median_ms["build"])]
    q = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else [ratios[0]] * 3
    hashes = {name: bench.state_hash(sims[name]) for name in names}
    print(f"{args.rounds} rounds of {args.chunk} steps per build in random order (seed {args.seed}) on "
          f"{args.threads} thread(s) from t = {args.start:g} s ({sims['build'].n_points} points)", flush=True)
    print(f"  baseline {args.baseline}: median chunk step {statistics.median(chunk_median_ms['baseline']):.2f} ms",
          flush=True)
    print(f"  build {args.core or 'installed'}: median chunk step {statistics.median(chunk_median_ms['build']):.2f} ms; "
          f"over the baseline {statistics.median(ratios):.3f} (quartiles {q[0]:.3f}-{q[2]:.3f})", flush=True)
    same = hashes["baseline"] == hashes["build"] and sims["baseline"].step == sims["build"].step
    print(f"  final states: {'the same' if same else 'different'} (hashes {hashes['baseline']} / {hashes['build']}, "
          f"steps {sims['baseline'].step} / {sims['build'].step})", flush=True)
    if args.swapped is not None:
        swapped_ratio(args, statistics.median(ratios))


def swapped_ratio(args, first: float) -> None:
    """The comparison with the roles exchanged, in a new process (a second build without the option
    cannot be loaded beside the first), and the geometric means of the two ratios."""
    command = [sys.executable, str(Path(__file__).resolve()), "--baseline", str(args.swapped[1]),
               "--core", str(args.swapped[0]), "--threads", str(args.threads), "--start", repr(args.start),
               "--scale", repr(args.scale), "--rounds", str(args.rounds), "--chunk", str(args.chunk),
               "--seed", str(args.seed)]
    if args.full:
        command.append("--full")
    if args.state is not None:
        command += ["--state", str(args.state)]
    done = subprocess.run(command, capture_output=True, text=True)
    found = re.search(r"over the baseline ([0-9.]+)", done.stdout)
    if done.returncode != 0 or found is None:
        raise SystemExit(f"interleaved_builds.py: the swapped comparison failed (status {done.returncode}):\n"
                         f"{done.stdout}{done.stderr}")
    second = float(found.group(1))  # the baseline's source over the build's
    print("  roles exchanged (--swapped):", flush=True)
    for line in done.stdout.splitlines():
        print(f"  {line}", flush=True)
    print(f"  build over baseline, both roles: {math.sqrt(first / second):.3f} (the ratios {first:.3f} and "
          f"{second:.3f}; the roles' own factor {math.sqrt(first * second):.3f})", flush=True)


if __name__ == "__main__":
    main()
