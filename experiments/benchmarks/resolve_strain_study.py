"""Kept shape functions: accuracy against cost (docs/lme.md "Kept shape functions").

    python experiments/benchmarks/resolve_strain_study.py SCENE --tol 0,1e-4,1e-3 \\
        [--perturb 0,1e-4,-1e-4] [--set KEY=VALUE ...] [--threads 1] [--csv OUT.csv] [--keep DIR]
        [--reference DIR]

Runs SCENE once per pair of `lme.resolve_strain` (--tol) and relative change of the hammer's speed
(--perturb), and prints one row per run: the summary row (otmfrac.analysis.summary.summary_row), the
fraction of shape functions solved per step, the CPU seconds of the run, and two measures of what the
kept shape functions change:

* `elastic_force_error`: the largest difference of the hammer's contact force from the run with
  resolve_strain = 0 and the same speed, before that run's first failed point, over its peak force
  there. Before the crack the runs differ only by the shape functions, so this is their error in the
  elastic response (impact, waves, bending).
* the spread of each result over the speed perturbations at resolve_strain = 0: eigen-erosion is a
  threshold, so after the first failure a change of 1e-4 in the speed (a run as valid as the other)
  moves the crack's results by this much. A tolerance whose results differ from those of
  resolve_strain = 0 by less than this spread is as good as solving every step.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time

import numpy as np
import xarray as xr

import otmfrac
from otmfrac.analysis.crack import initiation_time
from otmfrac.analysis.summary import summary_row

HAMMER = "hammer"
COMPARED = ("peak_impact_force", "peak_reaction_force", "crack_initiation_time", "mean_crack_speed_50_90mm",
            "fracture_energy_dissipated", "G_F_bending", "G_F_reaction", "energy_error_max")


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def run(scene_path: str, overrides: list[str], velocity: list[float], tol: float, perturb: float, threads: int):
    speed = [v * (1.0 + perturb) for v in velocity]
    scene = otmfrac.load_scene(scene_path, overrides + [f"lme.resolve_strain={tol}",
                                                        f"rigid.{HAMMER}.velocity=[{','.join(map(repr, speed))}]"])
    cpu0 = time.process_time()
    ds = otmfrac.run(scene, progress=False, threads=threads)
    return ds, time.process_time() - cpu0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--tol", type=floats, default=[0.0, 1e-4, 1e-3])
    ap.add_argument("--perturb", type=floats, default=[0.0, 1e-4, -1e-4])
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--keep", default=None, metavar="DIR", help="write each run's result file here")
    ap.add_argument("--reference", default=None, metavar="DIR",
                    help="read the resolve_strain = 0 runs from a --keep directory of the same scene and "
                         "settings instead of running them (resolve_strain 0 is the reference scheme, bit for bit)")
    args = ap.parse_args()
    if 0.0 not in args.tol:
        ap.error("--tol must hold 0 (the reference: shape functions solved at every step)")

    velocity = list(otmfrac.load_scene(args.scene, args.overrides).rigid[HAMMER].velocity)
    rows, reference = [], {}
    for perturb in args.perturb:
        for tol in sorted(args.tol):  # 0 first: the reference of its perturbation
            if tol == 0.0 and args.reference:
                ds, cpu = xr.load_dataset(f"{args.reference}/resolve_strain_0_perturb_{perturb:g}.nc"), float("nan")
            else:
                ds, cpu = run(args.scene, args.overrides, velocity, tol, perturb, args.threads)
            if args.keep:
                ds.to_netcdf(f"{args.keep}/resolve_strain_{tol:g}_perturb_{perturb:g}.nc")
            row = {"resolve_strain": tol, "perturb": perturb, **summary_row(ds),
                   "solve_fraction": float(ds.attrs["solve_fraction"]), "cpu": cpu,
                   "shape_functions_s": float(ds.attrs["timer_shape_functions"])}
            force = ds["impact_force"].values
            if tol == 0.0:
                t_fail = initiation_time(ds, relative=False)  # NaN when nothing fails: every sample
                reference[perturb] = (force, t_fail if np.isfinite(t_fail) else np.inf)
                row["elastic_force_error"] = 0.0
            else:
                ref, t_fail = reference[perturb]
                before = ds["time"].values < t_fail
                n = min(len(ref), len(force))
                before = before[:n]
                peak = np.max(np.abs(ref[:n][before])) if before.any() else np.nan
                row["elastic_force_error"] = float(np.max(np.abs(force[:n][before] - ref[:n][before])) / peak)
            rows.append(row)
            print({k: row[k] for k in ("resolve_strain", "perturb", "solve_fraction", "cpu", "elastic_force_error",
                                       *COMPARED)}, flush=True)

    print("\nquantity: spread over the perturbations at tol 0 (max - min) | each tol's mean - tol 0's mean")
    for key in COMPARED:
        base = np.array([r[key] for r in rows if r["resolve_strain"] == 0.0])
        line = f"{key:28s} {np.ptp(base):11.4g} |"
        for tol in sorted(args.tol)[1:]:
            vals = np.array([r[key] for r in rows if r["resolve_strain"] == tol])
            line += f" {tol:g}: {vals.mean() - base.mean():+.4g}"
        print(line)
    for tol in sorted(args.tol):
        sel = [r for r in rows if r["resolve_strain"] == tol]
        print(f"tol {tol:g}: solved {np.mean([r['solve_fraction'] for r in sel]):.3f} per step, CPU "
              f"{np.nanmedian([r['cpu'] for r in sel]):.1f} s (median), shape functions "
              f"{np.median([r['shape_functions_s'] for r in sel]):.1f} s, elastic force error "
              f"{max(r['elastic_force_error'] for r in sel):.2e}")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
