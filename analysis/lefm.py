"""Linear-elastic fracture mechanics of the three-point-bend specimen, and the peak load of a run.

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


def peak_load(ds: xr.Dataset, smoothing: float = PEAK_SMOOTHING) -> tuple[float, float]:
    """(peak in N, its absolute time in s) of reaction_force after a centred moving average over
    `smoothing` seconds (see PEAK_SMOOTHING)."""
    t = times(ds)
    f = values(ds, "reaction_force")
    if t.size < 2:
        raise ValueError(f"peak_load: {t.size} time sample(s); need at least 2")
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(smoothing / dt)))
    smooth = np.convolve(np.nan_to_num(f, nan=0.0), np.ones(n) / n, mode="same")
    i = int(np.argmax(smooth))
    return float(smooth[i]), float(t[i])
