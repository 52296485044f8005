"""From a validated Scene to a finished result Dataset: discretise, build the kernel, step, sample.

Only what the scene declares is built: no rigid bodies means no rigid contact search, one deformable
body means no body-to-body contact search, no `fracture` key means no erosion work, no gravity means
no body force, and only the snapshot fields asked for are stored.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import time as wallclock
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import xarray as xr

from . import variables
from .discretise import discretise, fixed_flags
from .discretise.ordering import order_discretisation
from .errors import InstabilityError, SceneError
from .scene import GRAVITY_ACCELERATION, OVERLAP_TOLERANCE, Scene, rigid_penetration

if TYPE_CHECKING:
    from .checkpoint import Checkpoint

#: Half-width of the band around the notch plane x = 0, in units of the mesh spacing h, in which a
#: failed point counts as the crack front (the paper's "highest eroded material point").
CRACK_BAND_OVER_H = 2.0
#: Energy residual past which the kernel stops the run as unstable (see docs/stability.md).
ENERGY_TOLERANCE = 0.2
#: Verlet skin of the support lists, as a fraction of the smallest nodal spacing (0.1 beats 0.3 by
#: 21 % per step: fewer candidates outweigh the extra rebuilds, docs/performance.md).
SKIN_FRACTION = 0.1
#: A gauge reading beyond this strain means its neighbourhood was cut by the crack: it reads NaN from then on.
BROKEN_GAUGE_STRAIN = 0.05
#: Steps between progress callbacks (also where Ctrl-C is noticed).
CALLBACK_EVERY = 20


@dataclass
class Model:
    """The kernel object and what the runner needs to read it back."""

    sim: object
    scene: Scene
    disc: object
    body_name: str  # the first body
    rigid_names: list[str]
    gauge_names: list[str]
    gauge_directions: np.ndarray
    midspan_tracer: int | None
    crack_band: tuple[float, float] | None
    info: dict = field(default_factory=dict)
    body_names: list[str] = field(default_factory=list)
    #: first node and first point of each body in the concatenated arrays, and the totals after the last
    node_offsets: list[int] = field(default_factory=list)
    point_offsets: list[int] = field(default_factory=list)
    #: (first, second) body names of each contact pair, in the kernel's order (body_pairs())
    pairs: list[tuple[str, str]] = field(default_factory=list)


def _core():
    from . import _core as core
    if not hasattr(core, "Simulation"):
        raise RuntimeError("otmfrac._core is an old build without Simulation: reinstall otmfrac")
    return core


def _kernel_material(core, scene: Scene, body):
    """The kernel material of one body: its scene material, epsilon resolved with the body's h."""
    mat = scene.materials[body.material]
    frac = mat.fracture
    kwargs = {}
    if frac is not None:
        kwargs = dict(fracture=True, fracture_energy=frac.energy, epsilon=frac.epsilon_for(body.mesh.h),
                      erosion_constant=frac.constant)
    return core.Material(mat.density, mat.youngs_modulus, mat.poisson_ratio, **kwargs)


def _concatenate(discs: list) -> tuple[object, list[int], list[int]]:
    """One Discretisation of all bodies (cells renumbered) and the node and point offsets of each."""
    from .discretise.base import Discretisation
    if len(discs) == 1:
        d = discs[0]
        return d, [0, d.n_nodes], [0, d.n_points]
    node_off = np.concatenate([[0], np.cumsum([d.n_nodes for d in discs])]).astype(int).tolist()
    point_off = np.concatenate([[0], np.cumsum([d.n_points for d in discs])]).astype(int).tolist()
    info = dict(discs[0].info)
    qualities = [d.info["quality_min"] for d in discs if "quality_min" in d.info]
    if qualities:
        info["quality_min"] = min(qualities)  # the worst element of any body
    joined = Discretisation(
        node_x=np.concatenate([d.node_x for d in discs]), node_h=np.concatenate([d.node_h for d in discs]),
        point_x=np.concatenate([d.point_x for d in discs]),
        point_volume=np.concatenate([d.point_volume for d in discs]),
        point_h=np.concatenate([d.point_h for d in discs]),
        cells=np.concatenate([d.cells + off for d, off in zip(discs, node_off)]),
        blockers=np.concatenate([d.blockers for d in discs]), info=info)
    return joined, node_off, point_off


def _contact_spacing(body, disc) -> float:
    """A body's nodal spacing for the contact (the deepest penetration looked for is half of it): the
    box lattice's coarsest spacing, the beam's mesh.h (the refined zone round the notch)."""
    return float(disc.info["h"]) if body.geometry.type == "box" else float(body.mesh.h)


def boundary_triangles(cells: np.ndarray, node_x: np.ndarray) -> np.ndarray:
    """The faces of a tetrahedral mesh that belong to one tetrahedron only, each ordered so that
    (x1 - x0) x (x2 - x0) points out of the body (away from the tetrahedron's fourth vertex)."""
    faces = np.concatenate([cells[:, [0, 1, 2]], cells[:, [0, 1, 3]], cells[:, [0, 2, 3]], cells[:, [1, 2, 3]]])
    opposite = np.concatenate([cells[:, 3], cells[:, 2], cells[:, 1], cells[:, 0]])
    _, first, count = np.unique(np.sort(faces, axis=1), axis=0, return_index=True, return_counts=True)
    keep = first[count == 1]
    tri, opp = faces[keep], opposite[keep]
    x0, x1, x2 = node_x[tri[:, 0]], node_x[tri[:, 1]], node_x[tri[:, 2]]
    inward = np.einsum("ij,ij->i", np.cross(x1 - x0, x2 - x0), node_x[opp] - x0) > 0
    tri[inward] = tri[inward][:, [0, 2, 1]]
    return np.ascontiguousarray(tri, dtype=np.int32)


def mirror_axis(scene: Scene) -> int | None:
    """The axis normal to the scene's symmetry plane (1 for `symmetry: [y]`), None for a full model."""
    return "xyz".index(scene.symmetry[0]) if scene.symmetry else None


def touching_bodies(scene: Scene) -> dict[str, list[str]]:
    """The bodies each rigid cylinder touches at rest (interpenetration within OVERLAP_TOLERANCE)."""
    return {name: [n for n, b in scene.bodies.items() if rigid_penetration(rigid.shape, b.geometry) > -OVERLAP_TOLERANCE]
            for name, rigid in scene.rigid.items() if rigid.shape.type == "cylinder"}


def contact_lines(scene: Scene, body_name: str, touching: dict[str, list[str]]) -> list:
    """The lines where rigid cylinders across the width (axis along y) rest on the bottom or top face
    of the notched beam `body_name` (touching: touching_bodies), as notched_beam.ContactLine objects;
    none for a box body or a scene without such cylinders.

    Contact acts at nodes: without nodes on these lines a roller carries nothing until the beam has
    moved into it by the gap (CONTACT_GAP_WARNING). Raises SceneError naming the rigid body when its
    line is off the face (a roller past the beam's end or under the slot) or crowds an edge of it.
    """
    body = scene.bodies[body_name]
    if body.geometry.type != "notched_beam":
        return []
    from .discretise.notched_beam import ContactLine, ContactLineError, check_contact_lines
    lines = []
    for name, rigid in scene.rigid.items():
        if body_name not in touching.get(name, ()):
            continue
        shape = rigid.shape
        axis = np.asarray(shape.axis, float) / np.linalg.norm(shape.axis)
        if abs(axis[0]) > 1e-9 or abs(axis[2]) > 1e-9:
            continue  # not across the width: it touches along no line of constant x
        x, z = float(shape.center[0]), float(shape.center[2])
        if z < 0.0:
            face = "bottom"
        elif z > body.geometry.depth:
            face = "top"
        else:
            continue  # beside the beam: against an end or a slot flank, which have edges as node lines
        lines.append(ContactLine(x=x, face=face, source=f"rigid.{name}.shape.center"))
    try:
        check_contact_lines((body.geometry, body.mesh), lines, body=f"bodies.{body_name}")
    except ContactLineError as exc:
        raise SceneError(str(exc), key=exc.source) from None
    return lines


def build_model(scene: Scene) -> Model:
    """Discretise the scene and set up the kernel (no time step taken)."""
    core = _core()
    names = list(scene.bodies)
    bodies = [scene.bodies[n] for n in names]
    body_name = names[0]
    touching = touching_bodies(scene)
    # all lines checked before any body is meshed
    lines = [contact_lines(scene, n, touching) for n in names]
    # Nodes and points along a Hilbert curve: neighbours in space are neighbours in memory, which
    # roughly halves the gather and scatter time on gmsh meshes (docs/performance.md). Each body is
    # ordered on its own and the bodies follow one another (scene order).
    discs = [order_discretisation(discretise(b, symmetry=scene.symmetry, contact_lines=body_lines))
             for b, body_lines in zip(bodies, lines)]
    disc, node_off, point_off = _concatenate(discs)
    # One kernel material per body (epsilon_over_h resolves with that body's h).
    materials = [_kernel_material(core, scene, b) for b in bodies]
    point_body = np.repeat(np.arange(len(bodies), dtype=np.int32), np.diff(point_off))
    node_body = np.repeat(np.arange(len(bodies), dtype=np.int32), np.diff(node_off))

    sim = core.Simulation(disc.node_x, disc.node_h, disc.point_x, disc.point_volume, disc.point_h,
                          point_body, materials, scene.lme.gamma, scene.lme.support_tolerance, scene.cfl,
                          scene.contact.penalty, ENERGY_TOLERANCE, SKIN_FRACTION,
                          contact_damping=scene.contact.damping_ratio,
                          resolve_strain=scene.lme.resolve_strain)
    sim.set_node_velocity(np.concatenate([np.tile(np.asarray(b.velocity, dtype=float), (d.n_nodes, 1))
                                          for b, d in zip(bodies, discs)]))
    mirror = mirror_axis(scene)
    if any(b.fixed for b in bodies) or mirror is not None:
        flags = np.concatenate([fixed_flags(d.node_x, b.fixed, key=f"bodies.{n}.fixed") if b.fixed
                                else np.zeros(d.n_nodes, np.uint8) for n, b, d in zip(names, bodies, discs)])
        if mirror is not None:
            # The symmetry condition: no velocity across the plane on it. LME shape functions have the
            # weak Kronecker-delta property on the boundary of the nodes' convex hull, so on the face
            # x_mirror = 0 only the face's own nodes interpolate: holding their normal velocity at
            # zero (the fixed mechanism zeroes that component of momentum, velocity and displacement
            # every step) holds the whole face on the plane, as the mirrored full model does.
            flags[disc.node_x[:, mirror] == 0.0] |= np.uint8(1 << mirror)
        sim.set_fixed(flags)
    if mirror is not None:
        sim.set_mirror_plane(mirror)
    if len(bodies) > 1:
        triangles = np.concatenate([boundary_triangles(d.cells, d.node_x) + off for d, off in zip(discs, node_off)])
        if mirror is not None:
            # the face on the symmetry plane is no contact surface (the mirror half lies behind it)
            triangles = triangles[~np.all(disc.node_x[triangles, mirror] == 0.0, axis=1)]
        sim.set_bodies(node_body, point_body, [_contact_spacing(b, d) for b, d in zip(bodies, discs)], triangles)
    if scene.gravity:
        sim.set_gravity(np.array([0.0, 0.0, -GRAVITY_ACCELERATION]))
    if len(disc.blockers):
        sim.set_blockers(disc.blockers)
    # The kernel evaluates erosion in one box: the fracturing bodies must agree on it.
    regions = {n: scene.materials[b.material].fracture.region for n, b in zip(names, bodies)
               if scene.materials[b.material].fracture is not None}
    distinct = {None if r is None else (tuple(r.min), tuple(r.max)) for r in regions.values()}
    if len(distinct) > 1:
        raise SceneError(f"materials: the fracturing bodies {sorted(regions)} have different fracture regions "
                         f"{sorted(distinct, key=str)}; expected one region (or none) for all of them "
                         f"(the kernel evaluates erosion in one box)", key="materials")
    region = next(iter(distinct)) if distinct else None
    if region is not None:
        sim.set_fracture_region(np.asarray(region[0], float), np.asarray(region[1], float))

    rigid_names = []
    contact_gaps: dict[str, float] = {}
    for name, rigid in scene.rigid.items():
        shape = rigid.shape
        velocity = np.asarray(rigid.velocity if rigid.velocity is not None else [0.0, 0.0, 0.0], float)
        mass = rigid.mass if rigid.mass is not None else 0.0
        if mirror is not None:
            mass *= 0.5  # it meets half the body: half its mass (and weight) moves as the whole does
        if shape.type == "cylinder":
            body_r = core.RigidBody(name, "cylinder", np.asarray(shape.center, float), np.asarray(shape.axis, float),
                                    shape.radius, shape.length, mass, velocity)
        else:
            body_r = core.RigidBody(name, "plane", np.asarray(shape.point, float), np.asarray(shape.normal, float),
                                    0.0, 0.0, mass, velocity)
        sim.add_rigid(body_r)
        rigid_names.append(name)
        if shape.type == "cylinder":
            _check_contact_gap(body_r, shape, touching[name], disc.node_x, contact_gaps)

    gauge_names, directions = [], []
    for gauge in scene.gauges:
        sim.add_tracer(np.asarray(gauge.position, float))
        d = np.asarray(gauge.direction, float)
        directions.append(d / np.linalg.norm(d))
        gauge_names.append(gauge.name)
    midspan = None
    crack_band = None
    beams = [b for b in bodies if b.geometry.type == "notched_beam"]
    if beams:
        beam = beams[0]
        geometry = beam.geometry
        # Top face at mid-span, a quarter spacing inside so that it sits within the nodes' hull (in a
        # half model also off the face y = 0, which its nodes alone would interpolate).
        y = -0.25 * beam.mesh.h if mirror is not None else 0.0
        midspan = sim.add_tracer(np.array([0.0, y, geometry.depth - 0.25 * beam.mesh.h]))
        half = 0.5 * geometry.notch_width + CRACK_BAND_OVER_H * beam.mesh.h
        crack_band = (-half, half)
    pairs = [(names[i], names[j]) for i, j in sim.body_pairs()] if len(bodies) > 1 else []
    return Model(sim, scene, disc, body_name, rigid_names, gauge_names,
                 np.array(directions).reshape(-1, 3), midspan, crack_band, info={**disc.info, **contact_gaps},
                 body_names=names, node_offsets=node_off, point_offsets=point_off, pairs=pairs)


def _sample_times(scene: Scene) -> np.ndarray:
    interval = scene.output.interval
    n = int(np.ceil(scene.end_time / interval - 1e-9))
    times = np.minimum(np.arange(n + 1) * interval, scene.end_time)
    return times


def _snapshot_times(scene: Scene) -> np.ndarray:
    n = scene.output.snapshots
    if n <= 0:
        return np.zeros(0)
    if n == 1:
        return np.array([scene.end_time])
    return np.linspace(0.0, scene.end_time, n)


class _Recorder:
    """Collects the time series at the sample times and the snapshot fields."""

    def __init__(self, model: Model):
        self.m = model
        self.rows: dict[str, list] = {k: [] for k in (
            "time", "contact_force", "rigid_position", "rigid_velocity", "kinetic_energy", "rigid_kinetic_energy",
            "strain_energy", "contact_energy", "fracture_energy", "remap_energy", "external_work", "n_failed",
            "crack_tip_height", "gauge_strain", "midspan_z", "time_step")}
        if model.pairs:
            self.rows["body_contact_force"] = []
        # Only a scene with contact dashpots has their work to record.
        self.has_damping = model.scene.contact.damping_ratio > 0
        if self.has_damping:
            self.rows["contact_dissipation"] = []
        self.has_fracture = any(m.fracture is not None for m in model.scene.materials.values())
        # The half model's count is not the full beam's (variables.py): not recorded there.
        self.counts_fragments = self.has_fracture and not model.scene.symmetry
        if self.has_fracture:
            self.rows["n_debris"] = []
            self.rows["debris_mass"] = []
        if self.counts_fragments:
            # one union-find pass over the support lists per sample (docs/stability.md: ~10 ms at 80k points)
            self.rows["n_fragments"] = []
        self.snap_times: list[float] = []
        self.snap: dict[str, list] = {f: [] for f in model.scene.output.fields}
        self.last_time = 0.0
        self.x0 = model.disc.point_x.copy()
        self.gauge_broken = np.zeros(len(model.gauge_names), dtype=bool)
        if model.crack_band is not None:
            lo, hi = model.crack_band
            self.crack_points = np.flatnonzero((self.x0[:, 0] >= lo) & (self.x0[:, 0] <= hi))
        else:
            self.crack_points = np.arange(len(self.x0))

    def restore(self, ckpt: "Checkpoint") -> None:
        """Take over the samples and snapshots a checkpoint holds (a restart continues after them)."""
        if set(ckpt.rows) != set(self.rows) or set(ckpt.snap) != set(self.snap):
            raise SceneError("restart: the checkpoint records other variables than this scene asks for "
                             f"(time series {sorted(ckpt.rows)}, snapshot fields {sorted(ckpt.snap)}); expected "
                             f"{sorted(self.rows)} and {sorted(self.snap)}", key="restart")
        if np.shape(ckpt.x0) != self.x0.shape or not np.array_equal(ckpt.x0, self.x0):
            # the discretisation must be the one the checkpoint continues, to the bit
            raise SceneError(f"restart: the checkpoint's {len(ckpt.x0)} reference point positions differ from the "
                             f"{len(self.x0)} this scene discretises to; expected the same discretisation",
                             key="restart")
        self.rows = {k: list(v) for k, v in ckpt.rows.items()}
        self.snap_times = list(ckpt.snap_times)
        self.snap = {k: list(v) for k, v in ckpt.snap.items()}
        self.last_time = float(ckpt.last_time)
        self.x0 = np.array(ckpt.x0, dtype=float)
        if self.rows["gauge_strain"]:
            # a gauge that read NaN once is broken for good
            self.gauge_broken = np.isnan(np.asarray(self.rows["gauge_strain"][-1], dtype=float))

    def sample(self) -> None:
        sim = self.m.sim
        t = sim.time
        interval = t - self.last_time
        impulses = sim.take_impulses()
        force = impulses / interval if interval > 0 else np.zeros_like(impulses)
        self.last_time = t
        e = sim.energies()
        r = self.rows
        r["time"].append(t)
        r["contact_force"].append(force)
        if self.m.pairs:
            pair = sim.take_pair_impulses()
            r["body_contact_force"].append(pair / interval if interval > 0 else np.zeros_like(pair))
        r["rigid_position"].append(sim.rigid_position())
        r["rigid_velocity"].append(sim.rigid_velocity())
        for name in variables.ENERGY_TERMS:
            if name != "contact_dissipation" or self.has_damping:
                r[name].append(e[name])
        r["n_failed"].append(sim.n_failed)
        r["time_step"].append(sim.dt_next)
        if self.has_fracture:
            failed = sim.point_failed[self.crack_points] != 0
            r["crack_tip_height"].append(float(self.x0[self.crack_points[failed], 2].max()) if failed.any() else np.nan)
            r["n_debris"].append(sim.n_debris)
            r["debris_mass"].append(sim.debris_mass)
        if self.counts_fragments:
            r["n_fragments"].append(sim.n_fragments())
        if sim.n_tracers:
            F = sim.tracer_F().reshape(-1, 3, 3)
            ng = len(self.m.gauge_names)
            if ng:
                # Engineering strain of a fibre along the gauge: |F d| - 1. Once a crack has cut the
                # gauge's neighbourhood its interpolation is meaningless (a real gauge breaks): NaN.
                stretched = np.einsum("gij,gj->gi", F[:ng], self.m.gauge_directions)
                with np.errstate(over="ignore", invalid="ignore"):
                    strain = np.sqrt((stretched ** 2).sum(axis=1)) - 1.0
                broken = ~np.isfinite(strain) | (np.abs(strain) > BROKEN_GAUGE_STRAIN)
                self.gauge_broken |= broken
                r["gauge_strain"].append(np.where(self.gauge_broken, np.nan, strain))
            if self.m.midspan_tracer is not None:
                r["midspan_z"].append(sim.tracer_x()[self.m.midspan_tracer, 2])

    def snapshot(self) -> None:
        sim = self.m.sim
        self.snap_times.append(sim.time)
        for name in self.snap:
            if name == "position":
                value = sim.point_x.copy()
            elif name == "displacement":
                value = sim.point_x - self.x0
            elif name == "velocity":
                value = sim.point_velocity()
            elif name == "failed":
                value = (sim.point_failed != 0).astype(np.int8)  # 2 (cut off by the crack) is failed too
            elif name == "strain_energy_density":
                value = sim.point_energy_density().copy()
            elif name == "stress":
                value = sim.point_stress().reshape(-1, 3, 3).copy()
            else:  # the scene validator admits only registered fields
                raise SceneError(f"output.fields: {name!r} is not a snapshot field")
            self.snap[name].append(value)

    def dataset(self) -> xr.Dataset:
        m, r = self.m, self.rows
        time = np.asarray(r["time"])
        data = {}

        def put(name, dims, values):
            data[name] = xr.Variable(dims, np.asarray(values), attrs=variables.attrs(name))

        R = len(m.rigid_names)
        if R:
            put("contact_force", ("time", "rigid", "xyz"), np.asarray(r["contact_force"]).reshape(-1, R, 3))
            put("rigid_position", ("time", "rigid", "xyz"), np.asarray(r["rigid_position"]).reshape(-1, R, 3))
            put("rigid_velocity", ("time", "rigid", "xyz"), np.asarray(r["rigid_velocity"]).reshape(-1, R, 3))
        P = len(m.pairs)
        if P:
            put("body_contact_force", ("time", "body_pair", "xyz"),
                np.asarray(r["body_contact_force"]).reshape(-1, P, 3))
        stored = [k for k in variables.ENERGY_TERMS if k != "contact_dissipation" or self.has_damping]
        for name in stored + ["time_step"]:
            put(name, ("time",), r[name])
        total = sum(variables.ENERGY_TERMS[k] * np.asarray(r[k]) for k in stored)
        terms = np.abs(np.stack([r[k] for k in stored]))
        scale = np.maximum.accumulate(terms.max(axis=0))
        with np.errstate(invalid="ignore", divide="ignore"):
            err = np.where(scale > 0, np.abs(total - total[0]) / scale, 0.0)
        put("energy_error", ("time",), err)
        if self.has_fracture:
            put("n_failed", ("time",), np.asarray(r["n_failed"], dtype=np.int32))
            put("crack_tip_height", ("time",), r["crack_tip_height"])
            put("n_debris", ("time",), np.asarray(r["n_debris"], dtype=np.int32))
            put("debris_mass", ("time",), r["debris_mass"])
        if self.counts_fragments:
            put("n_fragments", ("time",), np.asarray(r["n_fragments"], dtype=np.int32))
        if m.gauge_names:
            put("gauge_strain", ("time", "gauge"), np.asarray(r["gauge_strain"]).reshape(-1, len(m.gauge_names)))
        if "hammer" in m.rigid_names:
            h = m.rigid_names.index("hammer")
            fz = np.asarray(r["contact_force"]).reshape(-1, R, 3)[:, h, 2]
            put("impact_force", ("time",), fz)
            z = np.asarray(r["rigid_position"]).reshape(-1, R, 3)[:, h, 2]
            touched = np.flatnonzero(fz != 0.0)
            lld = np.zeros_like(z)
            if len(touched):
                # The contact force recorded at sample i acted during (t_{i-1}, t_i]: the hammer was
                # still free at sample i-1, whose position is the reference.
                ref = max(touched[0] - 1, 0)
                lld[ref:] = z[ref] - z[ref:]
            put("load_line_displacement", ("time",), lld)
        supports = [i for i, n in enumerate(m.rigid_names) if n.startswith("support")]
        if supports:
            fz = np.asarray(r["contact_force"]).reshape(-1, R, 3)[:, supports, 2]
            put("reaction_force", ("time",), -fz.sum(axis=1))
        if m.midspan_tracer is not None:
            z = np.asarray(r["midspan_z"])
            put("midspan_deflection", ("time",), z[0] - z)
        coords = {"time": ("time", time, variables.attrs("time"))}
        if R:
            coords["rigid"] = ("rigid", np.array(m.rigid_names, dtype=object))
        if P:
            coords["body_pair"] = ("body_pair", np.array([f"{a}/{b}" for a, b in m.pairs], dtype=object))
        if m.gauge_names:
            coords["gauge"] = ("gauge", np.array(m.gauge_names, dtype=object))
        coords["xyz"] = ("xyz", np.array(["x", "y", "z"], dtype=object))
        if self.snap_times:
            coords["snapshot_time"] = ("snapshot_time", np.asarray(self.snap_times), variables.attrs("snapshot_time"))
            for name, values in self.snap.items():
                dims = variables.SNAPSHOT_FIELDS[name].dims
                put(name, dims, np.asarray(values))
            put("point_x0", ("point", "xyz"), self.x0)
            if "stress" in self.snap:
                coords["xyz2"] = ("xyz2", np.array(["x", "y", "z"], dtype=object))
        return xr.Dataset(data, coords=coords)


def run(scene: Scene, *, progress: bool | None = None, threads: int | None = None,
        log_interval_s: float = 10.0, checkpoint_every: float | None = None,
        checkpoint_path: str | os.PathLike | None = None, restart: "Checkpoint | None" = None,
        command: str | None = None) -> xr.Dataset:
    """Run one scene and return the dataset the CLI writes (see SPEC "Result files").

    checkpoint_every (s of simulated time): after the first sample at or past each multiple, the
    kernel state is saved (Simulation.save_state, which also rebuilds supports and masses); the
    state goes to checkpoint_path (a restart file, see checkpoint.py) when that is given, else
    nowhere: the rebuilds alone make the run reproducible by one that did write restart files.
    restart: a Checkpoint of this scene (checked by the caller) to continue from.
    command: the command line recorded in the `history` attribute.
    Interruption (KeyboardInterrupt, or any exception a signal handler raises) propagates out at
    the next progress callback, every CALLBACK_EVERY steps; nothing is written then.
    """
    from .checkpoint import Checkpoint, checkpoint_samples, write_checkpoint
    from .progress import make_progress

    core = _core()
    if threads:
        core.set_num_threads(int(threads))
    used_threads = core.get_max_threads()
    start = wallclock.perf_counter()
    if restart is not None and checkpoint_every is None:
        checkpoint_every = restart.checkpoint_every
    if checkpoint_every is not None and not (np.isfinite(checkpoint_every) and checkpoint_every > 0):
        raise SceneError(f"checkpoint_every: got {checkpoint_every!r}; expected a positive time in s",
                         key="checkpoint_every")
    model = build_model(scene)
    sim = model.sim
    try:
        sim.initialise()
    except core.InstabilityError as exc:
        raise _instability(exc) from None
    if checkpoint_every is not None and not hasattr(sim, "save_state"):
        raise RuntimeError("otmfrac._core has no Simulation.save_state: this build cannot checkpoint; reinstall otmfrac")
    rec = _Recorder(model)
    all_snap_times = list(_snapshot_times(scene))
    sample_times = _sample_times(scene)
    first_sample = 1
    wall_before = 0.0
    restarts = 0
    if restart is None:
        rec.sample()
        snap_times = list(all_snap_times)
        while snap_times and snap_times[0] <= sim.time:
            rec.snapshot()
            snap_times.pop(0)
    else:
        try:
            sim.load_state({k: np.ascontiguousarray(v, dtype=np.float64) for k, v in restart.state.items()})
        except core.InstabilityError as exc:
            raise _instability(exc) from None
        rec.restore(restart)
        first_sample = restart.next_sample
        snap_times = all_snap_times[restart.next_snapshot:]
        wall_before = restart.wall_time
        restarts = restart.restarts + 1
    checkpoints = checkpoint_samples(sample_times, checkpoint_every)
    scene_json = json.dumps(scene.resolved(), sort_keys=True)

    def save(i: int) -> None:
        state = sim.save_state()
        if checkpoint_path is None:
            return
        from . import __version__
        from .io import git_commit
        ckpt = Checkpoint(state=dict(state), rows=rec.rows, snap_times=rec.snap_times, snap=rec.snap, x0=rec.x0,
                          scene_json=scene_json, version=__version__, commit=git_commit(), next_sample=i + 1,
                          next_snapshot=len(all_snap_times) - len(snap_times), last_time=rec.last_time,
                          checkpoint_every=checkpoint_every,
                          wall_time=wall_before + wallclock.perf_counter() - start,
                          threads=int(used_threads), restarts=restarts)
        write_checkpoint(checkpoint_path, ckpt)

    with make_progress(scene.end_time, enabled=progress, log_interval_s=log_interval_s) as bar:
        def callback():
            bar.update(sim.time, sim.step, sim.dt)
            return True

        for i in range(first_sample, len(sample_times)):
            try:
                sim.advance(float(sample_times[i]), callback, CALLBACK_EVERY)
            except core.InstabilityError as exc:
                raise _instability(exc) from None
            # A sampling interval shorter than the time step lands some sample times inside one
            # step: those are skipped (no step, no impulse), so the time coordinate stays increasing.
            if sim.time > rec.last_time:
                rec.sample()
            while snap_times and snap_times[0] <= sim.time * (1 + 1e-12):
                rec.snapshot()
                snap_times.pop(0)
            if i in checkpoints:
                try:
                    save(i)
                except core.InstabilityError as exc:
                    raise _instability(exc) from None
    ds = rec.dataset()
    wall = wall_before + wallclock.perf_counter() - start
    from .io import attach_metadata, command_line, mirror_to_full
    timers = sim.timers()
    extra = {}
    mirror = mirror_axis(scene)
    if mirror is not None:
        # The recorder and checkpoints hold the modelled half; the file describes the full model.
        ds = mirror_to_full(ds, mirror)
        on_plane = int(np.count_nonzero(model.disc.node_x[:, mirror] == 0.0))
        extra.update(symmetry=",".join(scene.symmetry), symmetry_plane_nodes=on_plane,
                     mirrored_n_nodes=2 * sim.n_nodes - on_plane, mirrored_n_points=2 * sim.n_points)
    extra.update(n_nodes=sim.n_nodes, n_points=sim.n_points, n_steps=int(sim.step),
                 time_step_min=float(sim.dt_min), time_step_max=float(sim.dt_max), wall_time=wall,
                 threads=int(used_threads), host=socket.gethostname(), newton_mean=float(sim.newton_mean),
                 solve_fraction=float(sim.solve_fraction),
                 gershgorin_skips=int(sim.gershgorin_skips),
                 support_rebuilds=int(sim.support_rebuilds), mean_support_size=float(sim.mean_support_size()),
                 **{f"timer_{k}": float(v) for k, v in timers.items()})
    if hasattr(sim, "few_row_steps"):  # (a build of session 37 or before, run by run_with_core.py, has none)
        extra["few_row_steps"] = int(sim.few_row_steps)
    if checkpoint_every is not None:
        # rerun needs it: the checkpoints' rebuilds are part of the trajectory
        extra["checkpoint_every"] = float(checkpoint_every)
    if restarts:
        extra["restarts"] = int(restarts)
    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    extra["history"] = f"{now}: {command or command_line()}"
    for key in ("quality_min", "quality_median"):
        if key in model.info:
            extra[f"mesh_{key}"] = float(model.info[key])
    for key, value in model.info.items():
        if key.startswith("contact_gap_"):
            extra[key] = float(value)
    return attach_metadata(ds, scene, extra)


# A cylinder that touches a body in the scene but whose nearest node lies more than this fraction of
# its radius off its surface: with node-to-rigid contact it carries no force until the body has moved
# by that gap. The gap is about d^2 / (2 r) for a node d off the contact line, so 1 % of r means no node
# within 0.14 r of the line (1.4 mm for the 10 mm rollers). Measured: at gaps of 0.34-0.70 mm the
# rollers of the drop-weight scene carried nothing for 0.4 ms or more (docs/mesh.md). The notched
# beam's mesh now has nodes on the lines of the cylinders across its width (contact_lines), so this
# catches the rest: box lattices, cylinders along other axes.
CONTACT_GAP_WARNING = 0.01


def _check_contact_gap(rigid, shape, touching: list[str], node_x: np.ndarray, info: dict) -> None:
    """Record the discrete gap of a rigid cylinder (the kernel's RigidBody) that touches the bodies
    `touching` at t = 0 (info `contact_gap_NAME`, m: the nodes' smallest clearance) and warn when it
    is large (CONTACT_GAP_WARNING)."""
    if not touching or len(node_x) == 0:
        return
    name = rigid.name
    gap = float(rigid.clearance(node_x).min())
    info[f"contact_gap_{name}"] = gap
    if gap > CONTACT_GAP_WARNING * shape.radius:
        warnings.warn(
            f"rigid.{name} touches bodies.{touching[0]}, but the nearest node lies {gap * 1e3:.3g} mm off its "
            f"surface (radius {shape.radius * 1e3:.3g} mm): contact acts at nodes, so it carries no force until "
            f"the body has moved that far; a finer mesh there puts a node closer", stacklevel=3)


def _instability(exc) -> InstabilityError:
    where = getattr(exc, "where", None)
    return InstabilityError(f"numerically unstable: {exc}", step=getattr(exc, "step", None),
                            time=getattr(exc, "time", None), cause=getattr(exc, "cause", None),
                            point=tuple(where) if where is not None else None)
