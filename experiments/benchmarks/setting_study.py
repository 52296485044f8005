"""Accuracy against cost of one scalar scene setting (lme.resolve_strain, cfl, ...).

    python experiments/benchmarks/setting_study.py SCENE --key cfl --values 0.3,0.45,0.6 \\
        [--perturb 0,1e-4,-1e-4] [--set KEY=VALUE ...] [--threads 1] [--csv OUT.csv] [--keep DIR]
        [--reference DIR] [--from DIR]

Runs SCENE once per pair of a value of --key (the first of --values is the reference) and a relative
change of the hammer's speed (--perturb), and prints one row per run: the summary row
(otmfrac.analysis.summary.summary_row), the time steps, the fraction of shape functions solved per
step, the CPU seconds of the run, and two measures of what the setting changes:

* `elastic_force_error`: the largest difference of the hammer's contact force from the reference
  value's run at the same speed, before that run's first failed point, over its peak force there
  (both sampled at the scene's output interval). Before the crack the runs differ only by the
  setting, so this is its error in the elastic response (impact, waves, bending).
* the spread of each result over the speed perturbations at the reference value: eigen-erosion is a
  threshold, so after the first failure a change of 1e-4 in the speed (a run as valid as the other)
  moves the crack's results by this much. A value whose results differ from the reference's by less
  than this spread is as good as the reference.

`--from DIR` reads every run from DIR instead (files named KEY_VALUE_perturb_P.nc, as --keep writes
them; runs made elsewhere, e.g. by `otmfrac run ... -o`, can be named so): the CPU column is then the
stored `wall_time`.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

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


def result_name(key: str, value: float, perturb: float) -> str:
    return f"{key.replace('.', '_')}_{value:g}_perturb_{perturb:g}.nc"


def run(scene_path: str, overrides: list[str], velocity: list[float], key: str, value: float, perturb: float,
        threads: int):
    speed = [v * (1.0 + perturb) for v in velocity]
    scene = otmfrac.load_scene(scene_path, overrides + [f"{key}={value!r}",
                                                        f"rigid.{HAMMER}.velocity=[{','.join(map(repr, speed))}]"])
    cpu0 = time.process_time()
    ds = otmfrac.run(scene, progress=False, threads=threads)
    return ds, time.process_time() - cpu0


def main(argv: list[str] | None = None, default_key: str | None = None, reference_name: str | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--key", default=default_key, required=default_key is None,
                    help="the dotted scene key swept (as --set takes it)")
    ap.add_argument("--values", type=floats, required=True, help="comma-separated; the first is the reference")
    ap.add_argument("--perturb", type=floats, default=[0.0, 1e-4, -1e-4])
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--csv", default=None)
    ap.add_argument("--keep", default=None, metavar="DIR", help="write each run's result file here")
    ap.add_argument("--reference", default=None, metavar="DIR",
                    help="read the reference value's runs from a --keep directory of the same scene and "
                         "settings instead of running them")
    ap.add_argument("--from", dest="source", default=None, metavar="DIR", help="read every run from DIR")
    args = ap.parse_args(argv)
    key, values = args.key, args.values
    reference_value = values[0]

    velocity = list(otmfrac.load_scene(args.scene, args.overrides).rigid[HAMMER].velocity)
    rows, reference = [], {}
    for perturb in args.perturb:
        for value in values:  # the reference first: the others compare with it
            stored = args.source or (args.reference if value == reference_value else None)
            if stored:
                ds = xr.load_dataset(Path(stored) / result_name(key, value, perturb))
                cpu = float(ds.attrs["wall_time"]) if args.source else float("nan")
            else:
                ds, cpu = run(args.scene, args.overrides, velocity, key, value, perturb, args.threads)
            if args.keep:
                ds.to_netcdf(Path(args.keep) / result_name(key, value, perturb))
            row = {key: value, "perturb": perturb, **summary_row(ds), "n_steps": int(ds.attrs["n_steps"]),
                   "dt_min": float(ds.attrs["time_step_min"]), "dt_max": float(ds.attrs["time_step_max"]),
                   "solve_fraction": float(ds.attrs["solve_fraction"]), "cpu": cpu,
                   "shape_functions_s": float(ds.attrs["timer_shape_functions"])}
            force = ds["impact_force"].values
            if value == reference_value:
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
            print({k: row[k] for k in (key, "perturb", "n_steps", "solve_fraction", "cpu", "elastic_force_error",
                                       *COMPARED)}, flush=True)

    name = reference_name or f"{key} {reference_value:g}"
    print(f"\nquantity: spread over the perturbations at {name} (max - min) | each value's mean - the reference's mean")
    for quantity in COMPARED:
        base = np.array([r[quantity] for r in rows if r[key] == reference_value])
        line = f"{quantity:28s} {np.ptp(base):11.4g} |"
        for value in values[1:]:
            vals = np.array([r[quantity] for r in rows if r[key] == value])
            line += f" {value:g}: {vals.mean() - base.mean():+.4g}"
        print(line)
    for value in values:
        sel = [r for r in rows if r[key] == value]
        print(f"{key} {value:g}: {np.mean([r['n_steps'] for r in sel]):.0f} steps, solved "
              f"{np.mean([r['solve_fraction'] for r in sel]):.3f} per step, CPU "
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
