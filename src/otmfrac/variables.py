"""The one registry of result variables: names, dimensions, units and long names.

The netCDF writer, the analysis functions, the figures and the tests all read from here,
so a variable is renamed or re-documented in exactly one place (../shared/SPEC.md fixes the
names of the time series; the ones marked `extension` are ours).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variable:
    dims: tuple[str, ...]
    units: str
    long_name: str
    extension: bool = False


TIME_SERIES: dict[str, Variable] = {
    "contact_force": Variable(("time", "rigid", "xyz"), "N",
        "force the deformable bodies exert on each rigid body (mean over the sampling interval ending at time)"),
    "body_contact_force": Variable(("time", "body_pair", "xyz"), "N",
        "force the first body of each pair (body_pair 'first/second') exerts on the second, by the penalty "
        "contact between deformable bodies (mean over the sampling interval ending at time); scenes with "
        "two or more deformable bodies", True),
    "rigid_position": Variable(("time", "rigid", "xyz"), "m", "position of each rigid body's reference point"),
    "rigid_velocity": Variable(("time", "rigid", "xyz"), "m s-1", "velocity of each rigid body"),
    "kinetic_energy": Variable(("time",), "J", "kinetic energy of the deformable bodies"),
    "rigid_kinetic_energy": Variable(("time",), "J", "kinetic energy of the rigid bodies"),
    "strain_energy": Variable(("time",), "J", "stored elastic energy of the intact material"),
    "contact_energy": Variable(("time",), "J", "energy stored in the contact penalty springs", True),
    "fracture_energy": Variable(("time",), "J", "energy dissipated by failed material points"),
    "external_work": Variable(("time",), "J", "work of gravity and of prescribed motions"),
    "energy_error": Variable(("time",), "1", "energy-balance residual over the largest energy in play"),
    "n_failed": Variable(("time",), "1", "number of failed material points"),
    "n_fragments": Variable(("time",), "1",
        "pieces the deformable bodies are in: connected components of the intact material points, two "
        "points connected when a node has a nonzero shape function at both; scenes with fracture", True),
    "impact_force": Variable(("time",), "N", "force of the hammer on the beam, positive pushing down"),
    "reaction_force": Variable(("time",), "N", "sum of the support reactions on the beam, positive pushing up"),
    "load_line_displacement": Variable(("time",), "m", "downward hammer displacement since first contact"),
    "midspan_deflection": Variable(("time",), "m",
        "downward displacement of the beam's top face at mid-span (Banthia's accelerometer point)", True),
    "crack_tip_height": Variable(("time",), "m",
        "z of the highest failed point near the notch plane; NaN before the first"),
    "gauge_strain": Variable(("time", "gauge"), "1", "normal strain along the gauge direction at each gauge"),
    "time_step": Variable(("time",), "s", "time step in use at the sample", True),
}

SNAPSHOT_FIELDS: dict[str, Variable] = {
    "position": Variable(("snapshot_time", "point", "xyz"), "m", "material-point position", True),
    "displacement": Variable(("snapshot_time", "point", "xyz"), "m", "material-point displacement"),
    "velocity": Variable(("snapshot_time", "point", "xyz"), "m s-1", "material-point velocity"),
    "failed": Variable(("snapshot_time", "point"), "1", "1 where the material point has failed"),
    "strain_energy_density": Variable(("snapshot_time", "point"), "J m-3",
        "stored elastic energy per unit reference volume", True),
    "stress": Variable(("snapshot_time", "point", "xyz", "xyz2"), "Pa", "Cauchy stress", True),
}

STATIC: dict[str, Variable] = {
    "point_x0": Variable(("point", "xyz"), "m", "reference position of each material point", True),
}

COORDINATES: dict[str, Variable] = {
    "time": Variable(("time",), "s", "simulated time"),
    "snapshot_time": Variable(("snapshot_time",), "s", "simulated time of the field snapshot"),
}


def attrs(name: str) -> dict[str, str]:
    """units and long_name of a registered variable, for xarray attrs."""
    for table in (TIME_SERIES, SNAPSHOT_FIELDS, STATIC, COORDINATES):
        if name in table:
            v = table[name]
            return {"units": v.units, "long_name": v.long_name}
    raise KeyError(f"{name!r} is not a registered otmfrac variable")
