"""Accuracy against cost of the LME settings (issue 6): for each (gamma, support tolerance), the mean
number of nonzero shape functions per point, the errors of the bar-impact plateau force and contact
duration against 1D wave theory (experiments/scenes/bar_impact.yaml, measured as
tests/test_kernel_elastic.py measures them) and the error of the first free-free period of a nu = 0 bar
(the helper of tests/test_kernel_elastic.py). The step cost comes from bench_step (C++), run apart.

    python experiments/benchmarks/lme_defaults_study.py --gamma 1.8 2.5 3 4 --tol 1e-6 1e-4 \
        [--impact-h 0.005] [--period-h 0.0125]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import otmfrac

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))
from test_kernel_elastic import _free_free_period  # noqa: E402  the tests' own measurement


def bar_impact(gamma: float, tol: float, h: float):
    scene = otmfrac.load_scene(ROOT / "experiments/scenes/bar_impact.yaml",
                               [f"bodies.bar.mesh.h={h}", f"lme.gamma={gamma}", f"lme.support_tolerance={tol}",
                                "output.snapshots=2"])
    ds = otmfrac.run(scene, progress=False)
    mat = scene.materials["steel"]
    c = np.sqrt(mat.youngs_modulus / mat.density)
    v, A, L = 5.0, 0.02 * 0.02, 0.2
    plateau = mat.density * c * A * v
    f = -ds.contact_force.sel(rigid="wall", xyz="z").values
    t = ds.time.values
    on = f > 0.05 * plateau
    duration = t[np.flatnonzero(on)[-1]] - t[np.flatnonzero(on)[0]]
    return np.median(f[on]) / plateau - 1, duration / (2 * L / c) - 1, float(ds.energy_error.values.max())


def support_size(gamma: float, tol: float, h: float) -> float:
    from otmfrac import runner
    scene = otmfrac.load_scene(ROOT / "experiments/scenes/bar_impact.yaml",
                               [f"bodies.bar.mesh.h={h}", f"lme.gamma={gamma}", f"lme.support_tolerance={tol}"])
    model = runner.build_model(scene)
    model.sim.initialise()
    return model.sim.mean_support_size()


def period_error(gamma: float, tol: float, h: float) -> float:
    T, exact = _free_free_period(h, {"gamma": gamma, "support_tolerance": tol})
    return T / exact - 1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--gamma", type=float, nargs="+", default=[1.8, 2.5, 3.0, 4.0])
    ap.add_argument("--tol", type=float, nargs="+", default=[1e-6, 1e-4])
    ap.add_argument("--impact-h", type=float, default=0.005)
    ap.add_argument("--period-h", type=float, nargs="+", default=[0.0125])
    args = ap.parse_args()
    from otmfrac import _core
    _core.set_num_threads(1)
    print("| gamma | tol | nonzero N/point (bar) | plateau err | duration err | energy err | "
          + " | ".join(f"period err h={h*1e3:g} mm" for h in args.period_h) + " | wall s |", flush=True)
    for g in args.gamma:
        for tol in args.tol:
            t0 = time.perf_counter()
            nz = support_size(g, tol, args.impact_h)
            pe, de, ee = bar_impact(g, tol, args.impact_h)
            per = [period_error(g, tol, h) for h in args.period_h]
            print(f"| {g:g} | {tol:g} | {nz:.1f} | {pe*100:+.2f}% | {de*100:+.2f}% | {ee:.1e} | "
                  + " | ".join(f"{p*100:+.3f}%" for p in per) + f" | {time.perf_counter()-t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
