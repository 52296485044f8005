"""CPU time per step of the drop-weight scene as a symmetric half model (`symmetry: [y]`) and whole.

    nice -n 5 python experiments/benchmarks/half_model_timing.py [--repeat 5] [--steps 10] [--threads 1]
                                                                  [--set KEY=VALUE ...]

Default: the paper's resolution (h 2 mm, h_far 16 mm, refine_halfwidth 3 mm). Both models are built
(runner.build_model, Simulation.initialise) and warmed up by 3 steps; then chunks of about --steps
steps of Simulation.advance alternate between them --repeat times, so that machine load falls on
both alike. CPU time (time.process_time) is the measure: on a shared machine wall time follows the
other jobs. Prints the medians, their ratio and each model's phase timers. A benchmark, never a test.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import otmfrac
from otmfrac import runner

SCENE = Path(__file__).resolve().parents[2] / "experiments" / "scenes" / "drop_weight_hsc.yaml"
PAPER = ["bodies.beam.mesh.h=0.002", "bodies.beam.mesh.h_far=0.016", "bodies.beam.mesh.refine_halfwidth=0.003"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    core = runner._core()
    core.set_num_threads(args.threads)
    models = {}
    for label, extra in (("half", ["symmetry=[y]"]), ("full", [])):
        model = runner.build_model(otmfrac.load_scene(SCENE, PAPER + args.overrides + extra))
        model.sim.initialise()
        print(f"{label}: {model.sim.n_points} points, {model.sim.n_nodes} nodes, dt {model.sim.dt_next:.4g} s, "
              f"{model.sim.mean_support_size():.1f} nodes per point", flush=True)
        model.sim.advance(model.sim.time + 2.5 * model.sim.dt_next)
        models[label] = model
    cpu: dict[str, list[float]] = {label: [] for label in models}
    for rep in range(args.repeat):
        for label, model in models.items():
            sim = model.sim
            first, start = sim.step, time.process_time()
            sim.advance(sim.time + (args.steps - 0.5) * sim.dt_next)
            cpu[label].append(1e3 * (time.process_time() - start) / (sim.step - first))
            print(f"{rep} {label}: {cpu[label][-1]:.1f} ms/step CPU", flush=True)
    for label, times in cpu.items():
        print(f"{label}: median {statistics.median(times):.1f} ms/step CPU ({min(times):.1f}-{max(times):.1f}); "
              f"phases (s) {({k: round(v, 2) for k, v in models[label].sim.timers().items()})}")
    print(f"half / full: {statistics.median(cpu['half']) / statistics.median(cpu['full']):.3f} per step")


if __name__ == "__main__":
    main()
