"""Eigen-erosion against Griffith: the critical load of a notched beam in slow three-point bending.

    python experiments/validation/griffith.py [--h 0.0125 0.01 0.008] [--threads 2]

For each nodal spacing h, runs experiments/scenes/griffith_3pb.yaml and prints the static load of the
beam's bend when the first point fails (its mid-span deflection times the stiffness fitted to the
reaction before that, otmfrac.analysis.lefm.static_initiation_load), which is the critical load; beside
it the reaction force (sum of the supports, smoothed over 0.1 ms) at that instant and its smoothed
peak, both of which ring with the beam's bending mode; LEFM's critical load P_c = K_Ic B W^1.5 /
(S f(a/W)) with the ASTM E399 shape factor and K_Ic = sqrt(E G_c / (1 - nu^2)), their ratio, and the
trend with h.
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
                                   peak_load, static_initiation_load)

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
        p_init, t_init, stiffness = static_initiation_load(ds)
        reaction_init, _ = initiation_load(ds)
        # The critical load is the static load of the bend at which the crack starts; the reaction at
        # that instant and the smoothed peak are printed too: the bending mode's rings move both.
        rows.append(dict(h=h, n_points=int(ds.attrs["n_points"]), P_init=p_init, t_init=t_init, stiffness=stiffness,
                         reaction_init=reaction_init, P_peak=peak, t_peak=when, P_c=pc, ratio=p_init / pc,
                         wall=time.perf_counter() - start))
        print(f"h = {h * 1e3:.1f} mm: {rows[-1]['n_points']} points, static load at the first failure "
              f"{p_init / 1e3:.3f} kN at {t_init * 1e3:.2f} ms (ratio {p_init / pc:.3f}; reaction then "
              f"{reaction_init / 1e3:.3f} kN), smoothed peak {peak / 1e3:.3f} kN at {when * 1e3:.2f} ms, "
              f"LEFM {pc / 1e3:.3f} kN, {rows[-1]['wall']:.0f} s", flush=True)
    if len(rows) > 1:
        slope = np.polyfit(np.log([r["h"] for r in rows]), np.log([abs(r["ratio"] - 1) for r in rows]), 1)[0]
        print(f"trend: |ratio - 1| ~ h^{slope:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
