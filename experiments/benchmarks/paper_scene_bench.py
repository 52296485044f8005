"""Times the full step of the drop-weight scene at the paper's resolution, by phase.

    python experiments/benchmarks/paper_scene_bench.py [--threads 1] [--warmup 20] [--steps 40]
        [--set KEY=VALUE ...] [--coarse] [--scale 1,0.8,0.63] [--core PATH/_core.so] [--repeat 1]
        [--start T [--state FILE.npz]]

The scene is experiments/scenes/drop_weight_hsc.yaml with the paper's mesh (h 2 mm, h_far 16 mm,
refine_halfwidth 3 mm: 77,656 points, 16,301 nodes; the mesh is cached by the discretiser, so only the
first run meshes). Contact, gravity and eigen-erosion are on, as in a real run. After `--warmup` steps
(the warm start of lambda settles, the hammer is in contact) it times `--steps` steps and prints:
ms per step (wall and process CPU), us per point and step, the phases of Simulation.timers() (since
session 17 shape_functions includes the nodal sums, made in the same pass; scatter is then the
momentum re-lumping and the rebuild steps' separate sums), the
Newton iterations per point and step (over the timed steps, and over all steps since t = 0), the mean number of
nonzero shape functions per point, support-list rebuilds (and the updates at which the fast-node test
kept the lists past the skin bound), peak RSS, the ratio of the step's wall time
to the fixed numpy reference kernel of step_benchmark.py timed in the same run, and a state hash
(BLAKE2 over node positions, velocities and the intact points' F): two builds or thread counts that print the same hash
computed bitwise the same run.

`--start T` times the steps after simulated time T instead of after t = 0: past the first failure
(about 0.09 ms at the paper's resolution) the step pays for the crack too (support pruning, the
re-evaluated shape functions, the post-failure time step), which the intact steps do not show.
`--state FILE.npz` keeps the state reached at T (Simulation.save_state) so that later runs of the same
scene, overrides and T load it instead of running up to T again; the file records those three and the
checkpoint format, and is refused for any other.

`--perf-control FIFO` writes `enable` to FIFO before the timed steps and `disable` after them, for
`perf record -D -1 --control=fifo:FIFO`: the profile then holds the timed steps only, not the meshing,
the loading of the state or its re-derivation (experiments/benchmarks/spin_attribution.py reads it).

Before and after the timed steps it measures the cache-line round trip between two OpenMP threads
(otmfrac._core.thread_round_trip_ns): on a virtual machine it says where the host put the two vCPUs at
that moment, which moves the two-thread step by about a fifth (on this project's machines about 70 ns
when they share a last-level cache, 300-370 ns when they do not: docs/performance.md "Twentieth
part"), so that runs of two builds or thread counts can be compared like with like.

With more than one thread it also times the core's parallel_probe (otm/parallel.hpp) before and after
the timed steps, on one thread and on as many as the steps use: an ideally divided load of arithmetic
and of a memory stream, whose time on the threads over its time on one is what the host gives the
extra threads at that moment (0.50 on two threads is all of the second one; docs/performance.md
"Twenty-seventh part"), so that a two-thread time says what the machine gave while it ran.

`--core` loads another build of the extension (for A/B comparisons of kernel builds made from
`git archive` snapshots, docs/performance.md), in place of the installed otmfrac._core.
A benchmark, never a test: the machine is shared, so compare ratios and medians of interleaved runs.
"""
from __future__ import annotations

import argparse
import gc
import hashlib
import importlib.util
import itertools
import random
import re
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENE = HERE.parent / "scenes" / "drop_weight_hsc.yaml"
# The paper's mesh: h 2 mm at the mid-section (Section 3 of the paper), graded to 16 mm, refined over +-3 mm.
PAPER_H, PAPER_H_FAR, PAPER_REFINE_HALFWIDTH = 0.002, 0.016, 0.003
# The half model with the fracture band raised to 98 mm: the paper-resolution setting the benchmarks of
# issue 6 time (README's 1 ms command), as `--set` overrides.
HALF_MODEL_OVERRIDES = ["symmetry=[y]", "materials.hsc.fracture.region.max=[0.015,0.06,0.098]"]


def paper_mesh(scale: float = 1.0) -> list[str]:
    """Overrides for the paper's mesh with every length scaled by `scale` (points go as scale^-3)."""
    return [f"bodies.beam.mesh.h={PAPER_H * scale!r}", f"bodies.beam.mesh.h_far={PAPER_H_FAR * scale!r}",
            f"bodies.beam.mesh.refine_halfwidth={PAPER_REFINE_HALFWIDTH * scale!r}"]


def paper_scene(full: bool = False, scale: float = 1.0):
    """The paper scene at its resolution times `scale`: the half model, or with `full` the whole beam."""
    import otmfrac
    return otmfrac.scene.load_scene(SCENE, paper_mesh(scale) + ([] if full else HALF_MODEL_OVERRIDES))


def add_alternation_arguments(ap, rounds: int, chunk: int, threads: int, unit: str) -> None:
    """The options of the scripts that alternate chunks of steps in one process (interleaved_ab.py,
    interleaved_builds.py): the scene and its start, and the rounds; `unit` names what takes turns."""
    ap.add_argument("--threads", type=int, default=threads,
                    help=f"threads{' where no mode sets them' if unit == 'mode' else ''}")
    ap.add_argument("--start", type=float, default=5e-5, metavar="T", help="simulated start time (s), >= 0")
    ap.add_argument("--full", action="store_true", help="the full model instead of the half")
    ap.add_argument("--scale", type=float, default=1.0, metavar="S",
                    help="the paper's mesh lengths times S (0.63 and 0.48 give about 2.5x and 4x the points)")
    ap.add_argument("--state", type=Path, default=None, metavar="FILE.npz",
                    help="the state at --start, kept and reused as paper_scene_bench.py does")
    ap.add_argument("--rounds", type=int, default=rounds)
    ap.add_argument("--chunk", type=int, default=chunk, help=f"timed steps per {unit} and round")
    ap.add_argument("--seed", type=int, default=0, help="of the rounds' random orders")


def check_alternation_arguments(ap, args) -> None:
    """ap.error for the options of add_alternation_arguments that cannot be run, before anything is built."""
    if not (args.start >= 0.0 and args.scale > 0.0) or args.rounds < 1 or args.chunk < 1 or args.threads < 1:
        ap.error(f"--start {args.start}, --scale {args.scale}, --rounds {args.rounds}, --chunk {args.chunk}, "
                 f"--threads {args.threads}: expected a time >= 0, a scale > 0 and integers >= 1")
    if args.state is not None and args.state.suffix != ".npz":
        ap.error(f"--state: got {str(args.state)!r}; expected a .npz file")


def load_core(path: str | None):
    """The extension module: the installed one, or the build at `path` registered as otmfrac._core."""
    if path is None:
        from otmfrac import _core
        return _core
    spec = importlib.util.spec_from_file_location("otmfrac._core", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules["otmfrac._core"] = module
    import otmfrac
    otmfrac._core = module
    return module


def state_hash(sim) -> str:
    # The intact points' F only (since session 23): a failed point's F carries no stress, and the
    # kernel keeps the one it failed with (earlier builds moved it with gradients nothing read).
    F = np.array(sim.point_F, dtype=float)  # (a copy: the view is the kernel's)
    F[np.asarray(sim.point_failed) != 0] = 0.0
    h = hashlib.blake2b(digest_size=8)
    for a in (sim.node_x, sim.node_v, F):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def state_key(scene, start: float) -> str:
    """What a saved start state depends on: the validated scene (overrides included), the start time and
    the layout of Simulation.save_state (the checkpoint format)."""
    from otmfrac.checkpoint import FORMAT_VERSION
    return hashlib.blake2b(f"{scene.model_dump_json()}|{start!r}|{FORMAT_VERSION}".encode(),
                           digest_size=16).hexdigest()


def reach_start(sim, scene, start: float, state_file: Path | None) -> None:
    """Brings `sim` to simulated time `start`, from `state_file` when it holds this scene's state at `start`."""
    key = state_key(scene, start)
    if state_file is not None and state_file.exists():
        with np.load(state_file) as saved:
            if str(saved["key"]) != key:
                raise SystemExit(f"--state: {state_file} holds the state of another scene or start time "
                                 f"(key {saved['key']}, expected {key}); give another file or delete it")
            sim.load_state({k[len("state/"):]: saved[k] for k in saved.files if k.startswith("state/")})
        return
    sim.advance(start)
    if state_file is not None:
        state = sim.save_state()
        tmp = state_file.with_name(state_file.name + ".part.npz")
        np.savez(tmp, key=np.array(key), **{f"state/{k}": v for k, v in state.items()})
        tmp.replace(state_file)


def perf_control(fifo: Path | None, command: str) -> None:
    if fifo is not None:
        with open(fifo, "w") as f:  # (blocks until perf reads it)
            f.write(command + "\n")


# The line main() prints, for the scripts that run this one (ab_builds.py, thread_ceiling.py).
ROUND_TRIP = re.compile(r"thread round trip \(ns\): (\S+) before, (\S+) after")


def round_trips_in(stdout: str) -> str:
    """'before/after ns' from this script's output; 'n/a' when it printed none."""
    m = ROUND_TRIP.search(stdout)
    return f"{m.group(1)}/{m.group(2)} ns" if m else "n/a"


def thread_round_trip(core) -> float:
    """The cache-line round trip between two OpenMP threads now (ns); nan for a build without the probe."""
    probe = getattr(core, "thread_round_trip_ns", None)
    return probe(20000, 0.5) if probe is not None else float("nan")


# parallel_probe's units per run (otm/parallel.hpp): about 60 ms (arithmetic) and 40 ms (stream) on one thread here.
PROBE_UNITS = {"arithmetic": 1000, "stream": 4000}


def host_ceiling(core, kind: str, threads: int, order: random.Random | None = None) -> float:
    """The core's parallel_probe of `kind` on `threads` threads over one thread, run back to back (in an
    order drawn from `order` when given): what the host gives the extra threads of an ideally divided load
    now (1 / threads is all of them); nan for a build without the probe."""
    if not hasattr(core, "parallel_probe"):
        return float("nan")
    counts = [1, threads]
    if order is not None:
        order.shuffle(counts)
    seconds = {n: core.parallel_probe(kind, PROBE_UNITS[kind], n)[0] for n in counts}
    return seconds[threads] / seconds[1]


def divided_step(copies_steps: list[float]) -> float:
    """One step divided ideally over the vCPUs of one-thread copies that ran at once, each at its own
    step time: 1 / (the sum of their rates). The copies' throughput, which the first copy's time alone
    does not show when the host slows another's vCPU (interleaved_ab.py --pair, region_accounting.py)."""
    return 1.0 / sum(1.0 / t for t in copies_steps)


def prepare(scene, warmup: int, start: float = 0.0, state_file: Path | None = None):
    """A simulation of `scene` brought to `start` (reach_start) and `warmup` steps past it."""
    from otmfrac import runner
    sim = runner.build_model(scene).sim
    sim.initialise()
    if start > 0.0:
        reach_start(sim, scene, start, state_file)
    sim.advance(sim.time + sim.dt_next * (warmup - 0.5))
    return sim


def run_once(scene, steps: int, warmup: int, reference_kernel, start: float = 0.0,
             state_file: Path | None = None, perf_fifo: Path | None = None, core=None) -> dict:
    sim = prepare(scene, warmup, start, state_file)
    threads = core.get_max_threads() if core is not None else 1

    def ceilings_now() -> dict[str, float]:
        return {kind: host_ceiling(core, kind, threads) for kind in PROBE_UNITS} if threads > 1 else {}

    ceilings_before = ceilings_now()
    round_trip_before = thread_round_trip(core)
    t0, step0, newton0 = sim.timers(), sim.step, sim.newton_mean
    parts0 = sim.part_seconds() if hasattr(sim, "part_seconds") else None
    solved0 = getattr(sim, "solve_fraction", 1.0)
    perf_control(perf_fifo, "enable")
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # dt changes little from step to step: aim at the middle of the last step.
    target = sim.time + sim.dt_next * (steps - 0.5)
    sim.advance(target)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    perf_control(perf_fifo, "disable")
    round_trips = (round_trip_before, thread_round_trip(core))
    ceilings_after = ceilings_now()
    ceilings = {kind: (ceilings_before[kind], ceilings_after[kind]) for kind in ceilings_before}
    n = sim.step - step0
    t1 = sim.timers()
    # newton_mean is over every step since t = 0 (one full shape-function pass per step): the
    # window's own mean from the two running means.
    newton = (sim.newton_mean * sim.step - newton0 * step0) / n
    # the same for the fraction of shape functions solved (the rest kept, lme.resolve_strain)
    solved = (getattr(sim, "solve_fraction", 1.0) * sim.step - solved0 * step0) / n
    parts = None
    if parts0 is not None:
        parts = sim.part_seconds()
        if parts.shape == parts0.shape and (parts >= parts0).all():  # (else the parts were cut again)
            parts = parts - parts0
    return dict(sim=sim, steps=n, wall=wall / n, cpu=cpu / n, newton=newton, solved=solved, parts=parts,
                round_trips=round_trips, ceilings=ceilings,
                phases={k: (t1[k] - t0[k]) / n for k in t1}, ref=reference_kernel(sim.n_points))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--coarse", action="store_true", help="the scene's own (coarse) mesh instead of the paper's")
    ap.add_argument("--scale", default="1", metavar="S1,S2,...",
                    help="sizes: the paper's mesh lengths times each factor, in turn (0.8 and 0.63 give "
                         "about 2x and 4x the points); peak RSS is the process's, so give them ascending")
    ap.add_argument("--core", default=None, help="path of another build of otmfrac._core")
    ap.add_argument("--volume-spacing", action="store_true",
                    help="short for --set bodies.beam.mesh.spacing=volume: h_p from the incident "
                         "tetrahedron volumes instead of the mean edge length (docs/performance.md)")
    ap.add_argument("--start", type=float, default=0.0, metavar="T",
                    help="simulated time (s) to reach before the warm-up: past the first failure the step "
                         "pays for the crack too")
    ap.add_argument("--state", type=Path, default=None, metavar="FILE.npz",
                    help="keep the state at --start in this file, and load it from there when it exists")
    ap.add_argument("--perf-control", type=Path, default=None, metavar="FIFO",
                    help="the control FIFO of `perf record -D -1 --control=fifo:FIFO`: enabled over the timed steps only")
    args = ap.parse_args()
    if args.perf_control is not None and not args.perf_control.is_fifo():
        ap.error(f"--perf-control: got {str(args.perf_control)!r}; expected an existing FIFO (mkfifo), "
                 "the one given to perf record --control=fifo:")
    if not args.start >= 0.0:
        ap.error(f"--start: got {args.start}; expected a simulated time >= 0 s")
    if args.state is not None and (args.start == 0.0 or args.state.suffix != ".npz"):
        ap.error(f"--state: got {str(args.state)!r} with --start {args.start}; expected a .npz file and --start > 0")
    if args.state is not None and not args.state.parent.is_dir():
        ap.error(f"--state: got {str(args.state)!r}; expected a file in an existing directory")
    for name, value in (("--steps", args.steps), ("--warmup", args.warmup), ("--repeat", args.repeat),
                        ("--threads", args.threads)):
        if value < 1:
            ap.error(f"{name}: got {value}; expected a positive integer")

    core = load_core(args.core)
    core.set_num_threads(args.threads)
    import otmfrac
    sys.path.insert(0, str(HERE))
    from step_benchmark import reference_kernel

    try:
        scales = [float(v) for v in args.scale.split(",")]
    except ValueError:
        ap.error(f"--scale: got {args.scale!r}; expected comma-separated positive numbers")
    if not all(0.0 < v <= 10.0 for v in scales) or (args.coarse and scales != [1.0]):
        ap.error(f"--scale: got {args.scale!r}; expected factors in (0, 10], and none with --coarse")
    spacing = ["bodies.beam.mesh.spacing=volume"] if args.volume_spacing else []
    runs = [(scale, otmfrac.scene.load_scene(SCENE, ([] if args.coarse else paper_mesh(scale)) + args.overrides
                                             + spacing))
            for scale in scales]
    for (scale, scene), _ in itertools.product(runs, range(args.repeat)):
        state_file = args.state
        if state_file is not None and len(runs) > 1:
            state_file = state_file.with_name(f"{state_file.stem}_scale{scale:g}.npz")
        r = run_once(scene, args.steps, args.warmup, reference_kernel, args.start, state_file, args.perf_control,
                     core)
        sim = r["sim"]
        ms, cpu_ms = 1e3 * r["wall"], 1e3 * r["cpu"]
        print(f"scale {scale:g}: t {sim.time * 1e3:.4f} ms, points {sim.n_points} nodes {sim.n_nodes} threads {args.threads} steps {r['steps']} "
              f"(after {args.warmup}): {ms:.1f} ms/step wall, {cpu_ms:.1f} ms/step CPU, "
              f"{1e3 * ms / sim.n_points:.2f} us/point/step, ratio to reference {r['wall'] / r['ref']:.2f}, "
              f"dt {sim.dt:.4g} s, Newton {r['newton']:.2f}/point/step ({sim.newton_mean:.2f} since t = 0), "
              f"shape functions solved {r['solved']:.3f}/point/step, "
              f"nonzero N {sim.mean_support_size():.1f}/point, rebuilds {sim.support_rebuilds} (lists kept past the skin bound by fast-node checks at {getattr(sim, 'support_fast_node_checks', 'n/a')} updates), failed {int(np.count_nonzero(sim.point_failed))}, "
              f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB, "
              f"hash {state_hash(sim)}", flush=True)
        print("  phases (ms/step): " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in r["phases"].items()), flush=True)
        print("  thread round trip (ns): {:.0f} before, {:.0f} after the timed steps".format(*r["round_trips"]),
              flush=True)
        if r["ceilings"]:
            print(f"  host's ceiling ({args.threads} threads' time over one's of an ideally divided load, "
                  f"{1 / args.threads:.2f} is all of the extra threads): " + "; ".join(
                      f"{kind} {before:.3f} before, {after:.3f} after" for kind, (before, after) in r["ceilings"].items()),
                  flush=True)
        if r["parts"] is not None and r["parts"].shape[1] > 1:
            # Busy time of each thread of the passes over the point blocks over the timed steps: the
            # slowest over the mean is what those passes lose to imbalance.
            print("  point blocks' busy time (ms/step, per thread): " + "; ".join(
                f"{name} " + " / ".join(f"{1e3 * v / r['steps']:.2f}" for v in row)
                + f" (slowest / mean {row.max() / row.mean():.3f})"
                for name, row in zip(("gather", "shape functions"), r["parts"])), flush=True)
        # Let this run's simulation go before the next one is built: held, it stayed beside the next
        # in the process's peak RSS (a second 78k run reported 632 MB, 391 without it; the 323k runs
        # after the smaller ones 1.7-2.1 GB, 1.15 without it).
        del r, sim
        gc.collect()


if __name__ == "__main__":
    main()
