"""Calibration of the eigen-erosion constant C of Eq. (9) against linear-elastic fracture mechanics.

Eigen-erosion fails point p when G_p = C eps <w+>_p >= G_c, with <w+>_p the mass-weighted mean of the
tensile energy density over the eps-ball around p. For a crack in an elastic body loaded to Griffith's
critical state (G = G_c, K_I = sqrt(E' G_c)), the point just ahead of the crack tip must be the one
that reaches G_p = G_c. Sampling the exact near-tip field of mode I (Williams' leading term, plane
strain) at a cloud of material points of spacing h, with the crack tip a distance `tip_offset` behind
the first intact point, gives <w+> at that point and hence

    C = G_c / (eps <w+>) = K_I^2 (1 - nu^2) / (E eps <w+>),

independent of K_I (the field scales with K_I^2) and of E; it depends on nu, eps / h and where the tip
sits between points. The tensile part w+ is the one the kernel uses (core/src/material.cpp):
1/2 sum <sigma_i>+ <eps_i>+ over principal values, zero where the volume shrinks.

Sources: the near-tip field, e.g. Anderson, Fracture Mechanics (3rd ed.), Table 2.1; Griffith-Irwin
G = K_I^2 (1 - nu^2) / E in plane strain.
"""
from __future__ import annotations

import numpy as np


def mode_one_stress(x: np.ndarray, y: np.ndarray, K: float, nu: float) -> np.ndarray:
    """Cauchy stress (n, 3, 3) of the leading mode-I term, crack along -x, front along z (plane strain)."""
    r = np.hypot(x, y)
    th = np.arctan2(y, x)
    a = K / np.sqrt(2 * np.pi * r)
    c, s = np.cos(th / 2), np.sin(th / 2)
    s3, c3 = np.sin(3 * th / 2), np.cos(3 * th / 2)
    sxx = a * c * (1 - s * s3)
    syy = a * c * (1 + s * s3)
    sxy = a * c * s * c3
    szz = nu * (sxx + syy)
    out = np.zeros((len(x), 3, 3))
    out[:, 0, 0], out[:, 1, 1], out[:, 2, 2] = sxx, syy, szz
    out[:, 0, 1] = out[:, 1, 0] = sxy
    return out


def tensile_energy_density(stress: np.ndarray, E: float, nu: float) -> np.ndarray:
    """1/2 sum <sigma_i>+ <eps_i>+ where tr eps > 0, else 0 (small strain, principal axes)."""
    sig = np.linalg.eigvalsh(stress)
    eps = (sig * (1 + nu) - nu * sig.sum(axis=1, keepdims=True)) / E
    w = 0.5 * (np.clip(sig, 0, None) * np.clip(eps, 0, None)).sum(axis=1)
    return np.where(eps.sum(axis=1) > 0, w, 0.0)


def erosion_constant(epsilon_over_h: float = 2.0, nu: float = 0.2, tip_offset_over_h: float = 0.5,
                     seeds: int = 8) -> tuple[float, float]:
    """C (mean, standard deviation over random point clouds) that makes G_p = G at the crack tip.

    Points: a jittered cubic lattice of spacing h (jitter 0.3 h, like tetrahedron centroids), each of
    volume h^3; the crack occupies y = 0, x < 0 (those points are removed: failed points carry no
    energy and the paper's m_p counts them, we count them too as zero-energy mass).
    """
    E, K, h = 1.0, 1.0, 1.0
    eps = epsilon_over_h * h
    G = K * K * (1 - nu * nu) / E
    n = int(np.ceil(eps / h)) + 2
    values = []
    rng = np.random.default_rng(12345)
    for _ in range(seeds):
        g = np.arange(-n, n + 1) * h
        X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1) + rng.uniform(-0.3, 0.3, (X.size, 3)) * h
        # the point that fails next sits tip_offset ahead of the tip, on the crack plane
        p = np.array([0.0, 0.0, 0.0])
        pts[np.argmin(np.linalg.norm(pts - p, axis=1))] = p
        tip_x = -tip_offset_over_h * h
        rel = pts - p
        ball = np.linalg.norm(rel, axis=1) <= eps
        q = pts[ball]
        x, y = q[:, 0] - tip_x, q[:, 1]
        behind = (x < 0) & (np.abs(y) < 0.5 * h)  # the crack band: failed, no energy
        w = tensile_energy_density(mode_one_stress(x, y + 1e-12, K, nu), E, nu)
        w[behind] = 0.0
        values.append(G / (eps * w.mean()))
    return float(np.mean(values)), float(np.std(values))


if __name__ == "__main__":
    for eoh in (1.5, 2.0, 3.0):
        for off in (0.25, 0.5, 1.0):
            c, sd = erosion_constant(eoh, 0.2, off)
            print(f"eps/h {eoh:3.1f} tip offset {off:4.2f} h: C = {c:.3f} +- {sd:.3f}")
