"""Eigen-erosion against Griffith: the critical load of a notched beam in slow three-point bending.

    python experiments/validation/griffith.py [--h 0.0125 0.01 0.008] [--threads 2]

For each nodal spacing h, runs experiments/scenes/griffith_3pb.yaml and prints the reaction force
(sum of the supports, smoothed over 0.1 ms) when the first point fails, which is the critical load
(and the smoothed peak, which a vibration can top before anything fails), LEFM's critical load P_c = K_Ic B W^1.5 / (S f(a/W)) with the ASTM E399 shape factor and
K_Ic = sqrt(E G_c / (1 - nu^2)), their ratio, and the trend with h.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import otmfrac
# The LEFM prediction and the peak reading live in the package, shared with the convergence study.
from otmfrac.analysis.lefm import (astm_e399_shape_factor, initiation_load, lefm_critical_load,  # noqa: F401
                                   peak_load)

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "griffith_3pb.yaml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--h", type=float, nargs="+", default=[0.0125, 0.01, 0.008])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=None, help="write the table as JSON here")
    args = ap.parse_args()
    rows = []
    for h in args.h:
        scene = otmfrac.load_scene(SCENE, [f"bodies.beam.mesh.h={h}"])
        pc = lefm_critical_load(scene)
        start = time.perf_counter()
        ds = otmfrac.run(scene, progress=False, threads=args.threads)
        peak, when = peak_load(ds)
        p_init, t_init = initiation_load(ds)
        # The critical load is the one at which the crack starts (initiation_load); the smoothed peak
        # is printed too, because a vibration can top it before anything fails.
        rows.append(dict(h=h, n_points=int(ds.attrs["n_points"]), P_init=p_init, t_init=t_init, P_peak=peak,
                         t_peak=when, P_c=pc, ratio=p_init / pc, wall=time.perf_counter() - start))
        print(f"h = {h * 1e3:.1f} mm: {rows[-1]['n_points']} points, load at the first failure "
              f"{p_init / 1e3:.3f} kN at {t_init * 1e3:.2f} ms (ratio {p_init / pc:.3f}), smoothed peak "
              f"{peak / 1e3:.3f} kN at {when * 1e3:.2f} ms, LEFM {pc / 1e3:.3f} kN, {rows[-1]['wall']:.0f} s", flush=True)
    if len(rows) > 1:
        slope = np.polyfit(np.log([r["h"] for r in rows]), np.log([abs(r["ratio"] - 1) for r in rows]), 1)[0]
        print(f"trend: |ratio - 1| ~ h^{slope:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
