"""Shared helpers of the analysis modules: checked access to result variables and the scene,
local least-squares derivatives, first-crossing times.

Everything here works on plain numpy arrays taken out of an otmfrac result Dataset, so the
public functions stay thin and the numerics are tested once.
"""
from __future__ import annotations

import json
from math import factorial
from typing import Any

import numpy as np
import xarray as xr

from otmfrac.variables import TIME_SERIES


class MissingResultError(KeyError):
    """The result Dataset lacks a variable, a rigid body or a scene key that an analysis needs.

    A KeyError so that callers that tolerate absent data (summary_row) catch it with the
    lookup errors xarray itself raises.
    """

    def __str__(self) -> str:  # KeyError's default repr-quotes the message
        return str(self.args[0]) if self.args else ""


def require(ds: xr.Dataset, name: str) -> xr.DataArray:
    """The variable `name` of `ds`, or a MissingResultError naming it and what is there."""
    if name not in ds.variables:
        have = ", ".join(sorted(str(v) for v in ds.data_vars)) or "none"
        raise MissingResultError(
            f"result variable {name!r} is needed but absent from the dataset (variables present: {have})")
    return ds[name]


def values(ds: xr.Dataset, name: str) -> np.ndarray:
    """Float64 samples of a time series, checked to lie along `time`."""
    da = require(ds, name)
    if da.dims != ("time",):
        raise ValueError(f"result variable {name!r} has dims {da.dims}; expected ('time',)")
    return np.asarray(da.values, dtype=np.float64)


def times(ds: xr.Dataset) -> np.ndarray:
    """The time coordinate (s), checked to be strictly increasing."""
    if "time" not in ds.coords and "time" not in ds.variables:
        raise MissingResultError("result dataset has no 'time' coordinate")
    t = np.asarray(ds["time"].values, dtype=np.float64)
    if t.size and np.any(np.diff(t) <= 0):
        raise ValueError("the 'time' coordinate of the result dataset is not strictly increasing")
    return t


def scene(ds: xr.Dataset) -> dict[str, Any]:
    """The resolved scene stored as JSON in the global attribute `scene`."""
    raw = ds.attrs.get("scene")
    if raw is None:
        raise MissingResultError("result dataset has no global attribute 'scene' (the resolved scene as JSON)")
    if isinstance(raw, dict):
        return raw
    try:
        parsed = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise ValueError(f"global attribute 'scene' is not valid JSON: {exc}") from exc
    if not isinstance(parsed, dict):
        raise ValueError(f"global attribute 'scene' decodes to {type(parsed).__name__}; expected a mapping")
    return parsed


def scene_get(sc: dict[str, Any], dotted: str) -> Any:
    """sc['a']['b']... for the dotted key 'a.b...', with an error naming the full key."""
    node: Any = sc
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise MissingResultError(f"scene key {dotted!r} is needed but absent from the stored scene")
        node = node[part]
    return node


def rigid_names(ds: xr.Dataset) -> list[str]:
    if "rigid" not in ds.coords and "rigid" not in ds.dims:
        return []
    return [str(r) for r in np.atleast_1d(ds["rigid"].values)]


def data_array(name: str, data: np.ndarray, t: np.ndarray, units: str | None = None,
               long_name: str | None = None) -> xr.DataArray:
    """A time series with units: from the variable registry when the name is registered there."""
    attrs: dict[str, str] = {}
    if name in TIME_SERIES:
        attrs = {"units": TIME_SERIES[name].units, "long_name": TIME_SERIES[name].long_name}
    if units is not None:
        attrs["units"] = units
    if long_name is not None:
        attrs["long_name"] = long_name
    return xr.DataArray(np.asarray(data, dtype=np.float64), dims=("time",),
                        coords={"time": ("time", t, {"units": "s", "long_name": "simulated time"})},
                        name=name, attrs=attrs)


def local_polyfit_derivative(t: np.ndarray, y: np.ndarray, window: float, degree: int,
                             derivative: int) -> np.ndarray:
    """Derivative of order `derivative` at every sample of y(t), from a least-squares polynomial
    of `degree` fitted to the finite samples with |t_j - t_i| <= window / 2.

    A Savitzky-Golay filter generalised to uneven sampling and to gaps (NaN samples are left out
    of each fit). Near the ends the window is cut off and the fit becomes one-sided: still exact
    for a polynomial of `degree`, noisier for data. Where fewer than degree + 1 finite samples (at
    distinct times) fall in the window, or y_i itself is NaN, the result is NaN.
    """
    if not np.isfinite(window) or window <= 0:
        raise ValueError(f"smoothing window = {window!r} s; expected a positive number of seconds")
    if derivative > degree:
        raise ValueError(f"derivative order {derivative} exceeds the polynomial degree {degree}")
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    out = np.full(t.shape, np.nan)
    half = 0.5 * window
    # scale the abscissa by the half window so the Vandermonde matrix stays well conditioned
    lo = np.searchsorted(t, t - half * (1 + 1e-12), side="left")
    hi = np.searchsorted(t, t + half * (1 + 1e-12), side="right")
    scale_factor = factorial(derivative) / half ** derivative
    for i in range(t.size):
        if not np.isfinite(y[i]):
            continue
        tj = t[lo[i]:hi[i]]
        yj = y[lo[i]:hi[i]]
        ok = np.isfinite(yj)
        if np.count_nonzero(ok) < degree + 1:
            continue
        s = (tj[ok] - t[i]) / half
        vander = np.vander(s, degree + 1, increasing=True)
        coef, _, rank, _ = np.linalg.lstsq(vander, yj[ok], rcond=None)
        if rank < degree + 1:
            continue
        out[i] = coef[derivative] * scale_factor
    return out


def first_crossing_time(t: np.ndarray, y: np.ndarray, level: float) -> float:
    """First time a (non-decreasing, NaN-prefixed) series reaches `level`, by linear interpolation
    between the last sample below and the first at or above it; NaN if it never does. When the
    first finite sample is already at or above the level, its time is returned (no extrapolation
    backwards into the samples where the series is undefined)."""
    y = np.asarray(y, dtype=np.float64)
    reached = np.flatnonzero(np.isfinite(y) & (y >= level))
    if reached.size == 0:
        return float("nan")
    k = int(reached[0])
    if k == 0 or not np.isfinite(y[k - 1]) or y[k] == y[k - 1]:
        return float(t[k])
    frac = (level - y[k - 1]) / (y[k] - y[k - 1])
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def interval_widths(t: np.ndarray) -> np.ndarray:
    """dt_k = t_k - t_{k-1}, with 0 for the first sample (it closes no interval)."""
    dt = np.zeros_like(t, dtype=np.float64)
    dt[1:] = np.diff(t)
    return dt


def last_finite(series) -> float:
    """The last finite value of a series, NaN if it has none: the value 'at the end of the run'
    that survives a trailing NaN sample."""
    series = np.asarray(series, dtype=np.float64).reshape(-1)
    finite = np.flatnonzero(np.isfinite(series))
    return float(series[finite[-1]]) if finite.size else float("nan")
