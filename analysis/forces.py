"""Force peaks and the hammer's momentum balance."""
from __future__ import annotations

import numpy as np
import xarray as xr

from ._common import MissingResultError, interval_widths, rigid_names, scene, times, values

GRAVITY = 9.81
"""m/s^2, the value the SPEC fixes for `gravity: true`."""

_FORCE_NAMES = {"impact": "impact_force", "impact_force": "impact_force",
                "reaction": "reaction_force", "reaction_force": "reaction_force"}


def peak(ds: xr.Dataset, name: str) -> tuple[float, float]:
    """(maximum value in N, absolute time in s of its first occurrence) of impact_force or
    reaction_force (`name` may also be 'impact' or 'reaction'). (NaN, NaN) when the series holds
    no finite value."""
    if name not in _FORCE_NAMES:
        raise ValueError(f"peak: name = {name!r}; expected one of {sorted(_FORCE_NAMES)}")
    t = times(ds)
    force = values(ds, _FORCE_NAMES[name])
    if not np.any(np.isfinite(force)):
        return float("nan"), float("nan")
    k = int(np.nanargmax(force))
    return float(force[k]), float(t[k])


def hammer_impulse_check(ds: xr.Dataset, gravity: float | None = None) -> xr.Dataset:
    """Vertical momentum balance of the hammer.

    Compares the change of the hammer's momentum, m (v_z(t) - v_z(t0)), with the impulse of the
    forces on it, sum over the intervals of (impact_force_k - m g) (t_k - t_{k-1}): the impact
    force is the beam's upward push on the hammer and is stored as the mean over each interval,
    so the sum is the exact impulse the kernel applied. Returns `momentum_change` and `impulse`
    (N s, time series), and `relative_difference` (1, scalar): max |momentum_change - impulse|
    over max |momentum_change|.

    gravity (m/s^2): None reads the scene (`gravity: true` -> 9.81, false -> 0). The hammer mass
    is rigid.hammer.mass of the scene; a hammer without mass moves kinematically and has no
    momentum balance to check (ValueError).
    """
    if "hammer" not in rigid_names(ds):
        raise MissingResultError("hammer_impulse_check: the result has no rigid body named 'hammer'")
    sc = scene(ds)
    hammer = (sc.get("rigid") or {}).get("hammer") or {}
    mass = hammer.get("mass")
    if mass is None or not np.isfinite(float(mass)) or float(mass) <= 0:
        raise ValueError(f"hammer_impulse_check: rigid.hammer.mass = {mass!r}; expected a positive mass in kg "
                         "(a massless hammer moves at a prescribed velocity and has no momentum balance)")
    mass = float(mass)
    if gravity is None:
        if "gravity" not in sc:
            raise MissingResultError("hammer_impulse_check: the stored scene has no 'gravity' key; "
                                     "pass gravity= explicitly (m/s^2)")
        gravity = GRAVITY if sc["gravity"] else 0.0
    t = times(ds)
    if "impact_force" in ds.variables:
        force = values(ds, "impact_force")
    else:
        force = np.asarray(ds["contact_force"].sel(rigid="hammer", xyz="z").values, dtype=np.float64)
    vz = np.asarray(ds["rigid_velocity"].sel(rigid="hammer", xyz="z").values, dtype=np.float64)
    dt = interval_widths(t)
    momentum_change = mass * (vz - vz[0])
    impulse = np.cumsum(np.nan_to_num(force, nan=0.0) * dt - mass * gravity * dt)
    scale = float(np.max(np.abs(momentum_change))) if momentum_change.size else 0.0
    diff = float(np.max(np.abs(momentum_change - impulse))) if momentum_change.size else 0.0
    rel = diff / scale if scale > 0 else (0.0 if diff == 0 else float("inf"))
    coords = {"time": ("time", t, {"units": "s"})}
    out = xr.Dataset({
        "momentum_change": ("time", momentum_change,
                            {"units": "N s", "long_name": "change of the hammer's vertical momentum since t0"}),
        "impulse": ("time", impulse,
                    {"units": "N s", "long_name": "impulse of impact force and gravity on the hammer since t0"}),
        "relative_difference": ((), rel, {"units": "1",
                                          "long_name": "max |momentum change - impulse| over max |momentum change|"}),
    }, coords=coords)
    out.attrs.update(hammer_mass=mass, gravity=gravity)
    return out
