"""The notched three-point-bend beam as OTM nodes and material points, meshed with gmsh.

The beam is an OpenCASCADE box with a through-width slot cut out of its bottom at mid-span
(the notch is a gap of width `notch_width`, not a seam). gmsh fills it with linear tetrahedra
under a size field that is `h` within `refine_halfwidth` of the notch plane x = 0 and grows
linearly with |x| to `h_far` over a transition distance (see `transition_distance`). The mesh
vertices become the OTM nodes, the tetrahedron centroids the material points, each carrying
its tetrahedron's volume. Contact lines (ContactLine: where a rigid cylinder across the width
touches the bottom or top face) are cut into the face, so that a row of nodes lies on each.
See docs/mesh.md for the choices and the resulting counts.

Meshes are cached as .npz files keyed by a hash of the parameters, the gmsh version and
MESH_FORMAT_VERSION, so a sweep that reuses a geometry meshes it once.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scene import DEFAULT_MESH_SPACING
from .base import Discretisation

# Bump whenever the arrays written to the cache change meaning or the meshing recipe changes,
# so stale cache files are never mistaken for current ones.
MESH_FORMAT_VERSION = 2  # 2: contact lines (all version-1 meshes lack them)

# dh/d|x| of the size field in the transition zone. 0.25 keeps neighbouring tetrahedra within
# about 25 % of each other in size, which the Delaunay mesher and optimiser handle without
# slivers; a steeper ramp saves few points (the far zone dominates the count anyway).
GRADING_SLOPE = 0.25

# Which gmsh quality measure goes into info["quality_min"] / info["quality_median"].
QUALITY_MEASURE = "minSICN"

_GEOMETRY_KEYS = ("length", "depth", "width", "notch_depth", "notch_width")
_MESH_KEYS = ("h", "h_far", "refine_halfwidth")
SPACINGS = ("edge", "volume")  # nodal_spacing's measures (scene key bodies.NAME.mesh.spacing)
# gmsh keeps one global state per process: two threads meshing at once would corrupt each other.
_GMSH_LOCK = threading.Lock()

_ARRAY_KEYS = ("node_x", "node_h", "point_x", "point_volume", "point_h", "cells", "blockers")

# A contact line closer than this fraction of the local target size to an edge of its face (or to
# another line) would leave a strip of slivers between them; on the edge itself it needs no line.
MIN_LINE_SEPARATION = 0.5


@dataclass(frozen=True)
class ContactLine:
    """A line across the width (along y) at x on the bottom (z = 0) or top (z = depth) face, where a
    rigid cylinder touches the beam at rest: the mesh gets a row of nodes on it.

    source names who asked for it in error messages (the runner passes "rigid.NAME.shape.center").
    """

    x: float
    face: str
    source: str = "contact line"


class ContactLineError(ValueError):
    """A contact line that is not on its face; `source` is the line's source (e.g. "rigid.support_left")."""

    def __init__(self, message: str, source: str):
        super().__init__(message)
        self.source = source


def transition_distance(h: float, h_far: float) -> float:
    """Distance (m) over which the target size ramps from h to h_far: (h_far - h) / GRADING_SLOPE."""
    return (h_far - h) / GRADING_SLOPE


def mesh_notched_beam(geometry: Any, mesh: Any, cache_dir: str | os.PathLike | None = None,
                      half: bool = False, contact_lines: Any = ()) -> Discretisation:
    """Discretise the notched beam for OTM.

    geometry: any object with attributes length, depth, width, notch_depth, notch_width (m).
    mesh: any object with attributes h, h_far, refine_halfwidth (m); an optional attribute
    `transition` (m) overrides the ramp length from h to h_far (default transition_distance()), and an
    optional `spacing`, "edge" or "volume", picks the nodal spacing node_h (see nodal_spacing).
    cache_dir: where meshes are cached; default $OTMFRAC_CACHE, else ~/.cache/otmfrac/meshes.
    half: mesh only y <= 0 (the symmetric half model): the mid-width plane y = 0 is then a face of
    the mesh and its vertices lie on it exactly (y == 0.0), where the symmetry condition holds them.
    contact_lines: ContactLine objects (or anything with x, face, source); each is cut into its face
    across the whole (modelled) width, so mesh vertices lie on it (validated by check_contact_lines).

    Returns a Discretisation whose info holds n_nodes, n_points, quality_min, quality_median
    (gmsh minSICN, 1 for a regular tetrahedron, <= 0 for an inverted one), quality_measure,
    gamma_min, gamma_median, volume, h, h_far, refine_halfwidth, transition, spacing, mesh_seconds,
    cache_hit, cache_file, gmsh_version, and contact_lines (face, x and the number of vertices on each).
    """
    params = _validated_parameters(geometry, mesh)
    if half:
        params["half_y"] = 1.0  # only then: the full meshes keep their cache keys
    lines = check_contact_lines(params, contact_lines)
    if _validated_spacing(mesh) == "volume":
        params["volume_spacing"] = 1.0  # only then: the edge-spacing meshes keep their cache keys
    import gmsh  # deferred: importing gmsh loads a large shared library

    gmsh_version = gmsh.__version__
    key = _cache_key(params, gmsh_version, lines)
    path = _cache_path(cache_dir, key)

    cached = _load_cache(path, key)
    if cached is not None:
        cached.info["spacing"] = "volume" if params.get("volume_spacing") else "edge"  # files written before the key
        cached.info["cache_hit"] = True
        cached.info["cache_file"] = str(path)
        return cached

    start = time.perf_counter()
    with _GMSH_LOCK:
        node_x, cells, quality = _run_gmsh(params, lines)
    disc = _assemble(params, node_x, cells, lines)
    disc.info.update(quality)
    disc.info["mesh_seconds"] = time.perf_counter() - start
    disc.info["gmsh_version"] = gmsh_version
    _write_cache(path, key, disc)
    disc.info["cache_hit"] = False
    disc.info["cache_file"] = str(path)
    return disc


# ---------------------------------------------------------------------------------------------
# parameters

def _read_positive_float(obj: Any, name: str, group: str) -> float:
    if not hasattr(obj, name):
        raise ValueError(f"{group}.{name} is missing: expected a length in metres")
    raw = getattr(obj, name)
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise ValueError(f"{group}.{name} = {raw!r}: expected a number (m)") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{group}.{name} = {raw!r}: expected a finite length > 0 (m)")
    return value


def _validated_spacing(mesh: Any) -> str:
    spacing = getattr(mesh, "spacing", DEFAULT_MESH_SPACING)
    if spacing not in SPACINGS:
        raise ValueError(f"mesh.spacing = {spacing!r}: expected one of {', '.join(map(repr, SPACINGS))}")
    return spacing


def _validated_parameters(geometry: Any, mesh: Any) -> dict[str, float]:
    p = {k: _read_positive_float(geometry, k, "geometry") for k in _GEOMETRY_KEYS}
    p.update({k: _read_positive_float(mesh, k, "mesh") for k in ("h", "h_far")})

    if not hasattr(mesh, "refine_halfwidth"):
        raise ValueError("mesh.refine_halfwidth is missing: expected a length >= 0 (m)")
    raw = mesh.refine_halfwidth
    try:
        p["refine_halfwidth"] = float(raw)
    except (TypeError, ValueError):
        raise ValueError(f"mesh.refine_halfwidth = {raw!r}: expected a number (m)") from None
    if not math.isfinite(p["refine_halfwidth"]) or p["refine_halfwidth"] < 0.0:
        raise ValueError(f"mesh.refine_halfwidth = {raw!r}: expected a finite length >= 0 (m)")

    if p["notch_depth"] >= p["depth"]:
        raise ValueError(f"geometry.notch_depth = {p['notch_depth']!r}: expected less than "
                         f"geometry.depth = {p['depth']!r}")
    if p["notch_width"] >= p["length"]:
        raise ValueError(f"geometry.notch_width = {p['notch_width']!r}: expected less than "
                         f"geometry.length = {p['length']!r}")
    if p["h_far"] < p["h"]:
        raise ValueError(f"mesh.h_far = {p['h_far']!r}: expected >= mesh.h = {p['h']!r}")

    transition = getattr(mesh, "transition", None)
    if transition is None:
        p["transition"] = transition_distance(p["h"], p["h_far"])
    else:
        try:
            p["transition"] = float(transition)
        except (TypeError, ValueError):
            raise ValueError(f"mesh.transition = {transition!r}: expected a number (m)") from None
        if not math.isfinite(p["transition"]) or p["transition"] < 0.0:
            raise ValueError(f"mesh.transition = {transition!r}: expected a finite length >= 0 (m)")
    return p


def target_size(p: dict[str, float], x: float) -> float:
    """The size field (m) at x: the formula of _set_size_field (docs/mesh.md "Size field")."""
    h, h_far, r, t = p["h"], p["h_far"], p["refine_halfwidth"], p["transition"]
    if abs(x) <= r or h_far == h:
        return h
    return h_far if t == 0.0 else h + (h_far - h) * min(1.0, (abs(x) - r) / t)


def check_contact_lines(params: Any, lines: Any, body: str = "the beam") -> list[tuple[str, float]]:
    """The distinct lines as sorted (face, x) pairs, after checking each lies on its face.

    params: the validated parameters (_validated_parameters), or a (geometry, mesh) pair of objects;
    body: how the messages name the beam (the runner passes "bodies.NAME").
    Raises ContactLineError (a ValueError) naming the line's source, its x and the face's extent
    when a line is off its face, not a number, on an unknown face, or so near an edge of the face
    or another line (< MIN_LINE_SEPARATION of the local size) that slivers would fill the strip
    between; a line on an edge of the face is dropped (the edge carries vertices already).
    """
    if isinstance(params, tuple):
        params = _validated_parameters(*params)
    L, w = params["length"], params["notch_width"]
    # the x-intervals each face covers: the slot interrupts the bottom face only
    faces = {"bottom": [(-L / 2, -w / 2), (w / 2, L / 2)], "top": [(-L / 2, L / 2)]}
    on_edge = 1e-12 * L
    kept: dict[tuple[str, float], str] = {}
    for line in lines:
        source = str(getattr(line, "source", "contact line"))
        face = getattr(line, "face", None)
        if face not in faces:
            raise ContactLineError(f"{source}: contact line face {face!r}: expected 'bottom' or 'top'", source)
        try:
            x = float(line.x)
        except (TypeError, ValueError, AttributeError):
            raise ContactLineError(f"{source}: contact line x = {getattr(line, 'x', None)!r}: expected a number (m)",
                                   source) from None
        extent = " or ".join(f"[{lo:g}, {hi:g}]" for lo, hi in faces[face])
        interval = next(((lo, hi) for lo, hi in faces[face] if lo - on_edge <= x <= hi + on_edge), None)
        if interval is None:  # also NaN and infinities, which compare false
            raise ContactLineError(
                f"{source}: the contact line at x = {x:g} m is off the {face} face of {body}; expected x in "
                f"{extent} m (a cylinder touching the beam's edge or the slot there has no face to rest on)",
                source)
        margin = MIN_LINE_SEPARATION * target_size(params, x)
        to_edge = min(abs(x - interval[0]), abs(x - interval[1]))
        if to_edge <= on_edge:
            continue
        if to_edge < margin:
            raise ContactLineError(
                f"{source}: the contact line at x = {x:g} m is {to_edge * 1e3:.3g} mm from an edge of the "
                f"{face} face of {body} ({extent} m); expected on the edge or at least {margin * 1e3:.3g} mm "
                f"({MIN_LINE_SEPARATION:g} of the local mesh size) from it", source)
        for (other_face, other_x), other_source in kept.items():
            if other_face == face and 0.0 < abs(other_x - x) < margin:
                raise ContactLineError(
                    f"{source}: the contact line at x = {x:g} m is {abs(other_x - x) * 1e3:.3g} mm from that of "
                    f"{other_source} on the {face} face of {body}; expected the same line or at least {margin * 1e3:.3g} mm "
                    f"apart ({MIN_LINE_SEPARATION:g} of the local mesh size)", source)
        kept.setdefault((face, x), source)
    return sorted(kept)


# ---------------------------------------------------------------------------------------------
# cache

def _cache_key(params: dict[str, float], gmsh_version: str, lines: list[tuple[str, float]] = ()) -> str:
    # repr of a float round-trips exactly, so equal parameters give equal keys and any change
    # in the last bit gives a new one.
    record = {k: repr(params[k]) for k in sorted(params)}
    if lines:
        record["contact_lines"] = [[face, repr(x)] for face, x in lines]
    record["gmsh"] = gmsh_version
    record["format"] = MESH_FORMAT_VERSION
    text = json.dumps(record, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _cache_path(cache_dir: str | os.PathLike | None, key: str) -> Path:
    if cache_dir is None:
        cache_dir = os.environ.get("OTMFRAC_CACHE") or Path.home() / ".cache" / "otmfrac" / "meshes"
    return Path(cache_dir) / f"notched_beam-{key}.npz"


def _load_cache(path: Path, key: str) -> Discretisation | None:
    """The cached discretisation, or None when the file is absent or fails any consistency check."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["key"]) != key:
                return None
            arrays = {k: np.array(data[k]) for k in _ARRAY_KEYS}
            info = json.loads(str(data["info"]))
    except Exception:  # truncated zip, missing member, bad JSON: all mean "regenerate"
        return None

    n = arrays["node_x"].shape[0] if arrays["node_x"].ndim == 2 else -1
    m = arrays["cells"].shape[0] if arrays["cells"].ndim == 2 else -1
    consistent = (
        n > 0 and m > 0
        and arrays["node_x"].shape == (n, 3) and arrays["node_h"].shape == (n,)
        and arrays["point_x"].shape == (m, 3) and arrays["point_volume"].shape == (m,)
        and arrays["point_h"].shape == (m,) and arrays["cells"].shape == (m, 4)
        and arrays["blockers"].ndim == 2 and arrays["blockers"].shape[1] == 9
        and all(np.all(np.isfinite(arrays[k])) for k in _ARRAY_KEYS if k != "cells")
        and arrays["cells"].min() >= 0 and arrays["cells"].max() < n
        and np.all(arrays["point_volume"] > 0.0) and np.all(arrays["node_h"] > 0.0)
        and isinstance(info, dict) and info.get("n_nodes") == n and info.get("n_points") == m
    )
    if not consistent:
        return None
    return Discretisation(**arrays, info=info)


def _write_cache(path: Path, key: str, disc: Discretisation) -> None:
    """Write atomically: a reader sees either no file or a complete one, even with parallel writers."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp.npz", dir=path.parent)
    except OSError:
        return  # an unwritable cache only costs a re-mesh next time
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, key=np.array(key), info=np.array(json.dumps(disc.info)),
                     **{k: getattr(disc, k) for k in _ARRAY_KEYS})
        os.replace(tmp, path)
    except OSError:
        pass
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


# ---------------------------------------------------------------------------------------------
# gmsh

def _run_gmsh(p: dict[str, float], lines: list[tuple[str, float]] = ()) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Mesh the beam; returns vertex coordinates (N, 3), tetrahedra (M, 4) as 0-based indices, quality."""
    import gmsh

    # Share a session the caller already opened (gmsh holds global state); otherwise own one
    # and always close it, also on errors, so a failed mesh leaves no half-initialised gmsh.
    owns_session = not gmsh.isInitialized()
    callers_model = None
    if owns_session:
        # interruptible=False: gmsh would otherwise install a SIGINT handler, which fails
        # outside the main thread (Snakemake, thread pools).
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    else:
        callers_model = gmsh.model.getCurrent()
    model_name = "otmfrac_notched_beam"
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 2)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add(model_name)
        _build_geometry(p, lines)
        _set_size_field(p)
        gmsh.option.setNumber("Mesh.ElementOrder", 1)
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)          # Delaunay
        gmsh.option.setNumber("Mesh.Optimize", 1)             # gmsh's own tetrahedral optimiser
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)       # then Netgen's, which removes slivers
        gmsh.option.setNumber("Mesh.OptimizeThreshold", 0.3)  # gamma below which tets are improved
        gmsh.model.mesh.generate(3)
        node_x, cells, elem_tags = _extract_tetrahedra()
        quality = _quality(elem_tags)
    except Exception as exc:
        raise RuntimeError(f"gmsh failed to mesh the notched beam {p}: {exc}") from exc
    finally:
        if owns_session:
            gmsh.finalize()
        else:
            try:
                gmsh.model.setCurrent(model_name)
                gmsh.model.remove()
                if callers_model:
                    gmsh.model.setCurrent(callers_model)
            except Exception:
                pass  # the model was never added; nothing of ours to clean up
    return node_x, cells, quality


def _build_geometry(p: dict[str, float], lines: list[tuple[str, float]] = ()) -> None:
    import gmsh

    occ = gmsh.model.occ
    L, B, D = p["length"], p["width"], p["depth"]
    a, w = p["notch_depth"], p["notch_width"]
    # the half model stops at the mid-width plane y = 0
    beam = occ.addBox(-L / 2, -B / 2, 0.0, L, B / 2 if p.get("half_y") else B, D)
    # The slot overshoots the beam at the bottom and both sides so the boolean cut has no
    # coincident faces to resolve; only its top (the notch tip, z = a) and its two flanks
    # (x = +-w/2) end up as faces of the beam.
    margin = 0.1 * min(B, D)
    slot = occ.addBox(-w / 2, -B / 2 - margin, -margin, w, B + 2 * margin, a + margin)
    occ.cut([(3, beam)], [(3, slot)])
    if lines:
        # Fragmenting the solid with segments lying on its faces splits each face along its segment:
        # the segment becomes a curve of the model, meshed first (at the size field's spacing), so
        # vertices lie on it exactly and the faces' triangles and the tetrahedra conform to it.
        y_lo, y_hi = -B / 2, (0.0 if p.get("half_y") else B / 2)
        segments = []
        for face, x in lines:
            z = 0.0 if face == "bottom" else D
            segments.append((1, occ.addLine(occ.addPoint(x, y_lo, z), occ.addPoint(x, y_hi, z))))
        occ.fragment(occ.getEntities(3), segments)
    occ.synchronize()
    volumes = gmsh.model.getEntities(3)
    if len(volumes) != 1:
        raise RuntimeError(f"expected one volume after cutting the slot, got {len(volumes)}")


def _set_size_field(p: dict[str, float]) -> None:
    import gmsh

    h, h_far, r, t = p["h"], p["h_far"], p["refine_halfwidth"], p["transition"]
    field = gmsh.model.mesh.field
    fid = field.add("MathEval")
    if h_far == h or t == 0.0:
        expr = repr(h) if h_far == h else f"({h!r}) + ({h_far - h!r})*(Fabs(x) > {r!r})"
    else:
        # linear ramp from h at |x| = r to h_far at |x| = r + t, clamped on both sides
        expr = f"({h!r}) + ({h_far - h!r})*Min(1, Max(0, (Fabs(x) - {r!r})/{t!r}))"
    field.setString(fid, "F", expr)
    field.setAsBackgroundMesh(fid)
    # The field alone decides the sizes: no sizes from geometry points, curvature or
    # interpolation from the boundary, which would otherwise coarsen or refine the interior.
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)


def _extract_tetrahedra() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import gmsh

    elem_types, elem_tags, elem_nodes = gmsh.model.mesh.getElements(3)
    tet_type = gmsh.model.mesh.getElementType("Tetrahedron", 1)
    if list(elem_types) != [tet_type]:
        raise RuntimeError(f"expected only linear tetrahedra, got element types {list(elem_types)}")
    tags = np.asarray(elem_tags[0], dtype=np.int64)
    conn_tags = np.asarray(elem_nodes[0], dtype=np.int64).reshape(-1, 4)

    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    node_tags = np.asarray(node_tags, dtype=np.int64)
    coords = np.asarray(coords, dtype=np.float64).reshape(-1, 3)

    # Keep only vertices some tetrahedron uses (gmsh may hold orphan geometry vertices)
    # and renumber them 0..N-1 in order of their gmsh tag.
    used = np.unique(conn_tags)
    lookup = np.full(node_tags.max() + 1, -1, dtype=np.int64)
    lookup[node_tags] = np.arange(len(node_tags))
    node_x = coords[lookup[used]]
    cells = np.searchsorted(used, conn_tags)
    return node_x, cells, tags


def _quality(elem_tags: np.ndarray) -> dict[str, float]:
    import gmsh

    sicn = np.asarray(gmsh.model.mesh.getElementQualities(elem_tags, "minSICN"))
    gamma = np.asarray(gmsh.model.mesh.getElementQualities(elem_tags, "gamma"))
    return {
        "quality_measure": "gmsh minSICN (scaled inverse condition number; 1 = regular tetrahedron)",
        "quality_min": float(sicn.min()),
        "quality_median": float(np.median(sicn)),
        "gamma_min": float(gamma.min()),
        "gamma_median": float(np.median(gamma)),
    }


# ---------------------------------------------------------------------------------------------
# nodes and material points

def _assemble(p: dict[str, float], node_x: np.ndarray, cells: np.ndarray,
              lines: list[tuple[str, float]] = ()) -> Discretisation:
    cells = np.array(cells, dtype=np.int64)
    if p.get("half_y"):
        # gmsh places the vertices of the face y = 0 within rounding of it; the symmetry condition
        # and the mirror image need them on it exactly.
        on_plane = np.abs(node_x[:, 1]) <= 1e-9 * p["width"]
        node_x = node_x.copy()
        node_x[on_plane, 1] = 0.0
        if np.any(node_x[:, 1] > 0.0):
            raise RuntimeError(f"the half beam has {int(np.sum(node_x[:, 1] > 0))} vertices at y > 0")
    corners = node_x[cells]                                   # (M, 4, 3)
    e1 = corners[:, 1] - corners[:, 0]
    e2 = corners[:, 2] - corners[:, 0]
    e3 = corners[:, 3] - corners[:, 0]
    signed = np.einsum("ij,ij->i", np.cross(e1, e2), e3) / 6.0
    flip = signed < 0.0
    # Swapping two vertices reverses the orientation; the kernel and VTK expect positive volumes.
    cells[flip, 1], cells[flip, 2] = cells[flip, 2].copy(), cells[flip, 1].copy()
    point_volume = np.abs(signed)
    if np.any(point_volume <= 0.0):
        raise RuntimeError(f"gmsh produced {int(np.sum(point_volume <= 0))} degenerate tetrahedra")

    node_h = nodal_spacing(node_x, cells, point_volume, "volume" if p.get("volume_spacing") else "edge")
    point_h = node_h[cells].mean(axis=1)
    point_x = corners.mean(axis=1)

    B, a = p["width"], p["notch_depth"]
    y_lo, y_hi = -B / 2, (0.0 if p.get("half_y") else B / 2)
    # One rectangle in the notch mid-plane covering the slot; it overshoots the side faces by h
    # so a support segment grazing a side face is still caught.
    blockers = np.array([[0.0, (y_lo + y_hi) / 2, a / 2, 0.0, (y_hi - y_lo) / 2 + p["h"], 0.0, 0.0, 0.0, a / 2]])

    info = {
        "n_nodes": int(len(node_x)),
        "n_points": int(len(cells)),
        "volume": float(point_volume.sum()),
        "h": p["h"],
        "h_far": p["h_far"],
        "refine_halfwidth": p["refine_halfwidth"],
        "transition": p["transition"],
        "spacing": "volume" if p.get("volume_spacing") else "edge",
    }
    if lines:
        info["contact_lines"] = []
        for face, x in lines:
            z = 0.0 if face == "bottom" else p["depth"]
            # gmsh puts a curve's vertices on its OCC segment to rounding; the count goes to info
            n_on = int(np.count_nonzero((np.abs(node_x[:, 0] - x) <= 1e-12 * p["length"])
                                        & (np.abs(node_x[:, 2] - z) <= 1e-12 * p["depth"])))
            if n_on < 2:
                raise RuntimeError(f"the contact line ({face}, x = {x!r}) got {n_on} mesh vertices; expected "
                                   f"a row across the width")
            info["contact_lines"].append({"face": face, "x": x, "nodes": n_on})
    return Discretisation(node_x=node_x, node_h=node_h, point_x=point_x, point_volume=point_volume,
                          point_h=point_h, cells=cells, blockers=blockers, info=info)


def nodal_spacing(node_x: np.ndarray, cells: np.ndarray, volume: np.ndarray, spacing: str) -> np.ndarray:
    """The nodal spacing h_p of a tetrahedral mesh, by `spacing` ("edge" or "volume").

    "edge": the mean length of the distinct edges at the node. "volume": (6 V)^(1/3), V the mean volume
    of the node's tetrahedra, the edge of a cube that six such tetrahedra fill. On the Kuhn lattice of
    box.py (six tetrahedra of a^3 / 6 per cube) that is the lattice spacing a, the h box.py gives, so
    gamma and the support tolerance mean the same on both kinds of mesh. The mean edge is 1.13 to 1.22
    times larger on gmsh meshes (a Delaunay mesh's edges are longer than its node spacing, and at a graded
    node they reach into coarser cells). A mean of the incident volumes, not their sum, keeps boundary
    nodes at their interior spacing.
    """
    if spacing == "edge":
        return _mean_edge_length(node_x, cells)
    if spacing != "volume":
        raise ValueError(f"spacing = {spacing!r}: expected one of {', '.join(map(repr, SPACINGS))}")
    n = len(node_x)
    total = np.bincount(cells.ravel(), weights=np.repeat(volume, cells.shape[1]), minlength=n)
    count = np.bincount(cells.ravel(), minlength=n)
    if np.any(count == 0):
        raise RuntimeError("a mesh node belongs to no tetrahedron")
    return np.cbrt(6.0 * total / count)


def _mean_edge_length(node_x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Mean length of the distinct mesh edges meeting at each node."""
    pairs = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
    edges = cells[:, pairs].reshape(-1, 2)
    edges = np.unique(np.sort(edges, axis=1), axis=0)         # each edge once, however many tets share it
    length = np.linalg.norm(node_x[edges[:, 0]] - node_x[edges[:, 1]], axis=1)
    n = len(node_x)
    total = np.bincount(edges[:, 0], weights=length, minlength=n) + np.bincount(edges[:, 1], weights=length, minlength=n)
    count = np.bincount(edges[:, 0], minlength=n) + np.bincount(edges[:, 1], minlength=n)
    if np.any(count == 0):
        raise RuntimeError("a mesh node belongs to no edge")
    return total / count
