"""Synthetic otmfrac result datasets with known answers, for the analysis tests.

`make_result` builds a Dataset shaped like a result file (SPEC "Result files"; names and units
from otmfrac.variables) whose series are closed-form, so each analysis has an exact expected
value. The constants below are those answers.
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from otmfrac.variables import TIME_SERIES

DT = 2.0e-6            # s, sampling interval
END = 0.8e-3           # s
T_CONTACT = 20e-6      # s, the hammer first pushes on the beam at this sample
IMPACT_PEAK = 60e3     # N, half-sine impact pulse ...
IMPACT_DURATION = 0.3e-3   # s ... from IMPACT_START, so its first non-zero sample is at T_CONTACT ...
IMPACT_START = T_CONTACT - DT
IMPACT_PEAK_TIME = IMPACT_START + IMPACT_DURATION / 2   # s ... peaking here (a sample time)
REACTION_PEAK = 40e3   # N, half-sine reaction pulse ...
REACTION_DELAY = 0.05e-3   # s ... starting this long after contact ...
REACTION_DURATION = 0.4e-3  # s ... and peaking at
REACTION_PEAK_TIME = T_CONTACT + REACTION_DELAY + REACTION_DURATION / 2
T_INIT_AFTER_CONTACT = 70e-6  # s, first failed point
Z_FIRST = 0.052        # m, height at which the crack front first appears
Z_KINK = 0.070         # m, the front runs at SPEED_FAST up to here ...
SPEED_FAST = 400.0     # m/s
SPEED_SLOW = 100.0     # m/s ... then at SPEED_SLOW ...
Z_TOP = 0.100          # m ... until the beam is broken through
MIDSPAN_ACCEL = 2.0e3  # m/s^2, constant mid-span acceleration after contact
HAMMER_MASS = 120.6    # kg
GRAVITY = 9.81         # m/s^2
LENGTH, DEPTH, WIDTH, NOTCH_DEPTH, SPAN = 0.42, 0.10, 0.10, 0.05, 0.30
DENSITY = 2368.0       # kg/m^3
G_C = 141.0            # J/m^2
LIGAMENT_AREA = WIDTH * (DEPTH - NOTCH_DEPTH)


def sample_times() -> np.ndarray:
    return np.round(np.arange(0.0, END + 0.5 * DT, DT) / DT) * DT


def half_sine(t: np.ndarray, start: float, duration: float, peak: float) -> np.ndarray:
    phase = (t - start) / duration
    return np.where((phase > 0) & (phase < 1), peak * np.sin(np.pi * np.clip(phase, 0, 1)), 0.0)


def crack_height(t: np.ndarray) -> np.ndarray:
    """The piecewise-linear front: NaN before initiation, SPEED_FAST to Z_KINK, SPEED_SLOW to Z_TOP."""
    t_init = T_CONTACT + T_INIT_AFTER_CONTACT
    t_kink = t_init + (Z_KINK - Z_FIRST) / SPEED_FAST
    s = t - t_init
    z = np.where(t < t_kink, Z_FIRST + SPEED_FAST * s, Z_KINK + SPEED_SLOW * (t - t_kink))
    z = np.minimum(z, Z_TOP)
    return np.where(s >= -1e-12, z, np.nan)


def scene_dict(impact_speed: float, with_hammer: bool, with_supports: bool, gravity: bool) -> dict:
    rigid: dict = {}
    if with_hammer:
        rigid["hammer"] = {"shape": {"type": "cylinder", "center": [0, 0, DEPTH + 0.025], "axis": [0, 1, 0],
                                     "radius": 0.025, "length": 0.12},
                           "mass": HAMMER_MASS, "velocity": [0.0, 0.0, -impact_speed]}
    if with_supports:
        for name, x in (("support_left", -SPAN / 2), ("support_right", SPAN / 2)):
            rigid[name] = {"shape": {"type": "cylinder", "center": [x, 0, -0.01], "axis": [0, 1, 0],
                                     "radius": 0.01, "length": 0.12}}
    return {
        "name": "synthetic", "end_time": END, "gravity": gravity,
        "materials": {"hsc": {"density": DENSITY, "youngs_modulus": 31e9, "poisson_ratio": 0.2,
                              "fracture": {"model": "eigenerosion", "energy": G_C, "epsilon": None}}},
        "bodies": {"beam": {"material": "hsc",
                            "geometry": {"type": "notched_beam", "length": LENGTH, "depth": DEPTH, "width": WIDTH,
                                         "notch_depth": NOTCH_DEPTH, "notch_width": 0.002}}},
        "rigid": rigid,
    }


def _var(name: str, data, dims=None) -> xr.Variable:
    reg = TIME_SERIES[name]
    return xr.Variable(dims or reg.dims, np.asarray(data, dtype=np.float64),
                       {"units": reg.units, "long_name": reg.long_name})


def make_result(impact_speed: float = 2.64, with_hammer: bool = True, with_supports: bool = True,
                with_crack: bool = True, gravity: bool = True, energy_perturbation: float = 0.0,
                perturbation_start: float = 0.4e-3) -> xr.Dataset:
    """A result-like Dataset with closed-form series.

    The hammer's velocity is the exact time integral of (impact_force - m g) / m with the
    interval-mean convention, so its momentum balance closes to round-off. The energy terms
    balance exactly (the beam's kinetic energy is defined as what the balance leaves), except
    that `energy_perturbation` (J) is added to the strain energy from `perturbation_start` on.
    The impact pulse scales with impact_speed / 2.64 so sweeps have distinct runs.
    """
    t = sample_times()
    n = t.size
    dt = np.zeros(n)
    dt[1:] = np.diff(t)
    g = GRAVITY if gravity else 0.0
    scale = impact_speed / 2.64
    impact = half_sine(t, IMPACT_START, IMPACT_DURATION, IMPACT_PEAK * scale)
    reaction = half_sine(t, T_CONTACT + REACTION_DELAY, REACTION_DURATION, REACTION_PEAK * scale)
    vz = -impact_speed + np.cumsum((impact - HAMMER_MASS * g) * dt) / HAMMER_MASS
    z_hammer = DEPTH + 0.025 + np.cumsum(np.concatenate([[0.0], 0.5 * (vz[1:] + vz[:-1])]) * dt)
    after = np.clip(t - T_CONTACT, 0.0, None)
    k_contact = int(np.argmin(np.abs(t - T_CONTACT)))
    load_line = np.where(t >= T_CONTACT, z_hammer[k_contact] - z_hammer, 0.0)
    midspan = 0.5 * MIDSPAN_ACCEL * after ** 2

    front = crack_height(t) if with_crack else np.full(n, np.nan)
    n_failed = np.where(np.isfinite(front), np.round((np.nan_to_num(front, nan=Z_FIRST) - Z_FIRST) / 0.002) + 1, 0)
    dissipated = np.where(np.isfinite(front), G_C * WIDTH * (np.nan_to_num(front, nan=Z_FIRST) - NOTCH_DEPTH), 0.0)

    rigid_ke = 0.5 * HAMMER_MASS * vz ** 2 if with_hammer else np.zeros(n)
    # gravity does work on the hammer as it falls (the beam's own weight is held by the supports)
    external = HAMMER_MASS * g * (z_hammer[0] - z_hammer) if with_hammer else np.zeros(n)
    strain = 5.0 * np.sin(np.pi * t / END) ** 2
    contact = 0.2 * impact / max(IMPACT_PEAK, 1.0)
    # the re-lumping's numerical loss, growing with time as in a real run (0.5 J by the end)
    remap = 0.5 * (t / END) ** 2
    e0 = rigid_ke[0] + 1.0    # 1 J of beam kinetic energy at t0 keeps K > 0 throughout
    kinetic = e0 + external - rigid_ke - strain - contact - dissipated - remap
    strain = strain + np.where(t >= perturbation_start, energy_perturbation, 0.0)
    total = kinetic + rigid_ke + strain + contact + dissipated + remap - external
    terms = np.vstack([kinetic, rigid_ke, strain, contact, dissipated, remap, external])
    energy_error = np.abs(total - total[0]) / np.max(np.abs(terms))

    rigid_names = (["hammer"] if with_hammer else []) + (["support_left", "support_right"] if with_supports else [])
    n_r = len(rigid_names)
    contact_force = np.zeros((n, n_r, 3))
    rigid_velocity = np.zeros((n, n_r, 3))
    rigid_position = np.zeros((n, n_r, 3))
    for i, name in enumerate(rigid_names):
        if name == "hammer":
            contact_force[:, i, 2] = impact
            rigid_velocity[:, i, 2] = vz
            rigid_position[:, i, 2] = z_hammer
        else:
            contact_force[:, i, 2] = -0.5 * reaction
            rigid_position[:, i, 0] = -SPAN / 2 if name == "support_left" else SPAN / 2
            rigid_position[:, i, 2] = -0.01

    gauge_heights = np.array([0.06, 0.07, 0.08, 0.09])
    gauge_strain = np.zeros((n, gauge_heights.size))
    for j, zg in enumerate(gauge_heights):
        t_pass = T_CONTACT + T_INIT_AFTER_CONTACT + (zg - Z_FIRST) / SPEED_FAST
        gauge_strain[:, j] = 150e-6 * np.exp(-0.5 * ((t - t_pass - 10e-6) / 15e-6) ** 2)

    data = {
        "contact_force": _var("contact_force", contact_force),
        "rigid_position": _var("rigid_position", rigid_position),
        "rigid_velocity": _var("rigid_velocity", rigid_velocity),
        "kinetic_energy": _var("kinetic_energy", kinetic),
        "rigid_kinetic_energy": _var("rigid_kinetic_energy", rigid_ke),
        "strain_energy": _var("strain_energy", strain),
        "contact_energy": _var("contact_energy", contact),
        "fracture_energy": _var("fracture_energy", dissipated),
        "remap_energy": _var("remap_energy", remap),
        "external_work": _var("external_work", external),
        "energy_error": _var("energy_error", energy_error),
        "n_failed": _var("n_failed", n_failed),
        "midspan_deflection": _var("midspan_deflection", midspan),
        "crack_tip_height": _var("crack_tip_height", front),
        "gauge_strain": _var("gauge_strain", gauge_strain),
    }
    if with_hammer:
        data["impact_force"] = _var("impact_force", impact)
        data["load_line_displacement"] = _var("load_line_displacement", load_line)
    if with_supports:
        data["reaction_force"] = _var("reaction_force", reaction)
    coords = {"time": ("time", t, {"units": "s", "long_name": "simulated time"}),
              "rigid": ("rigid", np.array(rigid_names, dtype=object)),
              "gauge": ("gauge", np.array([f"g{j + 1}" for j in range(gauge_heights.size)], dtype=object)),
              "xyz": ("xyz", np.array(["x", "y", "z"], dtype=object))}
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update({
        "Conventions": "CF-1.10", "title": f"synthetic v={impact_speed}",
        "scene": json.dumps(scene_dict(impact_speed, with_hammer, with_supports, gravity)),
        "n_nodes": 1234, "n_points": 5678, "n_steps": 4000, "wall_time": 12.5, "threads": 2,
    })
    return ds


def constant_load_dataset(load: float, speed: float, n: int = 101, dt: float = 1e-6) -> xr.Dataset:
    """Constant impact and reaction force `load` (N), displacement growing linearly at `speed`
    (m/s) and zero mid-span acceleration: Banthia's energy is exactly load * displacement."""
    t = np.arange(n) * dt
    u = speed * t
    ds = xr.Dataset({
        "impact_force": _var("impact_force", np.full(n, load)),
        "reaction_force": _var("reaction_force", np.full(n, load)),
        "load_line_displacement": _var("load_line_displacement", u),
        "midspan_deflection": _var("midspan_deflection", u),
    }, coords={"time": ("time", t, {"units": "s"})})
    ds.attrs["scene"] = json.dumps(scene_dict(speed, True, True, True))
    return ds
