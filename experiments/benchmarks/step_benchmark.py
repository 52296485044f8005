"""Times the OTM step of an elastic box, by phase, against a fixed reference kernel timed in the same run.

    python experiments/benchmarks/step_benchmark.py [--points 80000] [--steps 5] [--threads 2] [--repeat 3]

Prints, per size: ms per step, microseconds per material point per step, the share of each phase
(search, shape functions, gather, stress, scatter, update, contact, erosion), mean Newton iterations
per point, and peak memory (ru_maxrss). The reference kernel is a fixed numpy workload (a 3x3 matrix
product per point, repeated) whose time is reported beside ours so that machine noise can be divided
out: compare `ratio` between runs, not raw times. A benchmark, never a test.
"""
from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

import otmfrac
from otmfrac import runner


def reference_kernel(n: int) -> float:
    a = np.random.default_rng(0).random((n, 3, 3))
    start = time.perf_counter()
    for _ in range(20):
        a = np.einsum("pij,pjk->pik", a, a) * 0.5
    return time.perf_counter() - start


def box_scene(n_points: int, threads: int):
    # Kuhn lattice: 6 points per cell; a bar of cross-section 4 x 4 cells resting on a rigid plane
    # (so that contact is timed too), pushed down at 1 m/s.
    cells = n_points / 6
    n = max(2, round((cells / 4) ** (1 / 3)))
    h = 0.01
    length = 4 * n * h
    return otmfrac.scene.scene_from_mapping({
        "name": "bench", "end_time": 1.0,
        "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2}},
        "bodies": {"b": {"material": "c", "geometry": {"type": "box", "min": [0, 0, 0], "max": [length, n * h, n * h]},
                         "mesh": {"h": h}, "velocity": [0, 0, -1.0]}},
        "rigid": {"floor": {"shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}}}})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[80000])
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from otmfrac import _core
    _core.set_num_threads(args.threads)
    for n_points in args.points:
        scene = box_scene(n_points, args.threads)
        per_step, ratios, phases = [], [], None
        for _ in range(args.repeat):
            model = runner.build_model(scene)
            sim = model.sim
            sim.initialise()
            t0 = sim.timers()
            start = time.perf_counter()
            sim.advance(sim.dt_next * (args.steps - 0.5))
            wall = (time.perf_counter() - start) / sim.step
            ref = reference_kernel(sim.n_points)
            per_step.append(wall)
            ratios.append(wall / ref)
            t1 = sim.timers()
            phases = {k: (t1[k] - t0[k]) / sim.step for k in t1}
        ms = statistics.median(per_step) * 1e3
        print(f"points {sim.n_points} nodes {sim.n_nodes} threads {args.threads}: {ms:.1f} ms/step, "
              f"{ms * 1e3 / sim.n_points:.2f} us/point/step, ratio to reference {statistics.median(ratios):.2f}, "
              f"Newton {sim.newton_mean:.2f}/point/step, support {sim.mean_support_size():.1f} nodes, "
              f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
        print("  phases (ms/step): " + ", ".join(f"{k} {v * 1e3:.1f}" for k, v in phases.items()))


if __name__ == "__main__":
    main()
