"""Linear-elastic fracture mechanics of the three-point-bend specimen, and the loads of a run it is compared with.

Shared by experiments/validation/griffith.py and the convergence study (otmfrac.analysis.convergence).
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from ._common import times, values

PEAK_SMOOTHING = 1e-4
"""s: moving-average window taken out of the reaction force before its peak is read. The slowly
loaded Griffith beam vibrates in its first bending mode (period ~1 ms at the loading of
experiments/scenes/griffith_3pb.yaml, a few per cent of the load); 0.1 ms removes the
higher-mode ringing without shifting a peak that builds over milliseconds."""


def astm_e399_shape_factor(alpha: float) -> float:
    """f(a/W) of the three-point-bend specimen with S/W = 4 (ASTM E399), K_I = P S f / (B W^1.5)."""
    if not 0 < alpha < 1:
        raise ValueError(f"astm_e399_shape_factor: a/W = {alpha!r}; expected a notch depth ratio in (0, 1)")
    return (3 * np.sqrt(alpha) * (1.99 - alpha * (1 - alpha) * (2.15 - 3.93 * alpha + 2.7 * alpha ** 2))
            / (2 * (1 + 2 * alpha) * (1 - alpha) ** 1.5))


def _resolved(scene: Any) -> Mapping:
    # A pydantic Scene (experiments/validation) or the resolved scene stored in a result file.
    return scene.resolved() if hasattr(scene, "resolved") else scene


def lefm_critical_load(scene: Any, body: str = "beam") -> float:
    """P_c = K_Ic B W^1.5 / (S f(a/W)) in N, with K_Ic = sqrt(E G_c / (1 - nu^2)) (plane strain).

    `scene` is an otmfrac Scene or its resolved mapping; the span S is the distance between the
    rigid bodies support_left and support_right, the material the beam's, G_c its fracture energy.
    """
    sc = _resolved(scene)
    try:
        beam = sc["bodies"][body]
        geo = beam["geometry"]
        mat = sc["materials"][beam["material"]]
        left, right = sc["rigid"]["support_left"], sc["rigid"]["support_right"]
    except KeyError as exc:
        raise KeyError(f"lefm_critical_load: the scene lacks {exc} (needs bodies.{body} with a notched_beam "
                       "geometry, its material, and rigid.support_left / support_right)") from None
    if geo.get("type") != "notched_beam":
        raise ValueError(f"lefm_critical_load: bodies.{body}.geometry.type = {geo.get('type')!r}; "
                         "expected 'notched_beam'")
    if not mat.get("fracture"):
        raise ValueError(f"lefm_critical_load: material {beam['material']!r} has no fracture model (no G_c)")
    span = abs(right["shape"]["center"][0] - left["shape"]["center"][0])
    e, nu, g_c = mat["youngs_modulus"], mat["poisson_ratio"], mat["fracture"]["energy"]
    k_ic = np.sqrt(e * g_c / (1 - nu ** 2))
    shape = astm_e399_shape_factor(geo["notch_depth"] / geo["depth"])
    return float(k_ic * geo["width"] * geo["depth"] ** 1.5 / (span * shape))


def _smoothed_reaction(ds: xr.Dataset, smoothing: float, caller: str) -> tuple[np.ndarray, np.ndarray]:
    t = times(ds)
    f = values(ds, "reaction_force")
    if t.size < 2:
        raise ValueError(f"{caller}: {t.size} time sample(s); need at least 2")
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(smoothing / dt)))
    return t, np.convolve(np.nan_to_num(f, nan=0.0), np.ones(n) / n, mode="same")


def peak_load(ds: xr.Dataset, smoothing: float = PEAK_SMOOTHING) -> tuple[float, float]:
    """(peak in N, its absolute time in s) of reaction_force after a centred moving average over
    `smoothing` seconds (see PEAK_SMOOTHING)."""
    t, smooth = _smoothed_reaction(ds, smoothing, "peak_load")
    i = int(np.argmax(smooth))
    return float(smooth[i]), float(t[i])


def initiation_load(ds: xr.Dataset, smoothing: float = PEAK_SMOOTHING) -> tuple[float, float]:
    """(smoothed reaction_force in N, absolute time in s) at the first sample with a failed point.

    LEFM's P_c is the load at which the crack starts to grow; in the slowly pushed beam the
    smoothed reaction can peak on a vibration before any point fails (h = 12.5 mm: 1.35 P_c at
    3.47 ms, first failure at 3.73 ms), so the peak alone is not the critical load. NaN, NaN when no
    point fails."""
    t, smooth = _smoothed_reaction(ds, smoothing, "initiation_load")
    i = _first_failure(ds)
    if i is None:
        return float("nan"), float("nan")
    return float(smooth[i]), float(t[i])


def _first_failure(ds: xr.Dataset) -> int | None:
    """Index of the first sample with a failed point, None when no point fails."""
    failed = values(ds, "n_failed")
    return int(np.argmax(failed > 0)) if np.any(failed > 0) else None


def static_initiation_load(ds: xr.Dataset) -> tuple[float, float, float]:
    """(k delta in N, absolute time in s, k in N/m) at the first sample with a failed point: the load
    that the beam's mid-span deflection delta carries in a static bend, with the stiffness k fitted to
    the run's own reaction force against that deflection over all samples before the first failure
    (least squares through the origin). NaN, NaN, NaN when no point fails.

    LEFM's K_I = P S f / (B W^1.5) is a static relation: the near-tip field follows the beam's bend,
    not the support reaction, which in the pushed beam rings with the first bending mode (period
    about 1 ms) around the static line. Which ring the first failure meets then decides the reaction
    there: at h = 12.5 / 10 mm, with nodes on the cylinders' contact lines, the smoothed reaction at
    the first failure is 1.30 / 0.70 P_c while k delta is 1.15 / 1.01 P_c (docs/performance.md
    "Eleventh part"). The fit needs midspan_deflection, reaction_force and n_failed."""
    t = times(ds)
    i = _first_failure(ds)
    if i is None:
        return float("nan"), float("nan"), float("nan")
    deflection = values(ds, "midspan_deflection")
    reaction = values(ds, "reaction_force")
    before = np.isfinite(deflection[:i]) & np.isfinite(reaction[:i])
    d, r = deflection[:i][before], reaction[:i][before]
    if d.size < 2 or not np.any(d != 0):
        raise ValueError(f"static_initiation_load: {d.size} sample(s) with a deflection before the first failure "
                         f"at {t[i]!r} s; need at least 2 with the beam deflected")
    k = float(np.dot(r, d) / np.dot(d, d))
    return float(k * deflection[i]), float(t[i]), k
