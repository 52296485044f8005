"""Eigen-erosion against Griffith: the critical load of a notched beam in slow three-point bending.

    python experiments/validation/griffith.py [--h 0.0125 0.01 0.008] [--threads 2]

For each nodal spacing h, runs experiments/scenes/griffith_3pb.yaml and prints the peak reaction
force (sum of the supports; the curve is smoothed over 0.1 ms to take out the beam's vibration),
LEFM's critical load P_c = K_Ic B W^1.5 / (S f(a/W)) with the ASTM E399 shape factor and
K_Ic = sqrt(E G_c / (1 - nu^2)), their ratio, and the trend with h.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import otmfrac

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "griffith_3pb.yaml"


def astm_e399_shape_factor(alpha: float) -> float:
    """f(a/W) of the three-point-bend specimen with S/W = 4 (ASTM E399)."""
    return (3 * np.sqrt(alpha) * (1.99 - alpha * (1 - alpha) * (2.15 - 3.93 * alpha + 2.7 * alpha ** 2))
            / (2 * (1 + 2 * alpha) * (1 - alpha) ** 1.5))


def lefm_critical_load(scene) -> float:
    geo = scene.bodies["beam"].geometry
    mat = scene.materials["hsc"]
    span = abs(scene.rigid["support_right"].shape.center[0] - scene.rigid["support_left"].shape.center[0])
    k_ic = np.sqrt(mat.youngs_modulus * mat.fracture.energy / (1 - mat.poisson_ratio ** 2))
    return k_ic * geo.width * geo.depth ** 1.5 / (span * astm_e399_shape_factor(geo.notch_depth / geo.depth))


def peak_load(ds, smoothing=1e-4) -> tuple[float, float]:
    t = ds.time.values
    f = ds.reaction_force.values
    dt = np.median(np.diff(t))
    n = max(1, int(round(smoothing / dt)))
    smooth = np.convolve(f, np.ones(n) / n, mode="same")
    i = int(np.argmax(smooth))
    return float(smooth[i]), float(t[i])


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
        rows.append(dict(h=h, n_points=int(ds.attrs["n_points"]), P_peak=peak, t_peak=when, P_c=pc,
                         ratio=peak / pc, wall=time.perf_counter() - start))
        print(f"h = {h * 1e3:.1f} mm: {rows[-1]['n_points']} points, peak {peak / 1e3:.3f} kN at {when * 1e3:.2f} ms, "
              f"LEFM {pc / 1e3:.3f} kN, ratio {peak / pc:.3f}, {rows[-1]['wall']:.0f} s", flush=True)
    if len(rows) > 1:
        slope = np.polyfit(np.log([r["h"] for r in rows]), np.log([abs(r["ratio"] - 1) for r in rows]), 1)[0]
        print(f"trend: |ratio - 1| ~ h^{slope:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
