"""Fracture energy of a drop-weight three-point-bend test by the scheme of Banthia et al.
(Exp. Mech. 29:63, 1989) and by the UCLM variant that uses the support reactions.

Banthia et al. subtract from the tup load P_t a generalised inertial load P_i, the point load at
mid-span that does the same virtual work as the distributed inertia forces of the beam when the
deflected shape is linear from each support to mid-span and the mid-span acceleration is a0:

    P_i = rho A a0 (l/3 + 8 ov^3 / (3 l^2)),     P_b = P_t - P_i,

with rho the density, A the cross-section, l the span and ov the overhang beyond each support.
The area under P_b against the load-point displacement, over the ligament area B (D - a0_notch),
is their dynamic fracture energy. The UCLM group (Zhang, Ruiz, Yu et al.; the seed paper, 4.3)
uses the measured reaction force in place of P_b. The question the seed paper asks is whether
either area equals the energy the material actually dissipates in fracture; `banthia_table`
puts the three numbers side by side.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import pandas as pd
import xarray as xr

from ._common import (MissingResultError, data_array, last_finite, local_polyfit_derivative, rigid_names,
                      scene, scene_get, times, values)

DEFAULT_SMOOTHING_TIME = 20e-6
"""s: window of the local quadratic fit for the mid-span acceleration. Long enough to average
over several sampling intervals and over the beam's highest flexural modes (the first flexural
period of the 300 mm HSC beam is ~0.3 ms, the through-depth wave transit ~25 us), short enough
not to flatten the ~0.1 ms rise of the impact pulse."""


def generalised_inertial_load(accel, density: float, area: float, span: float, overhang: float):
    """P_i = rho A a0 (l/3 + 8 ov^3 / (3 l^2)) in N, for a mid-span acceleration a0 (m/s^2,
    scalar, numpy array or DataArray: the result has the same type), density rho (kg/m^3), gross
    cross-section A (m^2), span l (m) and overhang ov (m) beyond each support."""
    for name, value in (("density", density), ("area", area), ("span", span)):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"generalised_inertial_load: {name} = {value!r}; expected a positive number")
    if not np.isfinite(overhang) or overhang < 0:
        raise ValueError(f"generalised_inertial_load: overhang = {overhang!r}; expected a number >= 0")
    factor = density * area * (span / 3.0 + 8.0 * overhang ** 3 / (3.0 * span ** 2))
    result = accel * factor
    if isinstance(result, xr.DataArray):
        result = result.rename("inertial_load")
        result.attrs = {"units": "N", "long_name": "generalised inertial load at mid-span (Banthia et al. 1989)"}
    return result


def beam_parameters(ds: xr.Dataset) -> dict[str, float]:
    """Geometry and material of the notched beam read from the stored scene (SI units):
    length, depth, width, notch_depth (m), span (m, between the support centres), overhang (m,
    (length - span) / 2), area (m^2, width * depth), ligament_area (m^2, width * (depth -
    notch_depth)), density (kg/m^3), fracture_energy_input (J/m^2, the material's G_c; NaN when
    it cannot fail), hammer_mass (kg) and impact_speed (m/s, |initial hammer velocity|), the last
    two NaN without a hammer.

    The beam is the body whose geometry has type notched_beam (the one named 'beam' when there
    are several); the supports are the rigid bodies whose names start with 'support'.
    """
    sc = scene(ds)
    bodies = scene_get(sc, "bodies")
    beams = {n: b for n, b in bodies.items()
             if isinstance(b, dict) and isinstance(b.get("geometry"), dict)
             and b["geometry"].get("type") == "notched_beam"}
    if not beams:
        raise MissingResultError("the stored scene has no body with geometry type 'notched_beam'")
    name = "beam" if "beam" in beams else sorted(beams)[0]
    out: dict[str, float] = {}
    for key in ("length", "depth", "width", "notch_depth"):
        out[key] = float(scene_get(sc, f"bodies.{name}.geometry.{key}"))
    material = scene_get(sc, f"bodies.{name}.material")
    out["density"] = float(scene_get(sc, f"materials.{material}.density"))
    fracture = sc["materials"][material].get("fracture")
    out["fracture_energy_input"] = float(fracture["energy"]) if isinstance(fracture, dict) and "energy" in fracture \
        else float("nan")

    rigid = sc.get("rigid") or {}
    support_x = []
    for rname in sorted(rigid):
        if rname.startswith("support"):
            shape = scene_get(sc, f"rigid.{rname}.shape")
            centre = shape.get("center", shape.get("point"))
            if centre is None:
                raise MissingResultError(f"scene key 'rigid.{rname}.shape.center' is needed but absent")
            support_x.append(float(centre[0]))
    if len(support_x) < 2:
        raise MissingResultError(
            f"the stored scene has {len(support_x)} rigid bodies named 'support*'; the span needs at least 2")
    out["span"] = max(support_x) - min(support_x)
    out["overhang"] = 0.5 * (out["length"] - out["span"])
    if out["span"] <= 0 or out["overhang"] < 0:
        raise ValueError(f"beam '{name}': span = {out['span']!r} m from the support centres and length = "
                         f"{out['length']!r} m; expected 0 < span <= length")
    out["area"] = out["width"] * out["depth"]
    out["ligament_area"] = out["width"] * (out["depth"] - out["notch_depth"])
    if out["ligament_area"] <= 0:
        raise ValueError(f"beam '{name}': notch_depth = {out['notch_depth']!r} m is not less than "
                         f"depth = {out['depth']!r} m; the ligament area would be {out['ligament_area']!r} m^2")

    hammer = rigid.get("hammer")
    out["hammer_mass"] = float(hammer["mass"]) if isinstance(hammer, dict) and hammer.get("mass") else float("nan")
    velocity = hammer.get("velocity") if isinstance(hammer, dict) else None
    out["impact_speed"] = float(np.linalg.norm(np.asarray(velocity, dtype=float))) if velocity is not None \
        else float("nan")
    return out


def midspan_acceleration(ds: xr.Dataset, smoothing_time: float = DEFAULT_SMOOTHING_TIME) -> xr.DataArray:
    """Mid-span acceleration a0(t) (m/s^2, positive down) of the beam's top face.

    Method: at each sample, a quadratic is fitted by least squares to midspan_deflection over the
    samples within +- smoothing_time / 2, and a0 is twice its leading coefficient (a
    Savitzky-Golay second derivative, valid for uneven sampling). Exact for a deflection that is
    quadratic in time within the window; the window is one-sided near the ends of the record.
    """
    t = times(ds)
    u = values(ds, "midspan_deflection")
    if t.size < 3:
        raise ValueError(f"midspan_acceleration: the record has {t.size} samples; a quadratic fit needs 3")
    dt = float(np.median(np.diff(t)))
    if not np.isfinite(smoothing_time) or smoothing_time < 2.0 * dt:
        raise ValueError(f"midspan_acceleration: smoothing_time = {smoothing_time!r} s; expected at least two "
                         f"sampling intervals ({2.0 * dt!r} s) so that each quadratic fit sees 3 samples")
    a = local_polyfit_derivative(t, u, smoothing_time, degree=2, derivative=2)
    da = data_array("midspan_acceleration", a, t, "m s-2",
                    "mid-span acceleration of the top face, positive down (local quadratic fit)")
    da.attrs["smoothing_time"] = smoothing_time
    return da


def bending_load(ds: xr.Dataset, smoothing_time: float = DEFAULT_SMOOTHING_TIME) -> xr.DataArray:
    """Generalised bending load P_b = P_t - P_i (N), with P_t the impact_force and P_i the
    generalised inertial load from the mid-span acceleration (see midspan_acceleration)."""
    p = beam_parameters(ds)
    t = times(ds)
    tup = values(ds, "impact_force")
    accel = midspan_acceleration(ds, smoothing_time).values
    inertial = generalised_inertial_load(accel, p["density"], p["area"], p["span"], p["overhang"])
    return data_array("bending_load", tup - inertial, t, "N",
                      "generalised bending load P_t - P_i (Banthia et al. 1989)")


def banthia_energy(ds: xr.Dataset, load: str = "bending", smoothing_time: float = DEFAULT_SMOOTHING_TIME,
                   rule: str = "trapezoid") -> xr.Dataset:
    """Cumulative area under a load against load_line_displacement, as time series:
    `load` (N), `displacement` (m), `energy` (J) and `specific_energy` (J/m^2: energy over the
    ligament area B (D - a0)).

    load: "bending" uses P_b (Banthia et al.), "reaction" the reaction_force (UCLM variant).
    rule: "trapezoid" sums 0.5 (P_k + P_{k-1}) (u_k - u_{k-1}); "interval_mean" sums
    P_k (u_k - u_{k-1}), the midpoint rule for forces stored as means over the interval ending at
    t_k (otmfrac's convention for contact forces). Both give P u exactly for a constant P.
    Intervals where the load or the displacement is NaN at either end contribute nothing, so the
    area starts at the first contact when the displacement is undefined before it.
    """
    if load == "bending":
        force = bending_load(ds, smoothing_time).values
    elif load == "reaction":
        force = values(ds, "reaction_force")
    else:
        raise ValueError(f"banthia_energy: load = {load!r}; expected 'bending' or 'reaction'")
    if rule not in ("trapezoid", "interval_mean"):
        raise ValueError(f"banthia_energy: rule = {rule!r}; expected 'trapezoid' or 'interval_mean'")
    t = times(ds)
    u = values(ds, "load_line_displacement")
    ligament = beam_parameters(ds)["ligament_area"]
    du = np.zeros_like(t)
    du[1:] = np.diff(u)
    if rule == "trapezoid":
        mean_force = np.zeros_like(t)
        mean_force[1:] = 0.5 * (force[1:] + force[:-1])
    else:
        mean_force = force.copy()
    increment = mean_force * du
    increment[0] = 0.0
    increment[~np.isfinite(increment)] = 0.0
    energy = np.cumsum(increment)
    out = xr.Dataset()
    label = "generalised bending load P_b" if load == "bending" else "reaction force"
    out["load"] = data_array("load", force, t, "N", label)
    out["displacement"] = data_array("load_line_displacement", u, t)
    out["energy"] = data_array("energy", energy, t, "J", f"area under the {label} against load-line displacement")
    out["specific_energy"] = data_array("specific_energy", energy / ligament, t, "J m-2",
                                        f"area under the {label} over the ligament area")
    out.attrs.update(load=load, rule=rule, ligament_area=ligament)
    return out


TABLE_UNITS = {
    "impact_speed": "m s-1",
    "G_F_bending": "J m-2",
    "G_F_reaction": "J m-2",
    "G_F_dissipated": "J m-2",
    "G_c": "J m-2",
    "ratio_bending": "1",
    "ratio_reaction": "1",
}


def banthia_table(datasets: Sequence[xr.Dataset], labels: Sequence[str] | None = None,
                  smoothing_time: float = DEFAULT_SMOOTHING_TIME) -> pd.DataFrame:
    """One row per run (index: label) with impact_speed (m/s), G_F_bending (Banthia's G_F from
    P_b, J/m^2), G_F_reaction (UCLM variant from the reaction force, J/m^2), G_F_dissipated (the
    simulation's fracture_energy at the end over the ligament area, J/m^2), G_c (the input
    fracture energy, J/m^2) and ratio_bending, ratio_reaction (each G_F over G_F_dissipated).
    The G_F values are the cumulative areas at the end of the record. Units are in
    `table.attrs['units']`. A quantity that cannot be formed for a run is NaN.
    """
    datasets = list(datasets)
    if labels is None:
        labels = [str(ds.attrs.get("title", f"run {i}")) for i, ds in enumerate(datasets)]
    labels = list(labels)
    if len(labels) != len(datasets):
        raise ValueError(f"banthia_table: {len(labels)} labels for {len(datasets)} datasets; expected one each")
    rows: list[dict[str, Any]] = []
    for ds in datasets:
        row = dict.fromkeys(TABLE_UNITS, float("nan"))
        try:
            params = beam_parameters(ds)
        except (KeyError, ValueError):
            # not a notched beam on supports: nothing per ligament area to report
            params = {"fracture_energy_input": float("nan"), "impact_speed": float("nan"),
                      "ligament_area": float("nan")}
        row["G_c"] = params["fracture_energy_input"]
        row["impact_speed"] = params["impact_speed"]
        if not np.isfinite(row["impact_speed"]) and "hammer" in rigid_names(ds) and "rigid_velocity" in ds:
            row["impact_speed"] = float(np.linalg.norm(ds["rigid_velocity"].sel(rigid="hammer").isel(time=0).values))
        for variant in ("bending", "reaction"):
            try:
                series = banthia_energy(ds, variant, smoothing_time)["specific_energy"].values
                row[f"G_F_{variant}"] = last_finite(series)
            except (KeyError, ValueError):
                pass
        if "fracture_energy" in ds.variables:
            row["G_F_dissipated"] = last_finite(values(ds, "fracture_energy")) / params["ligament_area"]
        for variant in ("bending", "reaction"):
            if np.isfinite(row["G_F_dissipated"]) and row["G_F_dissipated"] > 0:
                row[f"ratio_{variant}"] = row[f"G_F_{variant}"] / row["G_F_dissipated"]
        rows.append(row)
    table = pd.DataFrame(rows, index=pd.Index(labels, name="label"), columns=list(TABLE_UNITS))
    table.attrs["units"] = dict(TABLE_UNITS)
    return table
