"""Times the full step of the drop-weight scene at the paper's resolution, by phase.

    python experiments/benchmarks/paper_scene_bench.py [--threads 1] [--warmup 20] [--steps 40]
        [--set KEY=VALUE ...] [--coarse] [--scale 1,0.8,0.63] [--core PATH/_core.so] [--repeat 1]

The scene is experiments/scenes/drop_weight_hsc.yaml with the paper's mesh (h 2 mm, h_far 16 mm,
refine_halfwidth 3 mm: 77,656 points, 16,301 nodes; the mesh is cached by the discretiser, so only the
first run meshes). Contact, gravity and eigen-erosion are on, as in a real run. After `--warmup` steps
(the warm start of lambda settles, the hammer is in contact) it times `--steps` steps and prints:
ms per step (wall and process CPU), us per point and step, the phases of Simulation.timers(), the
Newton evaluations per point and step (the mean over all steps since initialise), the mean number of
nonzero shape functions per point, support-list rebuilds, peak RSS, the ratio of the step's wall time
to the fixed numpy reference kernel of step_benchmark.py timed in the same run, and a state hash
(BLAKE2 over node positions, velocities and F): two builds or thread counts that print the same hash
computed bitwise the same run.

`--core` loads another build of the extension (for A/B comparisons of kernel builds made from
`git archive` snapshots, docs/performance.md), in place of the installed otmfrac._core.
A benchmark, never a test: the machine is shared, so compare ratios and medians of interleaved runs.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib.util
import itertools
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENE = HERE.parent / "scenes" / "drop_weight_hsc.yaml"
# The paper's mesh: h 2 mm at the mid-section (Section 3 of the paper), graded to 16 mm, refined over +-3 mm.
PAPER_H, PAPER_H_FAR, PAPER_REFINE_HALFWIDTH = 0.002, 0.016, 0.003


def paper_mesh(scale: float = 1.0) -> list[str]:
    """Overrides for the paper's mesh with every length scaled by `scale` (points go as scale^-3)."""
    return [f"bodies.beam.mesh.h={PAPER_H * scale!r}", f"bodies.beam.mesh.h_far={PAPER_H_FAR * scale!r}",
            f"bodies.beam.mesh.refine_halfwidth={PAPER_REFINE_HALFWIDTH * scale!r}"]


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
    h = hashlib.blake2b(digest_size=8)
    for a in (sim.node_x, sim.node_v, sim.point_F):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def run_once(scene, steps: int, warmup: int, reference_kernel) -> dict:
    from otmfrac import runner
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    sim.advance(sim.time + sim.dt_next * (warmup - 0.5))
    t0, step0 = sim.timers(), sim.step
    wall0, cpu0 = time.perf_counter(), time.process_time()
    # dt changes little from step to step: aim at the middle of the last step.
    target = sim.time + sim.dt_next * (steps - 0.5)
    sim.advance(target)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    n = sim.step - step0
    t1 = sim.timers()
    return dict(sim=sim, steps=n, wall=wall / n, cpu=cpu / n,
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
    args = ap.parse_args()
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
        r = run_once(scene, args.steps, args.warmup, reference_kernel)
        sim = r["sim"]
        ms, cpu_ms = 1e3 * r["wall"], 1e3 * r["cpu"]
        print(f"scale {scale:g}: points {sim.n_points} nodes {sim.n_nodes} threads {args.threads} steps {r['steps']} "
              f"(after {args.warmup}): {ms:.1f} ms/step wall, {cpu_ms:.1f} ms/step CPU, "
              f"{1e3 * ms / sim.n_points:.2f} us/point/step, ratio to reference {r['wall'] / r['ref']:.2f}, "
              f"dt {sim.dt:.4g} s, Newton {sim.newton_mean:.2f}/point/step, "
              f"nonzero N {sim.mean_support_size():.1f}/point, rebuilds {sim.support_rebuilds}, failed {int(np.count_nonzero(sim.point_failed))}, "
              f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB, "
              f"hash {state_hash(sim)}", flush=True)
        print("  phases (ms/step): " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in r["phases"].items()), flush=True)


if __name__ == "__main__":
    main()
