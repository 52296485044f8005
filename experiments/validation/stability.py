"""Stiff and extreme cases: each either runs with a bounded energy residual or stops with the
documented instability error (exit status 3 from the CLI). Prints a Markdown table.

    python experiments/validation/stability.py [--threads 2] [--case SUBSTRING]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import otmfrac
from otmfrac.errors import InstabilityError

SCENES = Path(__file__).resolve().parents[1] / "scenes"
BAR = SCENES / "bar_impact.yaml"
BEAM = SCENES / "drop_weight_hsc.yaml"
STRIKER = SCENES / "striker_hsc.yaml"  # h = 15 mm, 0.3 ms, as COARSE_BEAM
COARSE_BEAM = ["bodies.beam.mesh.h=0.015", "bodies.beam.mesh.h_far=0.02", "end_time=3e-4"]

CASES = [
    ("bar, cfl 0.3 (default)", BAR, ["bodies.bar.mesh.h=0.01"]),
    ("bar, cfl 1.0", BAR, ["bodies.bar.mesh.h=0.01", "cfl=1.0"]),
    ("bar, near-incompressible nu = 0.49", BAR, ["bodies.bar.mesh.h=0.01", "materials.steel.poisson_ratio=0.49"]),
    ("bar, gamma 4", BAR, ["bodies.bar.mesh.h=0.01", "lme.gamma=4.0"]),
    ("bar, gamma 6", BAR, ["bodies.bar.mesh.h=0.01", "lme.gamma=6.0"]),
    ("bar, 10x the end time", BAR, ["bodies.bar.mesh.h=0.01", "end_time=1.0e-3", "output.interval=1.0e-5"]),
    ("beam, graded h_far/h = 5", BEAM, ["bodies.beam.mesh.h=0.008", "bodies.beam.mesh.h_far=0.04",
                                        "bodies.beam.mesh.refine_halfwidth=0.01", "end_time=3e-4"]),
    ("beam, impact 0.1 m/s", BEAM, COARSE_BEAM + ["rigid.hammer.velocity=[0, 0, -0.1]"]),
    ("beam, impact 2.64 m/s", BEAM, COARSE_BEAM),
    ("beam, impact 7 m/s", BEAM, COARSE_BEAM + ["rigid.hammer.velocity=[0, 0, -7]"]),
    ("beam, impact 20 m/s", BEAM, COARSE_BEAM + ["rigid.hammer.velocity=[0, 0, -20]"]),
    # stiff: the time step is the steel's, contact between deformable bodies of 6.5x different stiffness
    ("deformable steel striker on the beam, 2.64 m/s", STRIKER, []),
    ("deformable steel striker on the beam, 2.64 m/s, no fracture", STRIKER, ["materials.hsc.fracture=null"]),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--case", default="", help="run only the cases whose label contains this")
    args = ap.parse_args()
    print("| case | outcome | max energy residual | time step (s) | failed points | wall (s) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for label, path, overrides in CASES:
        if args.case not in label:
            continue
        scene = otmfrac.load_scene(path, overrides)
        start = time.perf_counter()
        try:
            ds = otmfrac.run(scene, progress=False, threads=args.threads)
        except InstabilityError as exc:
            print(f"| {label} | instability detected: {exc.cause} (step {exc.step}, t = {exc.time:.3g} s) | | | | "
                  f"{time.perf_counter() - start:.0f} |", flush=True)
            continue
        failed = int(ds.n_failed.values[-1]) if "n_failed" in ds else 0
        print(f"| {label} | stable | {float(ds.energy_error.max()):.2e} | {ds.attrs['time_step_min']:.2e} - "
              f"{ds.attrs['time_step_max']:.2e} | {failed} | {time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
