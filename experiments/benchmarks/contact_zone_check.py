"""Where the coarse drop-weight scene's first failure gets its energy (docs/performance.md, the gmsh spacing).

    python experiments/benchmarks/contact_zone_check.py --spacing volume [--h 0.01] [--until 1.6e-4]
        [--every 2e-6] [--set KEY=VALUE ...]

Runs experiments/scenes/drop_weight_hsc.yaml and, every `--every` seconds until the first failure,
rebuilds Eq. (9)'s release-rate ratio G_p / G_c = C eps <w>_p / G_c at every intact candidate from the
points' Cauchy stresses (tensile energy 1/2 sum <sigma_i>+ <eps_i>+ with the small-strain eps_i, zero
where tr eps <= 0, as material.cpp; mass-weighted means over the eps-ball): once over the fracture band's
points (what the kernel does) and once over all points (the paper's Eq. (9)). Prints the three
candidates nearest to failing. At the first failure it prints, for the failed point's band
neighbourhood, the points that carry the tensile energy and their stresses.
"""
from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial import cKDTree

import otmfrac
from otmfrac import _core, runner

SCENE = "experiments/scenes/drop_weight_hsc.yaml"


def tensile_energy(sigma: np.ndarray, E: float, nu: float) -> tuple[np.ndarray, np.ndarray]:
    """Per point: tensile energy density (J/m^3) and the principal stresses (ascending)."""
    s = np.linalg.eigvalsh(sigma.reshape(-1, 3, 3))
    e = (s * (1.0 + nu) - nu * s.sum(axis=1, keepdims=True)) / E
    w = 0.5 * np.sum(np.clip(s, 0.0, None) * np.clip(e, 0.0, None), axis=1)
    w[e.sum(axis=1) <= 0.0] = 0.0
    return w, s


def ball_ratio(tree: cKDTree, x: np.ndarray, members: np.ndarray, mass: np.ndarray, w: np.ndarray,
               eps: float, scale: float) -> np.ndarray:
    """C eps <w> / G_c at x over the members of each eps-ball (members: a boolean mask of the points)."""
    out = np.empty(len(x))
    for k, js in enumerate(tree.query_ball_point(x, eps)):
        js = np.asarray(js, dtype=int)
        js = js[members[js]]
        out[k] = scale * np.sum(mass[js] * w[js]) / np.sum(mass[js])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spacing", choices=("edge", "volume"), required=True)
    ap.add_argument("--h", type=float, default=0.01)
    ap.add_argument("--until", type=float, default=1.6e-4)
    ap.add_argument("--every", type=float, default=2e-6)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    _core.set_num_threads(1)
    scene = otmfrac.load_scene(SCENE, [f"bodies.beam.mesh.spacing={args.spacing}", f"bodies.beam.mesh.h={args.h}",
                                       f"bodies.beam.mesh.h_far={max(args.h, 0.012)}"] + args.overrides)
    material = scene.materials["hsc"]
    fracture = material.fracture
    E, nu, G = material.youngs_modulus, material.poisson_ratio, fracture.energy
    eps = fracture.epsilon if fracture.epsilon is not None else fracture.epsilon_over_h * args.h
    scale = fracture.constant * eps / G

    sim = runner.build_model(scene).sim
    sim.initialise()
    x0 = sim.point_x.copy()
    lo, hi = np.array(fracture.region.min), np.array(fracture.region.max)
    band = np.all((x0 >= lo) & (x0 <= hi), axis=1)
    print(f"{args.spacing}: {sim.n_points} points, {int(band.sum())} in the band, eps {eps} m, first dt {sim.dt_next:.3g} s")

    t = 0.0
    while t < args.until:
        t += args.every
        sim.advance(t)
        failed = sim.point_failed.astype(bool)
        x, mass = sim.point_x, sim.point_volume  # one density: volume weights as mass
        sigma = sim.point_stress()
        w, principal = tensile_energy(sigma, E, nu)
        w[failed] = 0.0
        tree = cKDTree(x)
        if failed.any():
            first = np.flatnonzero(failed)[0]
            print(f"t {1e6 * t:.0f} us: first failure at x0 = {np.round(1e3 * x0[first], 1)} mm; "
                  "band neighbours carrying tensile energy:")
            near = np.asarray(tree.query_ball_point(x[first], eps), dtype=int)
            near = near[band[near] & (w[near] > 0.0)]
            s = sigma.reshape(-1, 3, 3)
            for p in near[np.argsort(-w[near])][:6]:
                print(f"  x0 {np.round(1e3 * x0[p], 1)} mm  w {w[p]:.0f} J/m^3  sigma_1 {principal[p, 2] / 1e6:.1f} "
                      f"sigma_3 {principal[p, 0] / 1e6:.1f}  sigma_xz {s[p, 0, 2] / 1e6:.1f} MPa")
            return
        idx = np.flatnonzero(band & ~failed)
        over_band = ball_ratio(tree, x[idx], band, mass, w, eps, scale)
        over_all = ball_ratio(tree, x[idx], np.ones(len(x), dtype=bool), mass, w, eps, scale)
        top = np.argsort(-over_band)[:3]
        print(f"t {1e6 * t:4.0f} us  " + " | ".join(
            f"x0 ({1e3 * x0[idx[k], 0]:+.1f}, {1e3 * x0[idx[k], 1]:+.1f}, {1e3 * x0[idx[k], 2]:.1f}) mm "
            f"ratio band {over_band[k]:.2f} all {over_all[k]:.2f}" for k in top), flush=True)


if __name__ == "__main__":
    main()
