"""Scene files: the pydantic models of SPEC's keys, their defaults, validation and size estimates.

Every default lives in this module (as a model default or a module-level constant below), and
docs/scene-reference.md is generated from the models (`python -m otmfrac.scene > docs/scene-reference.md`),
so the reference cannot drift from the code (tests/test_scene.py compares the two).

Validation happens in two passes, both before anything is computed:
1. pydantic: types, unknown keys, per-value ranges (positive density, nu in (-1, 0.5), ...);
2. `_check_scene`: conditions that involve more than one value (h against the body size, a gauge on
   a body, a rigid body overlapping a deformable one at t = 0, ...).
Both raise `SceneError` whose message names the dotted key, the value and what was expected.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Iterable, Literal, Union

import numpy as np
import yaml
from pydantic import (BaseModel, BeforeValidator, ConfigDict, Field, StrictBool, ValidationError,
                      model_validator)

from . import variables
from .errors import SceneError

# ---------------------------------------------------------------------------------------------
# Defaults and constants (the only place they are set)
# ---------------------------------------------------------------------------------------------
DEFAULT_CFL = 0.3
# Upper bound of cfl accepted by the schema. The critical cfl depends on the discretisation (by power
# iteration: 1.20 for the bar at gamma 1.8, 1.02 at gamma 3, 0.998 at gamma 6; 0.997 for the coarse
# drop-weight beam, docs/stability.md), so no fixed cap can be the guard: the kernel checks the first
# step against 2 / omega_max and refuses a larger one (exit status 3). The cap only catches typos.
MAX_CFL = 2.0
GRAVITY_ACCELERATION = 9.81          # m/s^2 along -z when `gravity: true`
# LME locality (beta = gamma / h^2) and the cut of the shape functions, chosen from the accuracy-
# against-cost study in docs/performance.md: against gamma 1.8 / 1e-6, 21 instead of 79 nodes per
# point (0.38 of the step's cost) and smaller errors of the free-free period, the bar-impact plateau
# and its duration.
DEFAULT_GAMMA = 3.0
DEFAULT_SUPPORT_TOLERANCE = 1.0e-4   # LME shape functions are cut where they fall below this
# Strain since a point's last shape-function solve past which it solves again; 0 solves every point
# at every step. 1e-4 from the accuracy-against-cost study (docs/lme.md "Kept shape functions"): the
# elastic response within 8e-4 of solving every step, the crack's results within the scatter of
# runs 1e-4 apart in the hammer's speed, the shape functions a fraction of the cost.
DEFAULT_RESOLVE_STRAIN = 1.0e-4
DEFAULT_CONTACT_PENALTY = 0.3        # contact spring as a fraction of m_a / dt^2
DEFAULT_EPSILON_OVER_H = 2.0         # eigen-erosion neighbourhood radius in units of h
DEFAULT_EROSION_CONSTANT = 5.0       # C of Eq. (9): calibrated against the LEFM near-tip field (otmfrac.calibration)
# h_p on gmsh meshes (Mesh.spacing): see docs/performance.md "Why 40 nodes per point: the gmsh spacing".
DEFAULT_MESH_SPACING = "edge"
DEFAULT_SAMPLES = 200                # output.interval = end_time / DEFAULT_SAMPLES when omitted
OVERLAP_TOLERANCE = 1.0e-9           # m: rigid/deformable interpenetration allowed at t = 0 (touching)
SYMMETRY_TOLERANCE = 1.0e-9          # m (lengths) and 1 (directions, relative): how far from mirror-symmetric a scene with `symmetry` may be
SUPPORTED_SYMMETRY = ("y",)          # mirror planes the half model supports (the mid-width plane y = 0)
MAGNITUDE_LIMIT = 1.0e15             # sanity bound on every number, keeps squares finite

# Size-estimate model (estimate_sizes). These are estimates, documented in docs/scene-reference.md.
# Notched-beam counts: nodes ~ a_V * I_V + a_S * I_S and points ~ b_V * I_V + b_S * I_S, where
# I_V = integral of dV / h^3 over the volume and I_S = integral of dA / h^2 over the surface (outer
# and notch faces). Least-squares fit to the five gmsh meshes tabulated in docs/mesh.md (h 2-8 mm,
# h_far 16-64 mm), which it matches within 4 %; deep inside a fine mesh, b_V / a_V = 6.6 points per node.
NODES_PER_VOLUME_UNIT = 0.543
NODES_PER_SURFACE_UNIT = 1.43
POINTS_PER_VOLUME_UNIT = 3.56
POINTS_PER_SURFACE_UNIT = 3.55
GRADING_SLOPE_ESTIMATE = 0.25        # dh/d|x| of the beam mesher's size field (notched_beam.GRADING_SLOPE)
CANDIDATE_NODES_PER_POINT = 40       # at gamma 3, tolerance 1e-4, skin 0.1 h: a ball of 1.85 h holds 27 lattice nodes; gmsh meshes are denser
BYTES_PER_SUPPORT_ENTRY = 4 + 8 * 4 + 8  # node index, N and grad N, node->entry transpose and entry->point
BYTES_PER_POINT_STATE = 48 * 8       # x, x0, F, F_old, stress, volume, h, energy, flags... (doubles)
BYTES_PER_NODE_STATE = 20 * 8        # x, x0, v, force, mass, h, fixed flags... (doubles)
SECONDS_PER_POINT_STEP = 2.0e-6      # single-thread cost of one point and step at the default LME, measured at 81k points (docs/performance.md)


# ---------------------------------------------------------------------------------------------
# Value types
# ---------------------------------------------------------------------------------------------
def _reject_bool(value: Any) -> Any:
    # pydantic's lax mode would read `true` as 1.0; for a number that is always a typo.
    if isinstance(value, bool):
        raise ValueError("expected a number, not a boolean")
    return value


Real = Annotated[float, BeforeValidator(_reject_bool),
                 Field(allow_inf_nan=False, ge=-MAGNITUDE_LIMIT, le=MAGNITUDE_LIMIT)]
Positive = Annotated[Real, Field(gt=0)]
NonNegative = Annotated[Real, Field(ge=0)]
Vec3 = Annotated[list[Real], Field(min_length=3, max_length=3)]
Name = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


# ---------------------------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------------------------
class Lme(_Model):
    """Local maximum-entropy shape functions."""
    gamma: Positive = Field(DEFAULT_GAMMA, description="locality parameter; beta = gamma / h^2 (1)")
    support_tolerance: Annotated[Real, Field(gt=0, lt=1)] = Field(
        DEFAULT_SUPPORT_TOLERANCE, description="shape functions smaller than this are dropped (1)")
    resolve_strain: Annotated[Real, Field(ge=0, lt=0.1)] = Field(
        DEFAULT_RESOLVE_STRAIN,
        description="an intact point solves its shape functions again once its support has strained by more "
                    "than this since its last solve (Green strain, Frobenius norm; tested at each step, the solve "
                    "at the next) or a crack cut it; in between it keeps N and its gradients follow the "
                    "deformation since that solve (0: solved at every step, as Li, Habbal & Ortiz 2010; "
                    "extension, not in SPEC) (1)")


class Contact(_Model):
    """Penalty contact between rigid and deformable bodies and between deformable bodies (extension, not in SPEC)."""
    penalty: Positive = Field(DEFAULT_CONTACT_PENALTY,
                              description="contact spring stiffness as a fraction of m_a / dt^2 (rigid) or "
                                          "m_a m_t / ((m_a + m_t) dt^2) (node on another body's face) (1)")
    # At most 1: the central-difference step of a damped spring is stable for omega dt <= 2 (sqrt(1 +
    # zeta^2) - zeta), which at zeta = 1 (0.83) still clears the default spring's sqrt(0.3) = 0.55.
    damping_ratio: Annotated[Real, Field(ge=0, le=1)] = Field(
        0.0, description="damping ratio of each contact spring, a dashpot 2 zeta sqrt(k m) along the normal "
                         "(0: elastic contact; 1: critical, no ringing at the spring's period); its work is "
                         "recorded as contact_dissipation (1)")


class Region(_Model):
    """An axis-aligned box."""
    min: Vec3 = Field(description="lower corner (m)")
    max: Vec3 = Field(description="upper corner (m)")


class Fracture(_Model):
    """Eigen-erosion: a material point fails when its neighbourhood energy-release rate reaches G_c."""
    model: Literal["eigenerosion"] = Field(description="failure model; only eigenerosion")
    energy: Positive = Field(description="fracture energy G_c (J/m^2)")
    epsilon: Positive | None = Field(None, description="neighbourhood radius (m); null: epsilon_over_h * h")
    epsilon_over_h: Positive = Field(DEFAULT_EPSILON_OVER_H,
                                     description="epsilon in units of the body's mesh.h when epsilon is null (1)")
    constant: Positive = Field(DEFAULT_EROSION_CONSTANT, description="normalising constant C of Eq. (9) (1)")
    region: Region | None = Field(None, description="box where failure is evaluated (m); null: everywhere")

    def epsilon_for(self, h: float) -> float:
        """The neighbourhood radius for a body meshed with spacing h."""
        return self.epsilon if self.epsilon is not None else self.epsilon_over_h * h


class Material(_Model):
    """Linear elastic (neo-Hookean in the kernel) material, optionally with fracture."""
    density: Positive = Field(description="mass density (kg/m^3)")
    youngs_modulus: Positive = Field(description="Young's modulus E (Pa)")
    poisson_ratio: Annotated[Real, Field(gt=-1, lt=0.5)] = Field(description="Poisson's ratio nu (1)")
    fracture: Fracture | None = Field(None, description="omit: this material never fails")

    @property
    def p_wave_speed(self) -> float:
        """c = sqrt(E (1 - nu) / (rho (1 + nu) (1 - 2 nu))), the fastest elastic wave (m/s)."""
        nu = self.poisson_ratio
        return math.sqrt(self.youngs_modulus * (1 - nu) / (self.density * (1 + nu) * (1 - 2 * nu)))


class Box(_Model):
    """An axis-aligned box, discretised on a regular lattice of Kuhn tetrahedra."""
    type: Literal["box"]
    min: Vec3 = Field(description="lower corner (m)")
    max: Vec3 = Field(description="upper corner (m)")

    @property
    def extent(self) -> np.ndarray:
        return np.asarray(self.max) - np.asarray(self.min)

    def parts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        return [(np.asarray(self.min, float), np.asarray(self.max, float))]


class NotchedBeam(_Model):
    """x in [-L/2, L/2], y in [-B/2, B/2], z in [0, D], minus the slot |x| < notch_width/2, z < notch_depth."""
    type: Literal["notched_beam"]
    length: Positive = Field(description="L, along x (m)")
    depth: Positive = Field(description="D, along z (m)")
    width: Positive = Field(description="B, along y (m)")
    notch_depth: Positive = Field(description="a0, slot height from the bottom face (m)")
    notch_width: Positive = Field(description="slot width along x (m)")

    @property
    def extent(self) -> np.ndarray:
        return np.array([self.length, self.width, self.depth])

    def parts(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The solid as three boxes: left of the slot, right of it, and the ligament above it."""
        half_l, half_b, half_w = self.length / 2, self.width / 2, self.notch_width / 2
        return [
            (np.array([-half_l, -half_b, 0.0]), np.array([-half_w, half_b, self.depth])),
            (np.array([half_w, -half_b, 0.0]), np.array([half_l, half_b, self.depth])),
            (np.array([-half_w, -half_b, self.notch_depth]), np.array([half_w, half_b, self.depth])),
        ]


Geometry = Annotated[Union[Box, NotchedBeam], Field(discriminator="type")]


class Mesh(_Model):
    """Nodal spacing; for the notched beam, graded from h near x = 0 to h_far."""
    h: Positive = Field(description="nodal spacing (m)")
    h_far: Positive | None = Field(None, description="spacing far from the notch plane (m); null: h")
    refine_halfwidth: NonNegative = Field(0.0, description="half-width around x = 0 meshed at h (m)")
    spacing: Literal["edge", "volume"] = Field(
        DEFAULT_MESH_SPACING,
        description="gmsh meshes (notched_beam): the nodal spacing h_p that sets the LME width, the support "
                    "and the time step; edge: the mean length of the edges at the node; volume: (6 V)^(1/3), "
                    "V the mean volume of the node's tetrahedra (the box lattice's h; 0.85 of edge, "
                    "docs/performance.md). Box bodies: the lattice spacing h either way")

    @model_validator(mode="after")
    def _fill(self) -> "Mesh":
        if self.h_far is None:
            self.h_far = self.h
        return self


class FixedBox(_Model):
    """Nodes inside the box [min, max] have the listed velocity components held at zero."""
    min: Vec3 = Field(description="lower corner (m)")
    max: Vec3 = Field(description="upper corner (m)")
    components: list[Literal["x", "y", "z"]] = Field(["x", "y", "z"], min_length=1,
                                                     description="held components, a subset of x, y, z")


class Body(_Model):
    """A deformable body."""
    material: Name = Field(description="key of `materials`")
    geometry: Geometry = Field(description="box or notched_beam (selected by `type`)")
    mesh: Mesh = Field(description="discretisation")
    velocity: Vec3 = Field([0.0, 0.0, 0.0], description="initial velocity (m/s)")
    fixed: list[FixedBox] = Field([], description="boxes of held nodes")


class Cylinder(_Model):
    """A finite cylinder with flat ends."""
    type: Literal["cylinder"]
    center: Vec3 = Field(description="centre (m)")
    axis: Vec3 = Field(description="axis direction, any length (1)")
    radius: Positive = Field(description="radius (m)")
    length: Positive = Field(description="length along the axis (m)")


class Plane(_Model):
    """A half-space, solid on the side opposite the normal."""
    type: Literal["plane"]
    point: Vec3 = Field(description="a point on the surface (m)")
    normal: Vec3 = Field(description="outward normal of the solid, any length (1)")


Shape = Annotated[Union[Cylinder, Plane], Field(discriminator="type")]


class Rigid(_Model):
    """A rigid body in frictionless contact with the deformable ones."""
    shape: Shape = Field(description="cylinder or plane (selected by `type`)")
    mass: Positive | None = Field(None, description="kg: moves under contact and gravity; null: kinematic")
    velocity: Vec3 | None = Field(None, description="initial (with mass) or prescribed constant (m/s); null: 0")


class Gauge(_Model):
    """A strain gauge: normal strain along `direction` at a point of a body."""
    name: Name = Field(description="label in the result file")
    position: Vec3 = Field(description="location, inside or on the surface of a body (m)")
    direction: Vec3 = Field(description="measuring direction, any length (1)")


class Output(_Model):
    """What is stored in the result file."""
    interval: Positive | None = Field(None, description="sampling interval of the time series (s); "
                                                        f"null: end_time / {DEFAULT_SAMPLES}")
    snapshots: Annotated[int, Field(ge=0, le=100000)] = Field(
        0, description="field snapshots, evenly spaced in time; 0 for none")
    fields: list[Literal[tuple(variables.SNAPSHOT_FIELDS)]] = Field(  # type: ignore[valid-type]
        [], description="snapshot fields: " + ", ".join(variables.SNAPSHOT_FIELDS))


class Scene(_Model):
    """One simulation: materials, deformable and rigid bodies, gauges and output."""
    name: Name = Field(description="run name; the default result file is <name>.nc")
    description: str = Field("", description="free text")
    end_time: Positive = Field(description="simulated duration (s)")
    cfl: Annotated[Real, Field(gt=0, le=MAX_CFL)] = Field(
        DEFAULT_CFL, description="fraction of the estimated critical time step h / c_P (1); a step past the "
                                 "discretisation's stability limit 2 / omega_max is refused at t = 0")
    gravity: StrictBool = Field(False, description=f"{GRAVITY_ACCELERATION} m/s^2 along -z when true")
    lme: Lme = Field(default_factory=Lme, description="shape functions")
    contact: Contact = Field(default_factory=Contact, description="contact (extension)")
    materials: dict[Name, Material] = Field(min_length=1, description="materials by name")
    bodies: dict[Name, Body] = Field(min_length=1, description="deformable bodies by name")
    rigid: dict[Name, Rigid] = Field({}, description="rigid bodies by name")
    gauges: list[Gauge] = Field([], description="strain gauges")
    output: Output = Field(default_factory=Output, description="result file contents")
    symmetry: list[Literal["x", "y", "z"]] = Field(
        [], description="mirror planes through the origin the scene is symmetric about, modelled as a half "
                        "(only [y], the mid-width plane y = 0, is supported); results describe the full "
                        "model (extension, docs/scene-reference.md \"Symmetry\")")

    @model_validator(mode="after")
    def _fill(self) -> "Scene":
        if self.output.interval is None:
            self.output.interval = self.end_time / DEFAULT_SAMPLES
        return self

    def resolved(self) -> dict:
        """Every key with its value, defaults filled in: JSON-ready, and model_validate(...) == self."""
        return self.model_dump(mode="json")

    def gravity_vector(self) -> tuple[float, float, float]:
        return (0.0, 0.0, -GRAVITY_ACCELERATION) if self.gravity else (0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe YAML loader where a repeated mapping key is an error rather than silently the last one."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    loader.flatten_mapping(node)
    result: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            duplicate = key in result
        except TypeError:  # unhashable key (a list or mapping used as key)
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable mapping key {key!r}", key_node.start_mark)
        if duplicate:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        result[key] = loader.construct_object(value_node, deep=deep)
    return result


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_scene(path: str | Path, overrides: Iterable[str] = ()) -> Scene:
    """Read a YAML scene, apply "KEY=VALUE" overrides (dotted KEY, YAML VALUE) and validate it."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(f"scene file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"scene file {str(path)!r} cannot be read: {exc}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        raise SceneError(f"scene file {str(path)!r} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise SceneError(f"scene file {str(path)!r} must hold a mapping of scene keys at the top level, "
                         f"got {type(data).__name__}")
    return scene_from_mapping(data, overrides, source=str(path))


def scene_from_mapping(data: Any, overrides: Iterable[str] = (), source: str = "<scene>") -> Scene:
    """Validate a scene given as nested dicts (what the YAML file holds), after applying overrides."""
    if not isinstance(data, dict):
        raise SceneError(f"{source}: a scene must be a mapping of keys, got {type(data).__name__}")
    data = _deep_copy(data)
    for override in overrides:
        apply_override(data, override)
    try:
        scene = Scene.model_validate(data)
    except ValidationError as exc:
        raise SceneError(_format_validation_error(exc, data, source)) from None
    problems = _check_scene(scene)
    if problems:
        raise SceneError(_join_problems(source, problems), key=problems[0][0])
    return scene


def _deep_copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _deep_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_deep_copy(v) for v in value]
    return value


def apply_override(data: dict, override: str) -> None:
    """Set one "KEY=VALUE" override in place: KEY is a dotted path, VALUE is parsed as YAML."""
    if not isinstance(override, str) or "=" not in override:
        raise SceneError(f"override {override!r} is malformed: expected KEY=VALUE, e.g. bodies.beam.mesh.h=0.004")
    key, _, text = override.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p.strip() for p in parts):
        raise SceneError(f"override {override!r} has an empty key or an empty part in {key!r}: "
                         f"expected a dotted path such as bodies.beam.mesh.h")
    parts = [p.strip() for p in parts]
    try:
        value = yaml.load(text, Loader=_UniqueKeyLoader) if text.strip() else None
    except yaml.YAMLError as exc:
        problem = str(exc).splitlines()[0]
        raise SceneError(f"override {override!r}: the value {text!r} is not valid YAML ({problem})") from None
    node: Any = data
    for depth, part in enumerate(parts[:-1]):
        if part not in node:
            node[part] = {}
        node = node[part]
        if not isinstance(node, dict):
            where = ".".join(parts[:depth + 1])
            raise SceneError(f"override {override!r}: {where} is {node!r}, not a mapping, so it has no key "
                             f"{parts[depth + 1]!r} (lists cannot be indexed; set the whole value)")
    node[parts[-1]] = value


# ---------------------------------------------------------------------------------------------
# Error formatting
# ---------------------------------------------------------------------------------------------
def _clean_location(loc: tuple, data: Any) -> list:
    """Drop the entries pydantic adds that are not keys of the input (tagged-union tags and the like)."""
    clean: list = []
    node = data
    for i, part in enumerate(loc):
        last = i == len(loc) - 1
        if isinstance(node, dict) and part in node:
            clean.append(part)
            node = node[part]
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            clean.append(part)
            node = node[part]
        elif last and isinstance(part, (str, int)) and not isinstance(node, list):
            clean.append(part)   # a missing key: it names what should have been there
            node = None
    return clean


def _dotted(parts: list) -> str:
    text = ""
    for part in parts:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text or "(top level)"


def _model_at(parts: list, data: Any) -> type[BaseModel] | None:
    """The model class that validates the mapping at `parts` (for listing the allowed keys)."""
    import typing
    annotation: Any = Scene
    node = data
    for part in parts:
        model = _resolve_model(annotation, node)
        if model is not None:
            if part not in model.model_fields:
                return None
            annotation = model.model_fields[part].annotation
        else:
            args = [a for a in typing.get_args(_strip(annotation)) if a is not type(None)]
            origin = typing.get_origin(_strip(annotation))
            if origin is dict:
                annotation = args[1]
            elif origin is list:
                annotation = args[0]
            else:
                return None
        node = node[part] if isinstance(node, (dict, list)) else None
    return _resolve_model(annotation, node)


def _strip(annotation: Any) -> Any:
    import typing
    while typing.get_origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _resolve_model(annotation: Any, node: Any) -> type[BaseModel] | None:
    import typing
    annotation = _strip(annotation)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    candidates = [_strip(a) for a in typing.get_args(annotation)]
    models = [a for a in candidates if isinstance(a, type) and issubclass(a, BaseModel)]
    if typing.get_origin(annotation) in (dict, list):
        return None
    if len(models) == 1:
        return models[0]
    if models and isinstance(node, dict):
        for m in models:
            tag = m.model_fields.get("type")
            if tag is not None and node.get("type") in typing.get_args(tag.annotation):
                return m
    return None


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _format_validation_error(exc: ValidationError, data: dict, source: str) -> str:
    lines = []
    for err in exc.errors(include_url=False):
        parts = _clean_location(tuple(err["loc"]), data)
        key = _dotted(parts)
        kind = err["type"]
        message = err["msg"]
        if message.startswith("Value error, "):
            message = message[len("Value error, "):]
        if kind == "extra_forbidden":
            model = _model_at(parts[:-1], data)
            allowed = f"; allowed keys here: {', '.join(model.model_fields)}" if model else ""
            lines.append(f"{key}: unknown key{allowed}")
        elif kind == "missing":
            lines.append(f"{key}: required key is missing")
        elif kind == "union_tag_invalid" or kind == "union_tag_not_found":
            tags = err.get("ctx", {}).get("expected_tags", "")
            lines.append(f"{key}.type: got {_short(err.get('ctx', {}).get('tag'))}; expected one of {tags}"
                         if kind == "union_tag_invalid" else f"{key}: the key `type` is missing; expected one of {tags}"
                         if tags else f"{key}: {message}")
        else:
            if message.startswith("Input should be "):
                message = message[len("Input should be "):]
            lines.append(f"{key}: got {_short(err.get('input'))}; expected {message[0].lower() + message[1:]}")
    # pydantic may report the same key twice (e.g. through several union members); keep the first.
    unique = list(dict.fromkeys(lines))
    return f"invalid scene {source}:\n  " + "\n  ".join(unique)


def _join_problems(source: str, problems: list[tuple[str, str]]) -> str:
    return f"invalid scene {source}:\n  " + "\n  ".join(f"{key}: {text}" for key, text in problems)


# ---------------------------------------------------------------------------------------------
# Analytic geometry for the cross-checks
# ---------------------------------------------------------------------------------------------
def _box_distance(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Signed distance from x to an axis-aligned box (negative inside)."""
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    q = np.abs(x - centre) - half
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


def body_distance(geometry: Box | NotchedBeam, x) -> float:
    """Signed distance from x to the body: exact outside (distance to the union of its boxes), < 0 inside."""
    x = np.asarray(x, dtype=float)
    return min(_box_distance(x, lo, hi) for lo, hi in geometry.parts())


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _plane_penetration(plane: Plane, lo: np.ndarray, hi: np.ndarray) -> float:
    """How deep the box's deepest corner lies inside the solid half-space (<= 0: no contact)."""
    n = _unit(plane.normal)
    # the corner that minimises (x - p) . n: per axis, the lower bound where n_i > 0
    corner = np.where(n > 0, lo, hi)
    return float(-np.dot(corner - np.asarray(plane.point), n))


def _cylinder_penetration(cyl: Cylinder, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest depth inside the cylinder reached by a point of the box (<= 0: no overlap).

    The depth of a point is min(r - rho, l/2 - |a|) for axial coordinate a and distance rho from the
    axis. Its maximum over the box is a concave maximisation; we find it by bisection on the depth d:
    depth >= d is feasible iff the box intersects the shrunken cylinder (radius r - d, half-length
    l/2 - d), i.e. iff min over {x in box, |a(x)| <= l/2 - d} of rho(x) <= r - d, a small convex QP.
    """
    from scipy.optimize import minimize

    u = _unit(cyl.axis)
    c = np.asarray(cyl.center, float)
    scale = float(max(np.max(hi - lo), cyl.radius, cyl.length))
    lo_s, hi_s = (lo - c) / scale, (hi - c) / scale        # work centred and in O(1) numbers
    r, half = cyl.radius / scale, cyl.length / 2 / scale
    proj = np.eye(3) - np.outer(u, u)

    def closest_radius(slab: float) -> float:
        a_lo = float(np.sum(np.where(u > 0, lo_s, hi_s) * u))
        a_hi = float(np.sum(np.where(u > 0, hi_s, lo_s) * u))
        if a_lo > slab or a_hi < -slab:
            return math.inf   # the box misses the slab of the (shrunken) cylinder altogether
        start = np.clip(np.zeros(3), lo_s, hi_s)
        # move the start into the slab along u to give SLSQP a feasible point
        a0 = float(start @ u)
        if abs(a0) > slab:
            start = np.clip(start - (a0 - math.copysign(slab, a0)) * u, lo_s, hi_s)
        res = minimize(lambda x: float(x @ proj @ x), start, jac=lambda x: 2 * proj @ x, method="SLSQP",
                       bounds=list(zip(lo_s, hi_s)),
                       constraints=[{"type": "ineq", "fun": lambda x: slab - x @ u, "jac": lambda x: -u},
                                    {"type": "ineq", "fun": lambda x: slab + x @ u, "jac": lambda x: u}],
                       options={"ftol": 1e-20, "maxiter": 200})
        x = np.clip(res.x, lo_s, hi_s)
        return float(math.sqrt(max(x @ proj @ x, 0.0)))

    def feasible(depth: float) -> bool:
        slab = half - depth
        return slab >= 0 and r - depth >= 0 and closest_radius(slab) <= r - depth

    if not feasible(0.0):
        return -1.0
    low, high = 0.0, min(r, half)
    for _ in range(60):
        mid = (low + high) / 2
        if feasible(mid):
            low = mid
        else:
            high = mid
    return low * scale


def body_overlap(a: Box | NotchedBeam, b: Box | NotchedBeam) -> float:
    """How deep two deformable bodies interpenetrate (m; <= 0: apart or touching): the largest,
    over pairs of their boxes (parts()), of the smallest overlap along an axis."""
    depth = -math.inf
    for lo_a, hi_a in a.parts():
        for lo_b, hi_b in b.parts():
            depth = max(depth, float(np.min(np.minimum(hi_a, hi_b) - np.maximum(lo_a, lo_b))))
    return depth


def rigid_penetration(shape: Cylinder | Plane, geometry: Box | NotchedBeam) -> float:
    """Deepest interpenetration (m) of a rigid shape and a body at rest in their initial positions."""
    worst = -math.inf
    for lo, hi in geometry.parts():
        if isinstance(shape, Plane):
            depth = _plane_penetration(shape, lo, hi)
        else:
            depth = _cylinder_penetration(shape, lo, hi)
        worst = max(worst, depth)
    return worst


# ---------------------------------------------------------------------------------------------
# Cross-checks
# ---------------------------------------------------------------------------------------------
def _nonzero(v) -> bool:
    return float(np.linalg.norm(np.asarray(v, float))) > 0.0


def _check_box_corners(key: str, lo, hi, problems: list, strict: bool = True) -> None:
    bad = [i for i in range(3) if (hi[i] <= lo[i] if strict else hi[i] < lo[i])]
    if bad:
        axes = ", ".join("xyz"[i] for i in bad)
        problems.append((f"{key}.max", f"got {list(hi)} with min {list(lo)}; expected max "
                                       f"{'>' if strict else '>='} min along {axes}"))


def _smallest_dimension(geometry: Box | NotchedBeam) -> tuple[float, str]:
    if isinstance(geometry, Box):
        ext = geometry.extent
        i = int(np.argmin(ext))
        return float(ext[i]), f"the box's extent along {'xyz'[i]}"
    dims = {"length": geometry.length, "width": geometry.width, "depth": geometry.depth,
            "ligament (depth - notch_depth)": geometry.depth - geometry.notch_depth}
    label = min(dims, key=dims.get)
    return float(dims[label]), f"the beam's {label}"


def _check_scene(scene: Scene) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    if scene.output.interval > scene.end_time:
        problems.append(("output.interval", f"got {scene.output.interval!r}; expected at most end_time "
                                            f"= {scene.end_time!r} s"))
    if len(set(scene.output.fields)) != len(scene.output.fields):
        problems.append(("output.fields", f"got {scene.output.fields!r}; expected each field once"))
    if scene.output.snapshots > 0 and not scene.output.fields:
        problems.append(("output.fields", f"got []; with snapshots = {scene.output.snapshots} expected "
                                          f"at least one of {', '.join(variables.SNAPSHOT_FIELDS)}"))
    for name, material in scene.materials.items():
        frac = material.fracture
        if frac is not None and frac.region is not None:
            _check_box_corners(f"materials.{name}.fracture.region", frac.region.min, frac.region.max, problems)

    for name, body in scene.bodies.items():
        key = f"bodies.{name}"
        if body.material not in scene.materials:
            problems.append((f"{key}.material", f"got {body.material!r}; expected one of the materials: "
                                                f"{', '.join(scene.materials)}"))
        geo = body.geometry
        if isinstance(geo, Box):
            _check_box_corners(f"{key}.geometry", geo.min, geo.max, problems)
            if any(p[0] == f"{key}.geometry.max" for p in problems):
                continue
        else:
            if geo.notch_depth >= geo.depth:
                problems.append((f"{key}.geometry.notch_depth", f"got {geo.notch_depth!r}; expected less than "
                                                                f"depth = {geo.depth!r} m"))
            if geo.notch_width >= geo.length:
                problems.append((f"{key}.geometry.notch_width", f"got {geo.notch_width!r}; expected less than "
                                                                f"length = {geo.length!r} m"))
            if any(p[0].startswith(f"{key}.geometry.") for p in problems):
                continue
        smallest, what = _smallest_dimension(geo)
        if body.mesh.h > smallest:
            problems.append((f"{key}.mesh.h", f"got {body.mesh.h!r}; expected at most {what} = {smallest!r} m"))
        if body.mesh.h_far < body.mesh.h:
            problems.append((f"{key}.mesh.h_far", f"got {body.mesh.h_far!r}; expected at least mesh.h = "
                                                  f"{body.mesh.h!r} m"))
        for i, fixed in enumerate(body.fixed):
            _check_box_corners(f"{key}.fixed[{i}]", fixed.min, fixed.max, problems, strict=False)
            if len(set(fixed.components)) != len(fixed.components):
                problems.append((f"{key}.fixed[{i}].components", f"got {fixed.components!r}; expected each "
                                                                 f"of x, y, z at most once"))

    for name, rigid in scene.rigid.items():
        shape = rigid.shape
        key = f"rigid.{name}.shape"
        if isinstance(shape, Cylinder) and not _nonzero(shape.axis):
            problems.append((f"{key}.axis", f"got {shape.axis!r}; expected a non-zero vector"))
            continue
        if isinstance(shape, Plane) and not _nonzero(shape.normal):
            problems.append((f"{key}.normal", f"got {shape.normal!r}; expected a non-zero vector"))
            continue
        for body_name, body in scene.bodies.items():
            if any(p[0].startswith(f"bodies.{body_name}.geometry") for p in problems):
                continue
            depth = rigid_penetration(shape, body.geometry)
            if depth > OVERLAP_TOLERANCE:
                problems.append((f"rigid.{name}", f"overlaps body {body_name!r} by {depth:.4g} m at t = 0; "
                                                  f"expected the shapes at most touching "
                                                  f"(tolerance {OVERLAP_TOLERANCE:g} m)"))

    intact = [n for n in scene.bodies if not any(p[0].startswith(f"bodies.{n}.geometry") for p in problems)]
    for i, first in enumerate(intact):
        for second in intact[i + 1:]:
            depth = body_overlap(scene.bodies[first].geometry, scene.bodies[second].geometry)
            if depth > OVERLAP_TOLERANCE:
                problems.append((f"bodies.{second}", f"overlaps body {first!r} by {depth:.4g} m at t = 0; expected "
                                                     f"deformable bodies at most touching (tolerance "
                                                     f"{OVERLAP_TOLERANCE:g} m)"))

    names = [g.name for g in scene.gauges]
    for i, gauge in enumerate(scene.gauges):
        key = f"gauges[{i}]"
        if names.count(gauge.name) > 1:
            problems.append((f"{key}.name", f"got {gauge.name!r}; expected a name used by one gauge only"))
        if not _nonzero(gauge.direction):
            problems.append((f"{key}.direction", f"got {gauge.direction!r}; expected a non-zero vector"))
        distances = {bn: body_distance(b.geometry, gauge.position) - b.mesh.h / 2
                     for bn, b in scene.bodies.items()
                     if not any(p[0].startswith(f"bodies.{bn}.geometry") for p in problems)}
        if distances and min(distances.values()) > 0:
            nearest = min(distances, key=distances.get)
            gap = distances[nearest] + scene.bodies[nearest].mesh.h / 2
            problems.append((f"{key}.position", f"got {gauge.position!r}, {gap:.4g} m from the nearest body "
                                                f"{nearest!r}; expected a point inside or on the surface of a "
                                                f"body (within mesh.h/2)"))
    if scene.symmetry:
        problems += _check_symmetry(scene)
    return problems


def _check_symmetry(scene: Scene) -> list[tuple[str, str]]:
    """With `symmetry`, everything the scene declares must be its own mirror image about each plane,
    and what is measured at one place (gauges) must lie in the modelled half (coordinate <= 0)."""
    problems: list[tuple[str, str]] = []
    planes = scene.symmetry
    if len(set(planes)) != len(planes):
        problems.append(("symmetry", f"got {planes!r}; expected each plane once"))
    unsupported = [p for p in planes if p not in SUPPORTED_SYMMETRY]
    if unsupported:
        problems.append(("symmetry", f"got {planes!r}; expected [] or {list(SUPPORTED_SYMMETRY)!r} (only the "
                                     f"mid-width plane y = 0 is supported, not {', '.join(unsupported)} = 0)"))
        return problems
    tol = SYMMETRY_TOLERANCE
    for axis_name in dict.fromkeys(planes):
        k = "xyz".index(axis_name)
        plane = f"{axis_name} = 0"
        expect = f"with symmetry: [{axis_name}]"

        def centred(key: str, lo, hi) -> None:
            if abs(lo[k] + hi[k]) > tol:
                problems.append((key, f"got min {list(lo)}, max {list(hi)}; {expect} expected a box symmetric "
                                      f"about {plane} (min {axis_name} = -max {axis_name})"))

        def in_plane(key: str, vector, what: str) -> None:
            v = np.asarray(vector, float)
            if abs(v[k]) > tol * max(1.0, float(np.linalg.norm(v))):
                problems.append((key, f"got {list(vector)!r}; {expect} expected {what} with a zero "
                                      f"{axis_name} component"))

        used = {b.material for b in scene.bodies.values()}
        for name, material in scene.materials.items():
            region = material.fracture.region if material.fracture is not None else None
            if region is not None and name in used:
                centred(f"materials.{name}.fracture.region", region.min, region.max)
        for name, body in scene.bodies.items():
            key = f"bodies.{name}"
            if isinstance(body.geometry, Box):   # the notched beam spans [-width/2, width/2] by definition
                centred(f"{key}.geometry", body.geometry.min, body.geometry.max)
            in_plane(f"{key}.velocity", body.velocity, "an initial velocity")
            for i, fixed in enumerate(body.fixed):
                centred(f"{key}.fixed[{i}]", fixed.min, fixed.max)
        for name, rigid in scene.rigid.items():
            key = f"rigid.{name}"
            shape = rigid.shape
            if isinstance(shape, Cylinder):
                axis = _unit(shape.axis) if _nonzero(shape.axis) else np.zeros(3)
                across = abs(axis[k]) <= tol
                along = abs(abs(axis[k]) - 1.0) <= tol
                if abs(shape.center[k]) > tol:
                    problems.append((f"{key}.shape.center", f"got {shape.center!r}; {expect} expected a centre "
                                                            f"on the plane {plane}"))
                if not (across or along):
                    problems.append((f"{key}.shape.axis", f"got {shape.axis!r}; {expect} expected an axis along "
                                                          f"{axis_name} or perpendicular to it"))
            else:
                in_plane(f"{key}.shape.normal", shape.normal, "a plane normal")
            if rigid.velocity is not None:
                in_plane(f"{key}.velocity", rigid.velocity, "a velocity")
        for i, gauge in enumerate(scene.gauges):
            if gauge.position[k] > tol:
                problems.append((f"gauges[{i}].position", f"got {gauge.position!r}; {expect} expected a point in "
                                                          f"the modelled half {axis_name} <= 0 (mirror the gauge: "
                                                          f"{axis_name} = {-gauge.position[k]!r})"))
    return problems


# ---------------------------------------------------------------------------------------------
# Size estimates
# ---------------------------------------------------------------------------------------------
def box_lattice(geometry: Box, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells per direction n_i = max(1, round(L_i / h)) and the resulting spacing L_i / n_i."""
    ext = geometry.extent
    n = np.maximum(1, np.round(ext / h)).astype(np.int64)
    return n, ext / n


def graded_spacing(mesh: Mesh, x_distance: np.ndarray) -> np.ndarray:
    """Target spacing at distance |x| from the notch plane, as the beam mesher grades it: h within
    refine_halfwidth, then rising by GRADING_SLOPE_ESTIMATE per metre until h_far."""
    transition = (mesh.h_far - mesh.h) / GRADING_SLOPE_ESTIMATE
    if transition <= 0:
        return np.full_like(np.asarray(x_distance, float), mesh.h)
    t = np.clip((np.abs(x_distance) - mesh.refine_halfwidth) / transition, 0.0, 1.0)
    return mesh.h + t * (mesh.h_far - mesh.h)


def _body_counts(body: Body, half: bool = False) -> tuple[int, int, float]:
    """Nodes, points and spacing of a body; half: of its part y <= 0 only (symmetry: [y])."""
    geo = body.geometry
    if isinstance(geo, Box):
        if half:
            geo = geo.model_copy(update={"max": [geo.max[0], 0.0, geo.max[2]]})
        n, spacing = box_lattice(geo, body.mesh.h)
        return int(np.prod(n + 1)), int(6 * np.prod(n)), float(spacing.max())
    if half:  # the half beam is a beam of half the width whose face y = 0 is a face like the others
        geo = geo.model_copy(update={"width": geo.width / 2})
    h = body.mesh.h
    xs = np.linspace(-geo.length / 2, geo.length / 2, 4001)
    spacing = graded_spacing(body.mesh, xs)
    along = lambda f: float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(xs)))   # trapezoid rule in x
    slot_volume = geo.notch_width * geo.notch_depth * geo.width
    volume_term = geo.width * geo.depth * along(spacing ** -3.0) - slot_volume / h ** 3
    end_faces = 2 * geo.width * geo.depth / float(spacing[-1]) ** 2
    notch_faces = (2 * geo.notch_depth - geo.notch_width) * geo.width / h ** 2
    surface_term = 2 * (geo.width + geo.depth) * along(spacing ** -2.0) + end_faces + notch_faces
    nodes = NODES_PER_VOLUME_UNIT * volume_term + NODES_PER_SURFACE_UNIT * surface_term
    points = POINTS_PER_VOLUME_UNIT * volume_term + POINTS_PER_SURFACE_UNIT * surface_term
    return max(4, int(round(nodes))), max(1, int(round(points))), float(h)


def _snapshot_values_per_point(fields: Iterable[str]) -> int:
    per_dim = {"snapshot_time": 1, "point": 1, "xyz": 3, "xyz2": 3}
    total = 0
    for f in fields:
        dims = variables.SNAPSHOT_FIELDS[f].dims
        total += int(np.prod([per_dim[d] for d in dims]))
    return total


def estimate_sizes(scene: Scene) -> dict:
    """Nodes, points, time step, steps, memory (bytes) and single-thread runtime (s) the scene implies.

    Counts: exact lattice counts for boxes; for the notched beam, a fit in the integrals of 1/h^3 over
    the volume and 1/h^2 over the surface (constants above). time_step = cfl * min over bodies of
    (spacing / P-wave speed). Memory: per point a support of CANDIDATE_NODES_PER_POINT entries of
    BYTES_PER_SUPPORT_ENTRY plus BYTES_PER_POINT_STATE, per node BYTES_PER_NODE_STATE, plus the
    snapshots held until written. Runtime: SECONDS_PER_POINT_STEP per point and step.
    """
    n_nodes = n_points = 0
    dt = math.inf
    for body in scene.bodies.values():
        nodes, points, h = _body_counts(body, half="y" in scene.symmetry)
        n_nodes += nodes
        n_points += points
        dt = min(dt, scene.cfl * h / scene.materials[body.material].p_wave_speed)
    n_steps = max(1, math.ceil(scene.end_time / dt))
    per_point = CANDIDATE_NODES_PER_POINT * BYTES_PER_SUPPORT_ENTRY + BYTES_PER_POINT_STATE
    n_samples = math.floor(scene.end_time / scene.output.interval) + 1
    series = n_samples * (16 + 10 * max(1, len(scene.rigid)) + len(scene.gauges)) * 8
    snapshots = scene.output.snapshots * n_points * _snapshot_values_per_point(scene.output.fields) * 8
    memory = n_points * per_point + n_nodes * BYTES_PER_NODE_STATE + series + snapshots
    return {
        "n_nodes": int(n_nodes),
        "n_points": int(n_points),
        "time_step": float(dt),
        "n_steps": int(n_steps),
        "memory_bytes": int(memory),
        "runtime_s": float(n_points * n_steps * SECONDS_PER_POINT_STEP),
    }


# ---------------------------------------------------------------------------------------------
# Reference documentation, generated from the models
# ---------------------------------------------------------------------------------------------
def _type_label(annotation: Any) -> str:
    import typing
    annotation = _strip(annotation)
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return " or ".join(repr(a) for a in typing.get_args(annotation))
    if origin is list:
        inner = _strip(typing.get_args(annotation)[0])
        if inner is float:
            return "[number, number, number]"
        return f"list of {_type_label(inner)}"
    if origin is dict:
        return f"mapping name -> {_type_label(typing.get_args(annotation)[1])}"
    if origin in (Union, getattr(__import__('types'), 'UnionType')):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        label = " or ".join(_type_label(a) for a in args)
        return label + (" or null" if len(args) < len(typing.get_args(annotation)) else "")
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation.__name__
    return {float: "number", int: "integer", str: "string", bool: "boolean"}.get(annotation,
                                                                                getattr(annotation, "__name__", str(annotation)))


def _default_label(field: Any) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        return "see below"
    default = field.default
    if isinstance(default, BaseModel):
        return "see below"
    return "`" + yaml.safe_dump(default, default_flow_style=True).strip().removesuffix("...").strip() + "`"


def _walk_models() -> list[tuple[str, type[BaseModel]]]:
    """(key prefix, model) for every model reachable from Scene, in reading order."""
    order = [("", Scene), ("lme", Lme), ("contact", Contact), ("materials.NAME", Material),
             ("materials.NAME.fracture", Fracture), ("materials.NAME.fracture.region", Region),
             ("bodies.NAME", Body), ("bodies.NAME.geometry (type: box)", Box),
             ("bodies.NAME.geometry (type: notched_beam)", NotchedBeam), ("bodies.NAME.mesh", Mesh),
             ("bodies.NAME.fixed[i]", FixedBox), ("rigid.NAME", Rigid),
             ("rigid.NAME.shape (type: cylinder)", Cylinder), ("rigid.NAME.shape (type: plane)", Plane),
             ("gauges[i]", Gauge), ("output", Output)]
    return order


def reference_markdown() -> str:
    """docs/scene-reference.md: every key, its type, unit, default and meaning, from the models."""
    out = ["# Scene reference", "",
           "Generated from `src/otmfrac/scene.py` by `python -m otmfrac.scene > docs/scene-reference.md`",
           "(do not edit by hand). Units are SI and given in parentheses in each description; (1) means",
           "dimensionless. Unknown keys are errors. NAME stands for a name of your choice (letters, digits,",
           "`_`, `-`, `.`; starting with a letter or digit).", ""]
    for prefix, model in _walk_models():
        out += [f"## `{prefix or '(top level)'}`", "", (model.__doc__ or "").strip().splitlines()[0], "",
                "| key | type | default | meaning |", "| --- | --- | --- | --- |"]
        for name, field in model.model_fields.items():
            out.append(f"| `{name}` | {_type_label(field.annotation)} | {_default_label(field)} | "
                       f"{field.description or ''} |")
        out.append("")
    out += ["## Checks beyond types", "",
            "- cfl in (0, 1]; poisson_ratio in (-1, 0.5); density, youngs_modulus, h, end_time, interval > 0;",
            "  0 < support_tolerance < 1; 0 <= resolve_strain < 0.1; every number finite and of magnitude at most "
            f"{MAGNITUDE_LIMIT:g}.",
            "- `output.interval` <= `end_time`; `output.fields` only registered snapshot fields, each once, and",
            "  at least one when `snapshots` > 0.",
            "- `bodies.NAME.material` names a key of `materials`; box `max` > `min` on every axis;",
            "  `notch_depth` < `depth`, `notch_width` < `length`.",
            "- `mesh.h` at most the body's smallest dimension (box: smallest extent; beam: the smallest of",
            "  length, width, depth and the ligament depth - notch_depth); `mesh.h_far` >= `mesh.h`.",
            "- `fixed[i]`: `max` >= `min`; components a subset of x, y, z; at discretisation time a fixed box",
            "  that holds no node is an error.",
            "- rigid cylinder: axis non-zero, radius and length > 0; plane: normal non-zero; mass > 0 when given.",
            "- A rigid body overlapping a deformable body, or two deformable bodies overlapping, at t = 0 by",
            f"  more than {OVERLAP_TOLERANCE:g} m is an error naming both (touching is allowed). Overlap is",
            "  computed analytically: the notched beam is",
            "  the union of three boxes (left of the slot, right of it, the ligament above it).",
            "- A rigid cylinder with its axis along y that touches a notched beam from below or above gives the",
            "  beam's mesh a row of nodes on the contact line (x = the centre's x, on the bottom or top face;",
            "  docs/mesh.md \"Contact lines\"). At discretisation time a line off its face (a roller past the",
            "  beam's end or under the slot) or nearer than half the local mesh size to an edge of the face is",
            "  an error naming the rigid body.",
            "- A gauge lies inside or on the surface of a body (within mesh.h/2), has a non-zero direction",
            "  and a unique name.",
            "- In the YAML file, a repeated key is an error.",
            "- `symmetry`: see \"Symmetry\" below.", "",
            "## Symmetry", "",
            "`symmetry: [y]` (extension, not in SPEC) models a scene that is its own mirror image about the",
            "mid-width plane y = 0 (SPEC's axes) by its half y <= 0; `[]` (the default) models it whole. Only y is",
            "supported: `[x]` or `[z]` are errors. Validation (before any computation, within "
            f"{SYMMETRY_TOLERANCE:g} m, or {SYMMETRY_TOLERANCE:g} relative for directions) requires:",
            "- every box body, fixed box and (used) fracture region with min y = -max y (the notched beam spans",
            "  [-width/2, width/2] by definition);",
            "- every body's initial velocity and every rigid velocity with zero y component;",
            "- every rigid cylinder centred on y = 0 with its axis along y or perpendicular to it; every rigid",
            "  plane with a normal of zero y component;",
            "- every gauge in the modelled half, y <= 0 (a gauge at y > 0 measures what its mirror image at -y does).",
            "",
            "The model: the bodies are discretised for y <= 0 only, with their nodes on y = 0 exactly (docs/mesh.md);",
            "those nodes have their y velocity held at zero (the `fixed` mechanism): LME shape functions have",
            "the weak Kronecker-delta property on the boundary of the nodes' convex hull, so the face y = 0 is",
            "interpolated by its own nodes alone and stays on the plane. Rigid bodies with a `mass` move with half",
            "of it (and half its weight) and feel no force along y (the mirror half's cancels it). The face y = 0",
            "is no contact surface between deformable bodies. Eigen-erosion needs nothing: its neighbourhood",
            "average is mass-weighted, and a ball cut by the plane averages the same symmetric field. A gauge",
            "at y = 0 lies on the half's boundary face, where only the face's nodes interpolate; the runner's",
            "mid-span tracer (midspan_deflection) is placed a quarter spacing off it, at y = -h/4.",
            "",
            "Results describe the full, mirrored model (`otmfrac.io.mirror_to_full`, rules in",
            "`otmfrac/variables.py`): energies, external work, n_failed, impact and reaction forces doubled;",
            "contact_force and body_contact_force doubled in x and z with y = 0; energy_error (a ratio), rigid",
            "positions and velocities, displacements, gauge strains, crack_tip_height and time_step unchanged;",
            "n_fragments is not recorded (a piece crossing the plane is one piece of the full model, a piece",
            "beside it two, which the half's count cannot tell apart).",
            "Snapshot fields and point_x0 hold the modelled points only. Global attributes: `symmetry` (\"y\"),",
            "`n_points` and `n_nodes` the modelled counts, `symmetry_plane_nodes` the nodes on y = 0, and",
            "`mirrored_n_points` = 2 n_points and `mirrored_n_nodes` = 2 n_nodes - symmetry_plane_nodes, the",
            "counts of the mirrored model. `otmfrac check` estimates the modelled half.", "",
            "## Overrides", "",
            "`--set KEY=VALUE` (or `load_scene(path, overrides=[...])`): KEY is a dotted path",
            "(`bodies.beam.mesh.h`), VALUE is parsed as YAML (`[0, 0, -3.83]`, `null`, `1.0e-3`). Missing",
            "mappings along the path are created, so keys the schema allows can be added (`rigid.hammer.mass=120`);",
            "a path through a value that is not a mapping (including lists) is an error.", "",
            "## Derived values", "",
            f"- `output.interval` omitted: end_time / {DEFAULT_SAMPLES}. `mesh.h_far` omitted: `mesh.h`.",
            "- `fracture.epsilon` null: `epsilon_over_h` times the `mesh.h` of the body using the material.",
            f"- `gravity: true`: {GRAVITY_ACCELERATION} m/s^2 along -z.",
            "- `contact.penalty` (extension, not in SPEC): the penalty spring between a rigid body and a node",
            "  a is penalty * m_a / dt^2, a dimensionless fraction of the stiffest spring the explicit step",
            f"  tolerates; default {DEFAULT_CONTACT_PENALTY}.",
            "- Between deformable bodies (two or more in `bodies`): a surface node that has crossed a",
            "  boundary triangle of another body is pushed out with the spring penalty * m_a m_t / ((m_a + m_t) dt^2),",
            "  m_t the triangle's mass at the contact point (docs/contact.md). Bodies may touch at t = 0, not overlap.",
            "- `contact.damping_ratio` zeta (extension): a dashpot 2 zeta sqrt(k m) along the normal beside each",
            "  spring (m the node's mass, or the reduced mass against a face), acting on the relative normal",
            "  velocity and never pulling; 0 (default) is elastic contact. Its work is the result variable",
            "  `contact_dissipation` and enters the energy balance (docs/contact.md \"Damping\").", "",
            "## Size estimates (`otmfrac check`)", "",
            "- Boxes: exact lattice counts, (n_x+1)(n_y+1)(n_z+1) nodes and 6 n_x n_y n_z points,",
            "  n_i = max(1, round(L_i / h)).",
            "- Notched beam: with h(x) = h within refine_halfwidth of x = 0, rising by "
            f"{GRADING_SLOPE_ESTIMATE} m/m to h_far",
            "  (the mesher's grading), I_V = integral of dV / h^3 over the volume and I_S = integral of",
            f"  dA / h^2 over the surface: nodes = {NODES_PER_VOLUME_UNIT} I_V + {NODES_PER_SURFACE_UNIT} I_S, "
            f"points = {POINTS_PER_VOLUME_UNIT} I_V + {POINTS_PER_SURFACE_UNIT} I_S,",
            "  a least-squares fit to the gmsh meshes tabulated in docs/mesh.md (within 4 % of each).",
            "- time_step = cfl * min over bodies of spacing / c, c = sqrt(E (1 - nu) / (rho (1 + nu) (1 - 2 nu))).",
            f"- memory_bytes: per point {CANDIDATE_NODES_PER_POINT} support entries of {BYTES_PER_SUPPORT_ENTRY}"
            f" bytes (int32 index + value and gradient as doubles) and {BYTES_PER_POINT_STATE} bytes of state;",
            f"  per node {BYTES_PER_NODE_STATE} bytes; plus the time series and the snapshots held in memory.",
            f"- runtime_s: {SECONDS_PER_POINT_STEP:g} s per point per step on one thread: an order of",
            "  magnitude, not a promise.", ""]
    return "\n".join(out)


if __name__ == "__main__":
    print(reference_markdown(), end="")
