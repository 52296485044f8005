"""Convergence in the discretisation and cost: observed order, Richardson extrapolation, error
against wall-clock time, and the scalar quantities the convergence study measures.

The model of a quantity computed at nodal spacing h is q(h) = q0 + C h^p for h small enough.
- `observed_order` fits p (and C) by least squares to log|q - q_ref| against log h.
- `richardson` solves the model exactly through three levels h1 > h2 > h3 with arbitrary
  ratios (the ratios are taken from the h values, not assumed to be 2): p from
  (q1 - q2) / (q2 - q3) = (h1^p - h2^p) / (h2^p - h3^p), then q0 = q3 - (q2 - q3) / ((h2/h3)^p - 1).
  With a constant ratio r this is the textbook p = ln((q1 - q2)/(q2 - q3)) / ln r (Roache,
  Verification and Validation in Computational Science and Engineering, 1998, sec. 5.4).
- `convergence_table` gives, per level, the error against a reference (analytic, Richardson or
  the finest level) with the wall time of the run, and the fitted orders against h and against
  wall time.

`QUANTITIES` names the scalars the study extracts from a result file, each with its units and,
where one exists, the analytic value computed from the run's stored scene.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from . import lefm
from ._common import MissingResultError, first_crossing_time, scene, times
from .summary import SUMMARY_UNITS, summary_row

REFERENCE_KINDS = ("analytic", "richardson", "finest")


# --------------------------------------------------------------------------------------------
# Orders and extrapolation
# --------------------------------------------------------------------------------------------

def _as_levels(h: Sequence[float], q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    h = np.asarray(h, dtype=float)
    q = np.asarray(q, dtype=float)
    if h.shape != q.shape or h.ndim != 1:
        raise ValueError(f"h and q must be 1-D of one length; got shapes {h.shape} and {q.shape}")
    if np.any(~np.isfinite(h)) or np.any(h <= 0):
        raise ValueError(f"h = {h.tolist()}; expected positive finite spacings")
    if np.unique(h).size != h.size:
        raise ValueError(f"h = {h.tolist()}; expected distinct spacings")
    return h, q


def observed_order(h: Sequence[float], error: Sequence[float]) -> tuple[float, float]:
    """(p, C) of |error| = C h^p: the least-squares line through (log h, log |error|).

    Levels whose error is zero or not finite are left out (the finest level against itself, a
    failed run); NaN, NaN when fewer than two levels remain.
    """
    h, e = _as_levels(h, error)
    e = np.abs(e)
    ok = np.isfinite(e) & (e > 0)
    if np.count_nonzero(ok) < 2:
        return float("nan"), float("nan")
    p, log_c = np.polyfit(np.log(h[ok]), np.log(e[ok]), 1)
    return float(p), float(np.exp(log_c))


def _spread_ratio(p: float, h1: float, h2: float, h3: float) -> float:
    # (h1^p - h2^p) / (h2^p - h3^p), written in ratios so that large p does not overflow
    a, b = h1 / h2, h3 / h2
    return (a ** p - 1.0) / (1.0 - b ** p)


# Orders outside these bounds mean the levels are not in the asymptotic range: the drop-weight
# levels 9 / 6.7 / 5 mm gave p = 0.04 for the crack initiation time and an extrapolated -1 ms.
RICHARDSON_ORDER_BOUNDS = (0.5, 8.0)


def richardson(h: Sequence[float], q: Sequence[float],
               p_bounds: tuple[float, float] = RICHARDSON_ORDER_BOUNDS) -> dict:
    """Richardson extrapolation from the three finest levels of (h, q).

    Returns dict(q0, p, h=(h1, h2, h3), q=(q1, q2, q3)), h1 > h2 > h3. The order solves the
    three-level model exactly (module docstring) by bisection on p within `p_bounds`; q0 and p are
    NaN when the levels do not converge monotonically (q1 - q2 and q2 - q3 of different signs,
    or the differences not shrinking), when the order lies outside `p_bounds`, or when q0 would
    have the opposite sign of the finest level.
    """
    h, q = _as_levels(h, q)
    if h.size < 3:
        raise ValueError(f"richardson: {h.size} level(s); need three")
    order = np.argsort(h)[::-1]
    h1, h2, h3 = (float(x) for x in h[order][-3:])
    q1, q2, q3 = (float(x) for x in q[order][-3:])
    out = {"q0": float("nan"), "p": float("nan"), "h": (h1, h2, h3), "q": (q1, q2, q3)}
    if not all(np.isfinite([q1, q2, q3])):
        return out
    d21, d32 = q1 - q2, q2 - q3
    if d32 == 0.0:
        # converged to round-off on the two finest levels
        if d21 == 0.0:
            out.update(q0=q3)
        return out
    target = d21 / d32
    lo, hi = p_bounds
    f_lo = _spread_ratio(lo, h1, h2, h3) - target
    f_hi = _spread_ratio(hi, h1, h2, h3) - target
    # The spread ratio increases monotonically with p (from h1/h2-type ratios > 1), so a root in
    # the bounds exists iff the signs differ; ratio <= 1 (oscillating or diverging) has none.
    if not (target > 0 and f_lo * f_hi < 0):
        return out
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f_mid = _spread_ratio(mid, h1, h2, h3) - target
        if f_mid == 0 or hi - lo < 1e-13 * max(1.0, mid):
            break
        if f_lo * f_mid < 0:
            hi = mid
        else:
            lo, f_lo = mid, f_mid
    p = 0.5 * (lo + hi)
    q0 = q3 - d32 / ((h2 / h3) ** p - 1.0)
    if q0 * q3 < 0.0:
        # An extrapolation past zero (a negative dissipated energy or crack speed from the
        # drop-weight levels) says the levels are not yet asymptotic, not what the limit is.
        return out
    out.update(q0=float(q0), p=float(p))
    return out


def convergence_table(h: Sequence[float], q: Sequence[float], wall_time: Sequence[float],
                      reference: str = "richardson", exact: float | None = None) -> tuple[pd.DataFrame, dict]:
    """Errors of a quantity over the levels and the orders they show.

    reference: 'analytic' (needs `exact`), 'richardson' (the three finest levels; when they do not
    converge monotonically the finest level is used instead and `reference_kind` says so) or
    'finest'. Returns (table, info): the table has a row per level sorted by decreasing h with
    h, value, reference, error (value - reference), relative_error (error / |reference|) and
    wall_time; info holds reference, reference_kind, order_h (observed order in h), order_cost
    (slope of log |error| against log wall_time, negative when more time buys less error),
    richardson_order (the three-level p, NaN when not used or not found) and n_levels.
    """
    if reference not in REFERENCE_KINDS:
        raise ValueError(f"reference = {reference!r}; expected one of {REFERENCE_KINDS}")
    h, q = _as_levels(h, q)
    wall = np.asarray(wall_time, dtype=float)
    if wall.shape != h.shape:
        raise ValueError(f"wall_time has shape {wall.shape}; expected {h.shape} (one per level)")
    order = np.argsort(h)[::-1]
    h, q, wall = h[order], q[order], wall[order]
    p_rich = float("nan")
    if reference == "analytic":
        if exact is None or not np.isfinite(exact):
            raise ValueError(f"reference 'analytic' needs a finite exact value; got {exact!r}")
        ref, kind = float(exact), "analytic"
    elif reference == "richardson" and np.count_nonzero(np.isfinite(q)) >= 3:
        finite = np.isfinite(q)
        rich = richardson(h[finite], q[finite])
        if np.isfinite(rich["q0"]):
            ref, kind, p_rich = rich["q0"], "richardson", rich["p"]
        else:
            ref, kind = float(q[finite][-1]), "finest"
    else:
        finite = np.flatnonzero(np.isfinite(q))
        ref, kind = (float(q[finite[-1]]) if finite.size else float("nan")), "finest"
    error = q - ref
    rel = error / abs(ref) if ref not in (0.0,) and np.isfinite(ref) else np.full_like(error, np.nan)
    table = pd.DataFrame({"h": h, "value": q, "reference": ref, "error": error, "relative_error": rel,
                          "wall_time": wall})
    order_h, _ = observed_order(h, error)
    # A fitted slope is an order of convergence only where the error falls at every refinement
    # (the Griffith levels 12.5 -> 6.7 mm gave -17, -9, -9, -0.3 %: slope 5.8, but no order).
    finite_error = np.abs(error[np.isfinite(error)])
    monotone = bool(finite_error.size >= 2 and np.all(np.diff(finite_error) < 0))
    ok = np.isfinite(wall) & (wall > 0)
    order_cost = float("nan")
    if np.count_nonzero(ok) >= 2 and np.unique(wall[ok]).size == np.count_nonzero(ok):
        order_cost, _ = observed_order(wall[ok], error[ok])
    info = {"reference": ref, "reference_kind": kind, "order_h": order_h, "order_cost": order_cost,
            "richardson_order": p_rich, "n_levels": int(h.size), "error_monotone": monotone}
    return table, info


# --------------------------------------------------------------------------------------------
# Quantities of the bar impact (experiments/scenes/bar_impact.yaml)
# --------------------------------------------------------------------------------------------

def _only_body(sc: Mapping) -> tuple[str, Mapping]:
    bodies = sc.get("bodies") or {}
    if len(bodies) != 1:
        raise ValueError(f"the bar quantities need a scene with one deformable body; it has {sorted(bodies)}")
    return next(iter(bodies.items()))


def _bar_wall_force(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(t, force of the bar on its rigid wall, positive pushing into it)."""
    if "contact_force" not in ds.variables or "rigid" not in ds.coords:
        raise MissingResultError("the bar quantities need contact_force on a rigid body")
    rigid = [str(r) for r in np.atleast_1d(ds["rigid"].values)]
    if len(rigid) != 1:
        raise ValueError(f"the bar quantities need exactly one rigid body (the wall); the result has {rigid}")
    f = -np.asarray(ds["contact_force"].sel(rigid=rigid[0], xyz="z").values, dtype=float)
    return times(ds), f


def bar_contact_window(ds: xr.Dataset) -> tuple[float, float]:
    """(start, end) of the bar's contact with the wall (s).

    The stored force is the mean over each sampling interval (t_{k-1}, t_k], so contact began in
    the first interval with a non-zero force and ended in the last one; the estimate takes the
    middle of each of these intervals (error at most half an interval, 0.25 us in
    bar_impact.yaml against a 79 us contact). Intervals of zero force in between are the
    penalty contact's chatter (seen at small cfl), not a separation: the bar leaves the wall
    once, at 5 m/s, and does not return within the run. A record that ends in contact has no
    duration (ValueError).
    """
    t, f = _bar_wall_force(ds)
    on = np.flatnonzero(f > 0)
    if on.size == 0:
        raise ValueError("the bar never pushes on the wall")
    k1, k2 = int(on[0]), int(on[-1])
    if k2 == t.size - 1:
        raise ValueError("the bar is still on the wall at the end of the run; raise end_time")
    start = 0.5 * (t[k1 - 1] + t[k1]) if k1 > 0 else float(t[0])
    end = 0.5 * (t[k2 - 1] + t[k2])
    return float(start), float(end)


def bar_contact_duration(ds: xr.Dataset) -> float:
    """Duration (s) of the first contact of the bar with the wall (`bar_contact_window`)."""
    start, end = bar_contact_window(ds)
    return end - start


def _middle_half(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    start, end = bar_contact_window(ds)
    t = times(ds)
    quarter = 0.25 * (end - start)
    return t, (t >= start + quarter) & (t <= end - quarter)


def bar_force_plateau(ds: xr.Dataset) -> float:
    """Mean force (N) on the wall over the middle half of the contact: the plateau rho c v A of the
    1D solution, away from the rise and the fall; the mean also averages out the chatter of the
    penalty contact between the end face's nodes."""
    t, f = _bar_wall_force(ds)
    _, mid = _middle_half(ds)
    if np.count_nonzero(mid) < 2:
        raise ValueError("fewer than two samples in the middle half of the contact; lower output.interval")
    return float(np.mean(f[mid]))


def _bar_gauges(ds: xr.Dataset) -> tuple[list[str], dict[str, float]]:
    """The stored gauges' names (in result order) and their distances from the bar's impacted end."""
    sc = scene(ds)
    _, body = _only_body(sc)
    names = [str(g) for g in np.atleast_1d(ds["gauge"].values)] if "gauge" in ds.coords else []
    if not names:
        raise MissingResultError("the bar's wave speed needs a gauge (gauge_strain)")
    gauges = {g["name"]: g for g in sc.get("gauges", [])}
    missing = [n for n in names if n not in gauges]
    if missing:
        raise MissingResultError(f"gauge {missing[0]!r} is not in the stored scene (gauges: {sorted(gauges)})")
    z0 = float(body["geometry"]["min"][2])
    return names, {n: float(gauges[n]["position"][2]) - z0 for n in names}


def bar_front_arrival(ds: xr.Dataset, name: str, level_gauge: str) -> float:
    """When the compressive front reaches half the plateau strain at gauge `name`, the plateau being
    level_gauge's mean over the middle half of the contact (a gauge whose plateau holds that window:
    one in the bar's first half, or at mid-length)."""
    t, mid = _middle_half(ds)
    plateau = float(np.mean(np.asarray(ds["gauge_strain"].sel(gauge=level_gauge).values, dtype=float)[mid]))
    if not plateau < 0:
        raise ValueError(f"gauge {level_gauge!r}: mean strain {plateau!r} over the plateau window; expected compression")
    strain = np.asarray(ds["gauge_strain"].sel(gauge=name).values, dtype=float)
    # first_crossing_time needs a rising series: follow the compression as a positive number
    arrival = first_crossing_time(t, -strain, -0.5 * plateau)
    start, _ = bar_contact_window(ds)
    if not np.isfinite(arrival) or arrival <= start:
        raise ValueError(f"gauge {name!r}: no arrival of the compressive front after the contact start")
    return arrival


def bar_wave_speed(ds: xr.Dataset, gauge: str | None = None) -> float:
    """Wave speed (m/s) from the arrival of the compressive front at a gauge.

    The gauge at distance d from the impacted end sees the strain -v/c from d/c until the
    unloading wave reflected from the free end comes back; for the mid-length gauge of
    bar_impact.yaml that is the middle half of the contact. The arrival is the first time the
    strain reaches half its mean over that window (the middle of a smeared front travels at c
    whatever the smearing), and c = d / (arrival - contact start). The time includes the launch of
    the front by the penalty contact, a rise over a few time steps (its springs have omega dt =
    sqrt(kappa), docs/contact.md), so this speed falls with the step; bar_wave_speed_between_gauges
    leaves the launch out.
    """
    names, distance = _bar_gauges(ds)
    name = gauge or names[0]
    if name not in distance:
        raise MissingResultError(f"gauge {name!r} is not among the stored gauges {names}")
    start, _ = bar_contact_window(ds)
    return distance[name] / (bar_front_arrival(ds, name, name) - start)


def bar_wave_speed_between_gauges(ds: xr.Dataset) -> float:
    """Wave speed (m/s) from the front's time of flight between the gauges nearest to and farthest from
    the impacted end: c = (d_far - d_near) / (arrival_far - arrival_near), each arrival at half the
    near gauge's plateau strain (one level for both, so that a front of the same shape gives the same
    delay at both). The contact's launch of the front, common to both arrivals, drops out: this is the
    speed of the wave in the bar, which the scheme's dispersion alone sets."""
    names, distance = _bar_gauges(ds)
    if len(names) < 2:
        raise MissingResultError("bar_wave_speed_between_gauges needs two gauges along the bar")
    near, far = min(names, key=distance.get), max(names, key=distance.get)
    if not distance[far] > distance[near]:
        raise ValueError(f"gauges {near!r} and {far!r} lie at the same distance from the impacted end")
    t_near, t_far = bar_front_arrival(ds, near, near), bar_front_arrival(ds, far, near)
    return (distance[far] - distance[near]) / (t_far - t_near)


def bar_exact(ds: xr.Dataset) -> dict[str, float]:
    """The 1D rod-impact solution for the stored scene: c = sqrt(E / rho), plateau rho c v A,
    contact 2 L / c. Exact only for poisson_ratio 0 (uniaxial stress = uniaxial strain), which is
    therefore required."""
    sc = scene(ds)
    _, body = _only_body(sc)
    mat = sc["materials"][body["material"]]
    if mat["poisson_ratio"] != 0:
        raise ValueError(f"bar_exact: poisson_ratio = {mat['poisson_ratio']!r}; the 1D solution needs 0")
    if body["geometry"].get("type") != "box":
        raise ValueError("bar_exact: the bar must be a box")
    lo, hi = np.asarray(body["geometry"]["min"], float), np.asarray(body["geometry"]["max"], float)
    c = float(np.sqrt(mat["youngs_modulus"] / mat["density"]))
    v = abs(float(body["velocity"][2]))
    area = float((hi[0] - lo[0]) * (hi[1] - lo[1]))
    return {"bar_force_plateau": mat["density"] * c * v * area, "bar_contact_duration": 2 * (hi[2] - lo[2]) / c,
            "bar_wave_speed": c, "bar_wave_speed_between_gauges": c}


# --------------------------------------------------------------------------------------------
# The registry
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Quantity:
    units: str
    long_name: str
    extract: Callable[[xr.Dataset], float]
    exact: Callable[[xr.Dataset], float] | None = None


def _from_summary(key: str) -> Callable[[xr.Dataset], float]:
    return lambda ds: summary_row(ds)[key]


def _bar_exact(key: str) -> Callable[[xr.Dataset], float]:
    return lambda ds: bar_exact(ds)[key]


QUANTITIES: dict[str, Quantity] = {
    "bar_force_plateau": Quantity("N", "force plateau on the wall", bar_force_plateau,
                                  _bar_exact("bar_force_plateau")),
    "bar_contact_duration": Quantity("s", "contact duration", bar_contact_duration,
                                     _bar_exact("bar_contact_duration")),
    "bar_wave_speed": Quantity("m s-1", "wave speed (gauge arrival)", bar_wave_speed, _bar_exact("bar_wave_speed")),
    "bar_wave_speed_between_gauges": Quantity("m s-1", "wave speed (time of flight between two gauges)",
                                              bar_wave_speed_between_gauges,
                                              _bar_exact("bar_wave_speed_between_gauges")),
    "griffith_critical_load": Quantity("N", "static load k delta of the mid-span deflection at the first failure vs LEFM P_c",
                                       lambda ds: lefm.static_initiation_load(ds)[0],
                                       lambda ds: lefm.lefm_critical_load(scene(ds))),
}
for _key, _long in (("peak_reaction_force", "peak reaction force"),
                    ("peak_reaction_force_time", "time of the peak reaction force after contact"),
                    ("crack_initiation_time", "crack initiation time after contact"),
                    ("mean_crack_speed_50_90mm", "mean crack speed over 50-90 mm"),
                    ("fracture_energy_dissipated", "dissipated fracture energy")):
    QUANTITIES[_key] = Quantity(SUMMARY_UNITS[_key], _long, _from_summary(_key))


def extract(ds: xr.Dataset, names: Sequence[str]) -> dict[str, float]:
    """name -> value of each quantity for one run; NaN when the run lacks what it needs (a crack
    that never reaches 90 mm, a bar still on the wall), so one short run does not stop a study."""
    unknown = [n for n in names if n not in QUANTITIES]
    if unknown:
        raise ValueError(f"unknown convergence quantities {unknown}; known: {sorted(QUANTITIES)}")
    out = {}
    for name in names:
        try:
            out[name] = float(QUANTITIES[name].extract(ds))
        except (KeyError, ValueError, IndexError):
            out[name] = float("nan")
    return out


def exact_value(ds: xr.Dataset, name: str) -> float:
    """The analytic value of quantity `name` for the run's scene (ValueError when it has none)."""
    fn = QUANTITIES[name].exact
    if fn is None:
        raise ValueError(f"quantity {name!r} has no analytic value; use reference 'richardson' or 'finest'")
    return float(fn(ds))


# --------------------------------------------------------------------------------------------
# One case of a study: runs -> per-run values and the convergence summary
# --------------------------------------------------------------------------------------------

_RUN_ATTRS = ("wall_time", "n_points", "n_steps")


def _run_attr(ds: xr.Dataset, name: str) -> float:
    try:
        return float(ds.attrs[name])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def case_values(datasets: Sequence[xr.Dataset], quantities: Sequence[str]) -> pd.DataFrame:
    """A row per run: each quantity's value, its analytic value where there is one
    (`exact_<name>`), and the run's wall_time (s), n_points and n_steps."""
    rows = []
    for ds in datasets:
        row = extract(ds, quantities)
        for name in quantities:
            if QUANTITIES[name].exact is not None:
                try:
                    row[f"exact_{name}"] = exact_value(ds, name)
                except (KeyError, ValueError, IndexError):
                    row[f"exact_{name}"] = float("nan")
        row.update({a: _run_attr(ds, a) for a in _RUN_ATTRS})
        rows.append(row)
    return pd.DataFrame(rows)


def case_summary(values: pd.DataFrame, parameter: str, quantities: Sequence[str], reference: str,
                 order: bool = True) -> pd.DataFrame:
    """The convergence rows of one group of runs that differ only in `parameter`.

    values: case_values' table with the column `parameter` (the swept value of each run).
    order: whether `parameter` is a spacing (fit the order in it, allow Richardson); for
    another parameter (gamma, cfl) order_h stays NaN and the reference must be analytic or finest.
    Returns a row per quantity and level: quantity, units, parameter, parameter_value, value,
    reference, reference_kind, error, relative_error, wall_time, n_points, n_steps, order_h,
    order_cost, richardson_order, n_levels, error_monotone (|error| falls at every refinement, so that
    order_h is an order of convergence).
    """
    if not order and reference == "richardson":
        raise ValueError(f"reference 'richardson' needs a spacing to refine; {parameter!r} is not one")
    frames = []
    for name in quantities:
        exact = None
        if reference == "analytic":
            column = values.get(f"exact_{name}")
            if column is None:
                raise ValueError(f"quantity {name!r} has no analytic value; use reference 'richardson' or 'finest'")
            exact_values = column.to_numpy(dtype=float)
            exact = float(exact_values[0])
            if not np.allclose(exact_values, exact, rtol=1e-12, atol=0):
                raise ValueError(f"quantity {name!r}: the analytic value differs between the runs "
                                 f"({exact_values.tolist()}); a convergence group must share one answer")
        table, info = convergence_table(values[parameter].to_numpy(dtype=float), values[name].to_numpy(dtype=float),
                                        values["wall_time"].to_numpy(dtype=float), reference, exact)
        extra = values.set_index(parameter).loc[table["h"], ["n_points", "n_steps"]].to_numpy()
        table = table.rename(columns={"h": "parameter_value"})
        table.insert(0, "parameter", parameter)
        table.insert(0, "units", QUANTITIES[name].units)
        table.insert(0, "quantity", name)
        table["n_points"], table["n_steps"] = extra[:, 0], extra[:, 1]
        table["reference_kind"] = info["reference_kind"]
        table["order_h"] = info["order_h"] if order else float("nan")
        table["order_cost"] = info["order_cost"]
        table["richardson_order"] = info["richardson_order"]
        table["n_levels"] = info["n_levels"]
        table["error_monotone"] = info["error_monotone"]
        frames.append(table)
    return pd.concat(frames, ignore_index=True)


def plot_case(summary: pd.DataFrame, out_dir, title: str = "", spacing: bool = True) -> list:
    """error_vs_<parameter>.png and error_vs_wall_time.png of one case (log-log, a line per
    quantity and group): the relative error |q - q_ref| / |q_ref| against the parameter (mm for
    a spacing) and against the run's wall-clock time. Returns the paths written."""
    from pathlib import Path

    from matplotlib.figure import Figure

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parameter = str(summary["parameter"].iloc[0])
    scale, x_label = (1e3, f"{parameter}: nodal spacing (mm)") if spacing else (1.0, f"{parameter} (1)")
    written = []
    for x_name, x_col, x_scale, label in (
            (parameter, "parameter_value", scale, x_label),
            ("wall_time", "wall_time", 1.0, "wall-clock time of the run (s)")):
        fig = Figure(figsize=(6.4, 4.6), layout="constrained")
        ax = fig.add_subplot()
        plotted = 0
        keys = ["quantity"] + (["group"] if "group" in summary.columns else [])
        for i, (key, part) in enumerate(summary.groupby(keys, sort=False)):
            key = key if isinstance(key, tuple) else (key,)
            err = np.abs(part["relative_error"].to_numpy(dtype=float))
            x = part[x_col].to_numpy(dtype=float) * x_scale
            ok = np.isfinite(err) & (err > 0) & np.isfinite(x) & (x > 0)
            if not np.any(ok):
                continue
            info = part.iloc[0]
            slope = info["order_h"] if x_col == "parameter_value" else info["order_cost"]
            name = " ".join(str(k) for k in key if str(k))
            tag = f" (slope {slope:.2f})" if np.isfinite(slope) else ""
            if tag and not bool(info.get("error_monotone", True)):
                tag = tag[:-1] + ", not monotone: no order)"
            # in order of x: wall times need not follow the levels' order on a busy machine
            by_x = np.argsort(x[ok])
            ax.loglog(x[ok][by_x], err[ok][by_x], "o-", color=f"C{i % 10}", label=f"{name}{tag}")
            plotted += 1
        if x_col == "parameter_value":
            # a handful of levels over less than a decade: label them, not the powers of ten
            levels = np.unique(summary[x_col].to_numpy(dtype=float) * x_scale)
            levels = levels[np.isfinite(levels) & (levels > 0)]
            ax.set_xticks(levels, [f"{v:.3g}" for v in levels])
            ax.set_xticks([], minor=True)
        ax.set_xlabel(label)
        ax.set_ylabel("relative error |q - q_ref| / |q_ref| (1)")
        kinds = ", ".join(sorted(set(summary["reference_kind"])))
        ax.set_title(f"{title} (reference: {kinds})".strip(), fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        if plotted:
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no finite non-zero errors", transform=ax.transAxes, ha="center")
        path = out_dir / f"error_vs_{x_name}.png"
        fig.savefig(path, dpi=110)
        written.append(path)
    return written
