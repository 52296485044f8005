"""The seed paper's figures, for one run or overlaid for a sweep.

Figures are drawn on matplotlib Figure objects rendered by the Agg canvas, without pyplot, so
importing this module changes no global backend and works on headless machines. Time is in ms
since the first contact of the hammer (absolute simulated time when a run has no hammer), forces
in kN, lengths in mm, energies in J. A series a run lacks is left out of the plot, never an error:
a sweep mixes scenes, and a figure with what there is beats no figure.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure

from . import banthia, crack
from .energy import TERMS, energy_balance

_TOLERATED = (KeyError, ValueError, IndexError)
_RUN_STYLES = ["-", "--", "-.", ":"]
_TERM_LABELS = {
    "kinetic_energy": "kinetic (beam)",
    "rigid_kinetic_energy": "kinetic (rigid bodies)",
    "strain_energy": "strain",
    "contact_energy": "contact springs",
    "fracture_energy": "dissipated in fracture",
    "contact_dissipation": "dissipated by contact dashpots",
    "remap_energy": "removed by the momentum transfer",
    "external_work": "external work",
}


def _colour(i: int) -> str:
    return f"C{i % 10}"


def _time_ms(ds: xr.Dataset) -> tuple[np.ndarray, bool]:
    """Time in ms since first contact, and whether it is relative (False: no contact known)."""
    t = np.asarray(ds["time"].values, dtype=np.float64)
    try:
        t0 = crack.first_contact_time(ds)
    except _TOLERATED:
        t0 = float("nan")
    if math.isfinite(t0):
        return (t - t0) * 1e3, True
    return t * 1e3, False


def _time_label(relative: Sequence[bool]) -> str:
    if all(relative):
        return "time since first contact (ms)"
    return "time (ms; since first contact where the run has a hammer)"


def _labels(ds_list: Sequence[xr.Dataset], labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [str(ds.attrs.get("title", f"run {i}")) for i, ds in enumerate(ds_list)]
    labels = list(labels)
    if len(labels) != len(ds_list):
        raise ValueError(f"{len(labels)} labels for {len(ds_list)} datasets; expected one label per dataset")
    return labels


def _save(fig: Figure, path: str | Path) -> list[Path]:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return [path]


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in these results", transform=ax.transAxes, ha="center", va="center",
            color="0.4")


def _finish(ax, xlabel: str | None, ylabel: str) -> None:
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")


def plot_forces(ds_list: Sequence[xr.Dataset], labels: Sequence[str] | None, path: str | Path) -> list[Path]:
    """Like the seed paper's Fig. 4: impact and reaction forces (kN) on top, load-line
    displacement (mm) below, against time since first contact (ms)."""
    ds_list = list(ds_list)
    labels = _labels(ds_list, labels)
    fig = Figure(figsize=(7.0, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    relative = []
    drawn_force = drawn_disp = False
    for i, (ds, label) in enumerate(zip(ds_list, labels)):
        t, rel = _time_ms(ds)
        relative.append(rel)
        if "impact_force" in ds:
            top.plot(t, ds["impact_force"].values / 1e3, color=_colour(i), ls="-", label=f"{label}: impact")
            drawn_force = True
        if "reaction_force" in ds:
            top.plot(t, ds["reaction_force"].values / 1e3, color=_colour(i), ls="--", label=f"{label}: reaction")
            drawn_force = True
        if "load_line_displacement" in ds:
            bottom.plot(t, ds["load_line_displacement"].values * 1e3, color=_colour(i), label=label)
            drawn_disp = True
    if not drawn_force:
        _no_data(top, "impact or reaction force")
    if not drawn_disp:
        _no_data(bottom, "load-line displacement")
    top.set_title("Impact force (solid) and reaction force (dashed)")
    _finish(top, None, "force (kN)")
    _finish(bottom, _time_label(relative), "load-line displacement (mm)")
    return _save(fig, path)


def plot_crack(ds_list: Sequence[xr.Dataset], labels: Sequence[str] | None, path: str | Path) -> list[Path]:
    """Like the seed paper's Fig. 5: crack front height above the bottom face (mm) on top, the
    strain at each gauge (microstrain) below, against time since first contact (ms)."""
    ds_list = list(ds_list)
    labels = _labels(ds_list, labels)
    fig = Figure(figsize=(7.0, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    relative = []
    drawn_front = drawn_gauge = False
    for i, (ds, label) in enumerate(zip(ds_list, labels)):
        t, rel = _time_ms(ds)
        relative.append(rel)
        try:
            front = crack.crack_front(ds).values
        except _TOLERATED:
            front = None
        if front is not None and np.any(np.isfinite(front)):
            top.plot(t, front * 1e3, color=_colour(i), label=label)
            drawn_front = True
        if "gauge_strain" in ds and ds.sizes.get("gauge", 0) > 0:
            style = _RUN_STYLES[i % len(_RUN_STYLES)]
            for j, gauge in enumerate(ds["gauge"].values):
                run_part = f"{label}: " if len(ds_list) > 1 else ""
                bottom.plot(t, ds["gauge_strain"].sel(gauge=gauge).values * 1e6, color=_colour(j), ls=style,
                            label=f"{run_part}{gauge}")
            drawn_gauge = True
    if ds_list:
        try:
            p = banthia.beam_parameters(ds_list[0])
            top.axhline(p["notch_depth"] * 1e3, color="0.5", lw=0.8, ls=":", label="notch tip")
            top.axhline(p["depth"] * 1e3, color="0.5", lw=0.8, ls="--", label="top face")
        except _TOLERATED:
            pass
    if not drawn_front:
        _no_data(top, "crack")
    if not drawn_gauge:
        _no_data(bottom, "gauge strain")
    top.set_title("Crack front and strain at the gauges")
    _finish(top, None, "crack front height (mm)")
    _finish(bottom, _time_label(relative), "gauge strain (microstrain)")
    return _save(fig, path)


def plot_banthia(ds_list: Sequence[xr.Dataset], labels: Sequence[str] | None, path: str | Path) -> list[Path]:
    """Like the seed paper's Fig. 7: energy by Banthia's scheme (area under the bending load,
    solid) and by the UCLM variant (under the reaction force, dashed) against time, beside the
    energy the simulation dissipated in fracture (dotted), all in J."""
    ds_list = list(ds_list)
    labels = _labels(ds_list, labels)
    fig = Figure(figsize=(7.0, 4.5), layout="constrained")
    ax = fig.subplots()
    relative = []
    drawn = False
    for i, (ds, label) in enumerate(zip(ds_list, labels)):
        t, rel = _time_ms(ds)
        relative.append(rel)
        for variant, style, name in (("bending", "-", "Banthia, bending load"),
                                     ("reaction", "--", "reaction force")):
            try:
                energy = banthia.banthia_energy(ds, variant)["energy"].values
            except _TOLERATED:
                continue
            ax.plot(t, energy, color=_colour(i), ls=style, label=f"{label}: {name}")
            drawn = True
        if "fracture_energy" in ds:
            ax.plot(t, ds["fracture_energy"].values, color=_colour(i), ls=":", lw=2.0,
                    label=f"{label}: dissipated in fracture")
            drawn = True
    if not drawn:
        _no_data(ax, "load, displacement or fracture energy")
    ax.set_title("Fracture energy by the scheme of Banthia et al. and as dissipated")
    _finish(ax, _time_label(relative), "energy (J)")
    return _save(fig, path)


def plot_energy(ds: xr.Dataset, path: str | Path) -> list[Path]:
    """The full energy balance: every term and the change of the total (J) on top, the
    residual over the largest energy in play below (log scale)."""
    eb = energy_balance(ds)
    t, rel = _time_ms(ds)
    fig = Figure(figsize=(7.0, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[2, 1])
    absent = set(filter(None, eb.attrs["missing_terms_taken_as_zero"].split(", ")))
    for i, name in enumerate(TERMS):
        if name in absent:  # not stored: zero by construction, nothing to draw
            continue
        sign = "-" if TERMS[name] < 0 else "+"
        top.plot(t, eb[name].values, color=_colour(i), label=f"{sign} {_TERM_LABELS[name]}")
    top.plot(t, eb["total_change"].values, color="k", lw=2.0, label="change of the total")
    top.set_title("Energy balance (signs as they enter the total)")
    _finish(top, None, "energy (J)")
    # a residual of exactly zero would vanish from a log axis; floor it at double precision
    bottom.semilogy(t, np.maximum(eb["residual"].values, 1e-16), color="k", label="recomputed")
    if "energy_error" in ds:
        bottom.semilogy(t, np.maximum(ds["energy_error"].values, 1e-16), color="C3", ls="--",
                        label="energy_error (kernel)")
    _finish(bottom, _time_label([rel]), "residual / largest energy (1)")
    return _save(fig, path)


def plot_banthia_question(table: pd.DataFrame, path: str | Path) -> list[Path]:
    """G_F (J/m^2) by each method against impact speed (m/s), from banthia_table, with the
    input fracture energy G_c as a horizontal line: do Banthia's scheme and its reaction-force
    variant recover the energy the material dissipates?"""
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.subplots()
    if table.empty:
        _no_data(ax, "runs")
    else:
        # One line per discretisation (line style) and method (colour and marker): lines joining runs
        # of different h would zigzag between them.
        groups = [(None, table)]
        if "h" in table and table["h"].nunique() > 1:
            groups = [(h, part) for h, part in table.groupby("h", sort=True)]
        styles = ["-", "--", ":", "-."]
        methods = (("G_F_bending", "o", "C0", "Banthia (bending load)"),
                   ("G_F_reaction", "s", "C1", "reaction force (UCLM)"),
                   ("G_F_dissipated", "^", "C2", "dissipated in the simulation"))
        for k, (h, part) in enumerate(groups):
            ordered = part.sort_values("impact_speed")
            speed = ordered["impact_speed"].to_numpy(dtype=float)
            for column, marker, colour, name in methods:
                if column not in ordered:
                    continue
                label = name if k == 0 else None
                ax.plot(speed, ordered[column].to_numpy(dtype=float), marker=marker, color=colour,
                        ls=styles[k % len(styles)], label=label)
        if groups[0][0] is not None:
            for k, (h, _) in enumerate(groups):
                ax.plot([], [], color="0.4", ls=styles[k % len(styles)], label=f"h = {1e3 * float(h):g} mm")
        if "G_c" in table:
            for value in np.unique(table["G_c"].dropna().to_numpy(dtype=float)):
                ax.axhline(value, color="k", ls="--", lw=1.0, label=f"input $G_c$ = {value:g} J/m$^2$")
    ax.set_title("Fracture energy by method against impact speed")
    _finish(ax, "impact speed (m/s)", "fracture energy $G_F$ (J/m$^2$)")
    return _save(fig, path)


def _attempt_plot(fn: Callable[[], list[Path]]) -> list[Path]:
    try:
        return fn()
    except _TOLERATED:
        return []


def plot_run(ds: xr.Dataset, out_dir: str | Path, label: str | None = None) -> list[Path]:
    """forces.png, crack.png, banthia.png and energy.png for one run in out_dir; returns the
    files written (energy.png is skipped when the run lacks an energy term)."""
    out = Path(out_dir)
    labels = [label] if label is not None else None
    written = []
    written += plot_forces([ds], labels, out / "forces.png")
    written += plot_crack([ds], labels, out / "crack.png")
    written += plot_banthia([ds], labels, out / "banthia.png")
    written += _attempt_plot(lambda: plot_energy(ds, out / "energy.png"))
    return written


def plot_sweep(ds_list: Sequence[xr.Dataset], labels: Sequence[str] | None, out_dir: str | Path) -> list[Path]:
    """Overlays of a sweep in out_dir: sweep_forces.png, sweep_crack.png, sweep_banthia.png and
    banthia_question.png (skipped when no run has a notched beam with supports); returns the
    files written."""
    ds_list = list(ds_list)
    labels = _labels(ds_list, labels)
    out = Path(out_dir)
    written = []
    written += plot_forces(ds_list, labels, out / "sweep_forces.png")
    written += plot_crack(ds_list, labels, out / "sweep_crack.png")
    written += plot_banthia(ds_list, labels, out / "sweep_banthia.png")
    written += _attempt_plot(lambda: plot_banthia_question(banthia.banthia_table(ds_list, labels),
                                                           out / "banthia_question.png"))
    return written
