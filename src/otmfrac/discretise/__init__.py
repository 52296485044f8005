"""Turning a scene body into nodes and material points (see base.Discretisation)."""
from __future__ import annotations

from typing import Any, Iterable

import numpy as np

from ..errors import SceneError
from .base import Discretisation
from .box import discretise_box

__all__ = ["Discretisation", "discretise", "discretise_box", "fixed_flags"]

_COMPONENT_BITS = {"x": 1, "y": 2, "z": 4}


def discretise(body: Any, cache_dir: Any = None, symmetry: Iterable[str] = (),
               contact_lines: Iterable[Any] = ()) -> Discretisation:
    """The discretisation of a scene Body, chosen by its geometry type.

    symmetry: the scene's mirror planes; ["y"] discretises only the half y <= 0 (nodes on y = 0 exactly).
    contact_lines: notched_beam.ContactLine objects for a notched beam (the mesh gets nodes on each);
    a box's lattice has its own node planes and takes none.
    """
    symmetry = list(symmetry)
    if any(plane != "y" for plane in symmetry):
        raise SceneError(f"symmetry: got {symmetry!r}; expected [] or ['y']", key="symmetry")
    half = "y" in symmetry
    kind = getattr(body.geometry, "type", None)
    contact_lines = list(contact_lines)
    if kind == "box":
        if contact_lines:
            raise SceneError(f"contact lines {contact_lines!r} for a box body: expected none (only the notched "
                             f"beam's mesh places nodes on lines)")
        return discretise_box(body.geometry, body.mesh, half=half)
    if kind == "notched_beam":
        from .notched_beam import mesh_notched_beam  # gmsh is heavy: only load it when needed
        return mesh_notched_beam(body.geometry, body.mesh, cache_dir=cache_dir, half=half,
                                 contact_lines=contact_lines)
    raise SceneError(f"geometry.type: got {kind!r}; expected 'box' or 'notched_beam'")


def fixed_flags(node_x: np.ndarray, fixed: Iterable[Any], key: str = "fixed") -> np.ndarray:
    """Per-node held components as bits (bit0 x, bit1 y, bit2 z) from boxes with min, max, components.

    A node on a box's face counts as inside (so a box of zero thickness selects a plane of nodes).
    A box that holds no node is an error: it is almost always a typo in the coordinates.
    """
    node_x = np.asarray(node_x, dtype=float).reshape(-1, 3)
    flags = np.zeros(len(node_x), dtype=np.uint8)
    for i, box in enumerate(fixed):
        lo = np.asarray(box.min, dtype=float)
        hi = np.asarray(box.max, dtype=float)
        # a relative slack of 1e-9 of the box span absorbs lattice rounding at the faces
        slack = 1e-9 * max(float(np.max(np.abs(np.concatenate([lo, hi])))), 1e-12)
        inside = np.all((node_x >= lo - slack) & (node_x <= hi + slack), axis=1)
        if not inside.any():
            raise SceneError(f"{key}[{i}]: the box min {list(lo)}, max {list(hi)} holds no node; "
                             f"expected a box containing at least one node of the body")
        bits = 0
        for component in box.components:
            bits |= _COMPONENT_BITS[component]
        flags[inside] |= np.uint8(bits)
    return flags
