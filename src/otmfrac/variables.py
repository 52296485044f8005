"""The one registry of result variables: names, dimensions, units and long names.

The netCDF writer, the analysis functions, the figures and the tests all read from here,
so a variable is renamed or re-documented in exactly one place (../shared/SPEC.md fixes the
names of the time series; the ones marked `extension` are ours).
"""
from __future__ import annotations

from dataclasses import dataclass


#: How a variable of the half model (scene key `symmetry`) becomes the full model's (io.mirror_to_full):
SAME = "same"          # intensive, a ratio, a position or a per-point field: the half's value
SUM = "sum"            # extensive scalar (energy, force along z, count): twice the half's
SUM_VECTOR = "sum_vector"  # extensive vector over `xyz`: in-plane components doubled, the normal one cancels (0)
MIRROR_RULES = (SAME, SUM, SUM_VECTOR)


@dataclass(frozen=True)
class Variable:
    dims: tuple[str, ...]
    units: str
    long_name: str
    extension: bool = False
    #: one of MIRROR_RULES; every registered variable states it, so nothing is doubled (or not) by accident
    mirror: str = ""


#: The energy balance K + K_rigid + U + U_contact + D + D_contact - W_ext = const: each term's time
#: series and the sign with which it enters the total, in the order of reports. The kernel's
#: Energies::total (core/include/otm/solver.hpp) is the C++ form of the same sum; the runner's
#: energy_error and otmfrac.analysis.energy both read this one.
ENERGY_TERMS: dict[str, float] = {
    "kinetic_energy": 1.0,
    "rigid_kinetic_energy": 1.0,
    "strain_energy": 1.0,
    "contact_energy": 1.0,
    "fracture_energy": 1.0,
    "contact_dissipation": 1.0,
    "remap_energy": 1.0,
    "external_work": -1.0,
}
#: Terms that a result may leave out because they are zero by construction: contact_energy without
#: penalty contact (and in files older than it), contact_dissipation without contact damping,
#: remap_energy in files older than it.
OPTIONAL_ENERGY_TERMS = frozenset({"contact_energy", "contact_dissipation", "remap_energy"})

TIME_SERIES: dict[str, Variable] = {
    "contact_force": Variable(("time", "rigid", "xyz"), "N",
        "force the deformable bodies exert on each rigid body (mean over the sampling interval ending at time)",
        mirror=SUM_VECTOR),
    "body_contact_force": Variable(("time", "body_pair", "xyz"), "N",
        "force the first body of each pair (body_pair 'first/second') exerts on the second, by the penalty "
        "contact between deformable bodies (mean over the sampling interval ending at time); scenes with "
        "two or more deformable bodies", True, mirror=SUM_VECTOR),
    "rigid_position": Variable(("time", "rigid", "xyz"), "m", "position of each rigid body's reference point",
                               mirror=SAME),
    "rigid_velocity": Variable(("time", "rigid", "xyz"), "m s-1", "velocity of each rigid body", mirror=SAME),
    "kinetic_energy": Variable(("time",), "J", "kinetic energy of the deformable bodies", mirror=SUM),
    "rigid_kinetic_energy": Variable(("time",), "J", "kinetic energy of the rigid bodies", mirror=SUM),
    "strain_energy": Variable(("time",), "J", "stored elastic energy of the intact material", mirror=SUM),
    "contact_energy": Variable(("time",), "J", "energy stored in the contact penalty springs", True, mirror=SUM),
    "fracture_energy": Variable(("time",), "J", "energy dissipated by failed material points", mirror=SUM),
    "contact_dissipation": Variable(("time",), "J",
        "work done against the contact dashpots since the start; scenes with contact.damping_ratio > 0", True,
        mirror=SUM),
    "remap_energy": Variable(("time",), "J",
        "kinetic energy removed (negative: added) since the start by moving the points' momentum with their "
        "mass when the shape functions change (re-lumping); a numerical loss of the scheme", True, mirror=SUM),
    "external_work": Variable(("time",), "J", "work of gravity and of prescribed motions", mirror=SUM),
    "energy_error": Variable(("time",), "1", "energy-balance residual over the largest energy in play", mirror=SAME),
    "n_failed": Variable(("time",), "1", "number of failed material points", mirror=SUM),
    # Points a crack cut off from every node leave the nodal sums and fly on as free particles
    # (docs/fracture.md "Debris"): how many, and how much of the body's mass, says whether that matters.
    "n_debris": Variable(("time",), "1",
        "failed material points a crack cut off from every node, moving as free particles under gravity; "
        "scenes with fracture", True, mirror=SUM),
    "debris_mass": Variable(("time",), "kg", "mass of the debris points; scenes with fracture", True, mirror=SUM),
    # Not stored for half models (symmetry): a piece that crosses the plane is one piece of the full
    # beam and a piece beside it two, which the half's count cannot tell apart.
    "n_fragments": Variable(("time",), "1",
        "pieces the deformable bodies are in: connected components of the intact material points, two "
        "points connected when a node has a nonzero shape function at both; scenes with fracture, "
        "not in half models", True, mirror=SAME),
    "impact_force": Variable(("time",), "N", "force of the hammer on the beam, positive pushing down", mirror=SUM),
    "reaction_force": Variable(("time",), "N", "sum of the support reactions on the beam, positive pushing up",
                               mirror=SUM),
    "load_line_displacement": Variable(("time",), "m", "downward hammer displacement since first contact", mirror=SAME),
    "midspan_deflection": Variable(("time",), "m",
        "downward displacement of the beam's top face at mid-span (Banthia's accelerometer point)", True, mirror=SAME),
    "crack_tip_height": Variable(("time",), "m",
        "z of the highest failed point near the notch plane; NaN before the first", mirror=SAME),
    "gauge_strain": Variable(("time", "gauge"), "1", "normal strain along the gauge direction at each gauge",
                             mirror=SAME),
    "time_step": Variable(("time",), "s", "time step in use at the sample", True, mirror=SAME),
}

SNAPSHOT_FIELDS: dict[str, Variable] = {
    "position": Variable(("snapshot_time", "point", "xyz"), "m", "material-point position", True, mirror=SAME),
    "displacement": Variable(("snapshot_time", "point", "xyz"), "m", "material-point displacement", mirror=SAME),
    "velocity": Variable(("snapshot_time", "point", "xyz"), "m s-1", "material-point velocity", mirror=SAME),
    "failed": Variable(("snapshot_time", "point"), "1", "1 where the material point has failed", mirror=SAME),
    "strain_energy_density": Variable(("snapshot_time", "point"), "J m-3",
        "stored elastic energy per unit reference volume", True, mirror=SAME),
    "stress": Variable(("snapshot_time", "point", "xyz", "xyz2"), "Pa", "Cauchy stress", True, mirror=SAME),
}

STATIC: dict[str, Variable] = {
    "point_x0": Variable(("point", "xyz"), "m", "reference position of each material point", True, mirror=SAME),
}

COORDINATES: dict[str, Variable] = {
    "time": Variable(("time",), "s", "simulated time", mirror=SAME),
    "snapshot_time": Variable(("snapshot_time",), "s", "simulated time of the field snapshot", mirror=SAME),
}


def lookup(name: str) -> Variable:
    """The registered variable of that name (KeyError if none)."""
    for table in (TIME_SERIES, SNAPSHOT_FIELDS, STATIC, COORDINATES):
        if name in table:
            return table[name]
    raise KeyError(f"{name!r} is not a registered otmfrac variable")


def attrs(name: str) -> dict[str, str]:
    """units and long_name of a registered variable, for xarray attrs."""
    v = lookup(name)
    return {"units": v.units, "long_name": v.long_name}
