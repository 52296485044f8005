"""Crack front, crack speed and crack initiation from the stored crack_tip_height and n_failed.

The crack front is the running maximum of crack_tip_height (z of the highest failed point near
the notch plane, z = 0 at the beam's bottom face): failed points never heal, so the front may
only advance; the running maximum removes the dips that appear when the highest failed point
leaves the 'near the notch plane' band as the halves separate.
"""
from __future__ import annotations

import numpy as np
import xarray as xr

from ._common import data_array, first_crossing_time, local_polyfit_derivative, times, values

DEFAULT_SPEED_WINDOW = 20e-6
"""s: window of the local linear fit for the crack speed. The front of a run with a 2 mm point
spacing advances in steps of ~2 mm, i.e. one step per 5 us at 400 m/s; 20 us spans several steps
so the fitted slope averages over the staircase."""

DEFAULT_CONTACT_THRESHOLD = 1e-3
"""First contact is the first sample where impact_force exceeds this fraction of its peak. The
penalty contact force is exactly zero before contact, so any small fraction works; 1e-3 ignores
round-off and the force of a hammer merely resting on a beam under gravity (~1 kN against peaks
of ~100 kN)."""


def crack_front(ds: xr.Dataset) -> xr.DataArray:
    """Crack front height above the beam's bottom face (m): the running maximum of
    crack_tip_height, NaN before the first failed point."""
    t = times(ds)
    tip = values(ds, "crack_tip_height")
    # fmax ignores NaN, so the running maximum stays NaN only until the first finite sample
    front = np.fmax.accumulate(tip) if tip.size else tip
    return data_array("crack_front", front, t, "m",
                      "crack front height above the bottom face (running maximum of crack_tip_height)")


def crack_speed(ds: xr.Dataset, window: float = DEFAULT_SPEED_WINDOW) -> xr.DataArray:
    """Crack speed (m/s): at each sample, the slope of a straight line fitted by least squares to
    the crack front over the samples within +- window / 2 (one-sided near the ends and at the
    initiation). NaN before initiation. Exact for a front linear in time within the window; at a
    kink between two speeds the result blends them over one window."""
    t = times(ds)
    front = crack_front(ds).values
    speed = local_polyfit_derivative(t, front, window, degree=1, derivative=1)
    da = data_array("crack_speed", speed, t, "m s-1", "crack speed (local linear fit of the crack front)")
    da.attrs["window"] = window
    return da


def first_contact_time(ds: xr.Dataset, threshold: float = DEFAULT_CONTACT_THRESHOLD) -> float:
    """Time (s) of the first sample at which impact_force exceeds `threshold` times its peak.

    Contact forces are means over the sampling interval ending at each time, so contact began
    within the interval ending at the returned time: the resolution is one sampling interval.
    NaN when the hammer never pushes on the beam.
    """
    if not 0 < threshold < 1:
        raise ValueError(f"first_contact_time: threshold = {threshold!r}; expected a fraction of the peak in (0, 1)")
    t = times(ds)
    force = values(ds, "impact_force")
    if not np.any(np.isfinite(force)):
        return float("nan")
    peak = float(np.nanmax(force))
    if peak <= 0:
        return float("nan")
    above = np.flatnonzero(force > threshold * peak)
    return float(t[above[0]])


def initiation_time(ds: xr.Dataset, relative: bool = True) -> float:
    """Time (s) of the first sample with n_failed > 0; relative to first_contact_time when
    `relative` (NaN if there is no contact), absolute otherwise. NaN when nothing fails."""
    t = times(ds)
    failed = values(ds, "n_failed")
    hit = np.flatnonzero(np.nan_to_num(failed, nan=0.0) > 0)
    if hit.size == 0:
        return float("nan")
    t_init = float(t[hit[0]])
    if relative:
        return t_init - first_contact_time(ds)
    return t_init


def front_arrival_time(ds: xr.Dataset, height: float) -> float:
    """First time (s, absolute) the crack front reaches `height` (m), interpolating linearly
    between samples; NaN if it never does."""
    return first_crossing_time(times(ds), crack_front(ds).values, height)


def mean_crack_speed(ds: xr.Dataset, z0: float = 0.05, z1: float = 0.09) -> float:
    """(z1 - z0) / (t(z1) - t(z0)) in m/s, t(z) being the first time the crack front reaches z
    (linear interpolation between samples). If the front first appears above z0, t(z0) is the
    time it first appears. NaN when the front never reaches z1."""
    if not z1 > z0:
        raise ValueError(f"mean_crack_speed: z0 = {z0!r} m, z1 = {z1!r} m; expected z1 > z0")
    t0 = front_arrival_time(ds, z0)
    t1 = front_arrival_time(ds, z1)
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 <= t0:
        return float("nan")
    return (z1 - z0) / (t1 - t0)


def initial_crack_speed(ds: xr.Dataset, growth: float = 0.010) -> float:
    """Mean crack speed (m/s) over the first `growth` metres of growth beyond the height at
    which the front first appears. NaN without a crack or when it grows less than that."""
    front = crack_front(ds).values
    finite = np.flatnonzero(np.isfinite(front))
    if finite.size == 0:
        return float("nan")
    z_start = float(front[finite[0]])
    return mean_crack_speed(ds, z_start, z_start + growth)
