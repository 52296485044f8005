"""One row of scalar results per run, for summary.csv.

Each entry is computed on its own and becomes NaN when the run lacks what it needs (no hammer,
no supports, no crack, no scene): a study mixes scenes, and one odd run must not stop the table.
Only missing or unusable data is tolerated (KeyError, ValueError, IndexError); anything else is a
bug and propagates.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import xarray as xr

from . import banthia, crack, forces
from ._common import last_finite

SUMMARY_UNITS: dict[str, str] = {
    "peak_impact_force": "N",
    "peak_impact_force_time": "s",
    "peak_reaction_force": "N",
    "peak_reaction_force_time": "s",
    "crack_initiation_time": "s",
    "mean_crack_speed_50_90mm": "m s-1",
    "initial_crack_speed_10mm": "m s-1",
    "n_failed_final": "1",
    "fracture_energy_dissipated": "J",
    "G_F_dissipated": "J m-2",
    "G_F_bending": "J m-2",
    "G_F_reaction": "J m-2",
    "energy_error_final": "1",
    "energy_error_max": "1",
    "wall_time": "s",
    "n_steps": "1",
    "n_points": "1",
    "n_nodes": "1",
}
"""Keys of summary_row and their units; times of peaks and of initiation are since first contact."""

_TOLERATED = (KeyError, ValueError, IndexError)


def _attempt(fn: Callable[[], float]) -> float:
    try:
        value = fn()
    except _TOLERATED:
        return float("nan")
    return float(value) if value is not None else float("nan")


def _attr(ds: xr.Dataset, name: str) -> float:
    value = ds.attrs.get(name)
    try:
        return float(value) if value is not None else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def summary_row(ds: xr.Dataset) -> dict[str, float]:
    """Scalar results of one run, keyed as SUMMARY_UNITS (SI units, times since first contact)."""
    row: dict[str, float] = {}
    t_contact = _attempt(lambda: crack.first_contact_time(ds))
    for kind in ("impact", "reaction"):
        value, when = (float("nan"), float("nan"))
        try:
            value, when = forces.peak(ds, kind)
        except _TOLERATED:
            pass
        row[f"peak_{kind}_force"] = value
        row[f"peak_{kind}_force_time"] = when - t_contact
    row["crack_initiation_time"] = _attempt(lambda: crack.initiation_time(ds, relative=True))
    row["mean_crack_speed_50_90mm"] = _attempt(lambda: crack.mean_crack_speed(ds, 0.05, 0.09))
    row["initial_crack_speed_10mm"] = _attempt(lambda: crack.initial_crack_speed(ds, 0.010))
    row["n_failed_final"] = _attempt(lambda: last_finite(ds["n_failed"].values))
    row["fracture_energy_dissipated"] = _attempt(lambda: last_finite(ds["fracture_energy"].values))
    row["G_F_dissipated"] = _attempt(
        lambda: row["fracture_energy_dissipated"] / banthia.beam_parameters(ds)["ligament_area"])
    row["G_F_bending"] = _attempt(
        lambda: last_finite(banthia.banthia_energy(ds, "bending")["specific_energy"].values))
    row["G_F_reaction"] = _attempt(
        lambda: last_finite(banthia.banthia_energy(ds, "reaction")["specific_energy"].values))
    row["energy_error_final"] = _attempt(lambda: last_finite(ds["energy_error"].values))
    row["energy_error_max"] = _attempt(lambda: float(np.nanmax(ds["energy_error"].values)))
    for name in ("wall_time", "n_steps", "n_points", "n_nodes"):
        row[name] = _attr(ds, name)
    return {key: row[key] for key in SUMMARY_UNITS}
