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
# The fracture band over the whole length (the default keeps it within 15 mm of the notch plane).
WHOLE_SPAN = ["materials.hsc.fracture.region={min: [-0.22, -0.06, -0.01], max: [0.22, 0.06, 0.09]}"]

CASES = [
    ("bar, cfl 0.3 (default)", BAR, ["bodies.bar.mesh.h=0.01"]),
    ("bar, cfl 1.0", BAR, ["bodies.bar.mesh.h=0.01", "cfl=1.0"]),
    # the bar's limit: 2 / omega_max at cfl 1.0249 (docs/stability.md)
    ("bar, cfl 1.02 (just below the limit)", BAR, ["bodies.bar.mesh.h=0.01", "cfl=1.02"]),
    ("bar, cfl 1.03 (just past the limit)", BAR, ["bodies.bar.mesh.h=0.01", "cfl=1.03"]),
    ("bar, cfl 1.5", BAR, ["bodies.bar.mesh.h=0.01", "cfl=1.5"]),
    # contact spring kappa m / dt^2: omega dt = sqrt(5) > 2 on the wall, which the check at t = 0 does not see
    ("bar, contact penalty 5 (too stiff)", BAR, ["bodies.bar.mesh.h=0.01", "contact.penalty=5"]),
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
    # the coarse beam's limit: cfl 0.9969 (without fracture 0.975 runs, 1.0 stops at step 85)
    ("beam, cfl 0.975 (just below the limit)", BEAM, COARSE_BEAM + ["cfl=0.975"]),
    ("beam, cfl 1.05 (just past the limit)", BEAM, COARSE_BEAM + ["cfl=1.05"]),
    ("beam, cfl 1.5", BEAM, COARSE_BEAM + ["cfl=1.5"]),
    # to 0.5 ms: with the stripped nodes' inertia (docs/stability.md) the pieces part at 340-421 us
    ("beam broken into pieces: 20 m/s, fracture over the whole span, 0.5 ms", BEAM,
     COARSE_BEAM + ["rigid.hammer.velocity=[0, 0, -20]", "end_time=5e-4"] + WHOLE_SPAN),
    # the default scene (h = 10 mm) to 8 ms; drift after the break: docs/stability.md
    ("beam, 10x the end time (8 ms, default mesh)", BEAM, ["end_time=8e-3", "output.interval=1e-5",
                                                           "output.snapshots=0"]),
    # stiff: the time step is the steel's, contact between deformable bodies of 6.5x different stiffness
    ("deformable steel striker on the beam, 2.64 m/s", STRIKER, []),
    ("deformable steel striker on the beam, 2.64 m/s, no fracture", STRIKER, ["materials.hsc.fracture=null"]),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--case", default="", help="run only the cases whose label contains this")
    args = ap.parse_args()
    print("| case | outcome | max energy residual | time step (s) | failed points | pieces | wall (s) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for label, path, overrides in CASES:
        if args.case not in label:
            continue
        scene = otmfrac.load_scene(path, overrides)
        start = time.perf_counter()
        try:
            ds = otmfrac.run(scene, progress=False, threads=args.threads)
        except InstabilityError as exc:
            print(f"| {label} | instability detected: {exc.cause} (step {exc.step}, t = {exc.time:.3g} s) | | | | | "
                  f"{time.perf_counter() - start:.0f} |", flush=True)
            continue
        failed = int(ds.n_failed.values[-1]) if "n_failed" in ds else 0
        # pieces at the end (connected components of the intact points); 1 without fracture
        pieces = int(ds.n_fragments.values[-1]) if "n_fragments" in ds else 1
        print(f"| {label} | stable | {float(ds.energy_error.max()):.2e} | {ds.attrs['time_step_min']:.2e} - "
              f"{ds.attrs['time_step_max']:.2e} | {failed} | {pieces} | {time.perf_counter() - start:.0f} |", flush=True)


if __name__ == "__main__":
    main()
