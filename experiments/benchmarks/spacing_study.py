"""One run of the gmsh-spacing study (docs/performance.md "The gmsh spacing: accuracy against cost").

    python experiments/benchmarks/spacing_study.py SCENE --spacing edge|volume [--set KEY=VALUE ...]
        [--threads 1] [-o RESULT.nc]

Runs SCENE with `bodies.beam.mesh.spacing` set, with 200 snapshots of `failed` (every end_time / 200)
so that the first failed points are located, and prints one JSON line: the summary row
(otmfrac.analysis.summary.summary_row: peak reaction, crack initiation time after contact, crack speed,
dissipated energy and G_F, energy residual), the Griffith load at the first failure (the static load of
the bend, lefm.static_initiation_load, and the smoothed reaction then) and its LEFM value
when the scene is the Griffith beam, where the first failures are (the snapshot time and the x, z of
the failed points' initial positions), the mean time step and the process CPU seconds per simulated
millisecond.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np

import otmfrac
from otmfrac.analysis import lefm
from otmfrac.analysis.summary import summary_row

SNAPSHOTS = 200


def first_failures(ds) -> dict:
    """Time and initial x, z (m) of the points failed at the first snapshot that holds any."""
    failed = ds["failed"].values.astype(bool)
    rows = np.flatnonzero(failed.any(axis=1))
    if rows.size == 0:
        return {"first_failure_snapshot_time": float("nan"), "first_failed_xz": []}
    i = int(rows[0])
    x0 = ds["point_x0"].values[failed[i]]
    return {"first_failure_snapshot_time": float(ds["snapshot_time"].values[i]),
            "first_failed_xz": [[round(float(x), 4), round(float(z), 4)] for x, _, z in x0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--spacing", choices=("edge", "volume"), required=True)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("-o", "--output", default=None, help="also write the result here")
    args = ap.parse_args()

    overrides = args.overrides + [f"bodies.beam.mesh.spacing={args.spacing}",
                                  f"output.snapshots={SNAPSHOTS}", "output.fields=[failed]"]
    scene = otmfrac.load_scene(args.scene, overrides)
    cpu0 = time.process_time()
    ds = otmfrac.run(scene, progress=False, threads=args.threads)
    cpu = time.process_time() - cpu0
    if args.output:  # first, so that the run is kept whatever the analysis below makes of it
        ds.to_netcdf(args.output)

    row = {"scene": args.scene, "spacing": args.spacing, "set": args.overrides}
    row.update(summary_row(ds))
    row.update(first_failures(ds))
    if scene.name == "griffith-3pb":
        load, when, _ = lefm.static_initiation_load(ds)
        row.update(griffith_load=load, griffith_load_time=when, griffith_reaction=lefm.initiation_load(ds)[0],
                   griffith_lefm=float(lefm.lefm_critical_load(scene)))
    end_time = float(ds["time"].values[-1])
    row.update(cpu_seconds=cpu, cpu_seconds_per_simulated_ms=cpu / (end_time * 1e3),
               dt_mean=end_time / float(row["n_steps"]))
    print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
