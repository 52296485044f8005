"""An axis-aligned box as a regular lattice of Kuhn tetrahedra.

Each lattice cell is split into the six tetrahedra that share the cell's main diagonal (from its
lowest to its highest corner). Every cell is split the same way, so the faces of neighbouring cells
match and the triangulation is conforming. Material points sit at the tetrahedron centroids and
carry the tetrahedron volume (one sixth of the cell), so the volumes sum to the box exactly.
"""
from __future__ import annotations

from itertools import permutations
from typing import Any

import numpy as np

from .base import Discretisation


def _kuhn_corners() -> np.ndarray:
    """(6, 4, 3) corner offsets of the Kuhn tetrahedra of the unit cube, each positively oriented.

    The tetrahedron for the axis order (a, b, c) walks 0 -> e_a -> e_a + e_b -> (1, 1, 1).
    """
    tets = []
    for order in permutations(range(3)):
        corners = [np.zeros(3, dtype=np.int64)]
        for axis in order:
            step = corners[-1].copy()
            step[axis] = 1
            corners.append(step)
        corners = np.array(corners)
        edges = corners[1:] - corners[0]
        if np.linalg.det(edges.astype(float)) < 0:   # odd permutation: swap two vertices
            corners[[1, 2]] = corners[[2, 1]]
        tets.append(corners)
    return np.array(tets)


KUHN_CORNERS = _kuhn_corners()


def lattice_cells(extent: np.ndarray, h: float) -> np.ndarray:
    """Cells per direction: n_i = max(1, round(L_i / h))."""
    return np.maximum(1, np.round(np.asarray(extent, float) / h)).astype(np.int64)


def discretise_box(geometry: Any, mesh: Any, half: bool = False) -> Discretisation:
    """Nodes on the lattice corners, a material point per Kuhn tetrahedron.

    geometry: attributes min, max (m); mesh: attribute h (m). node_h = point_h = max(hx, hy, hz), the
    coarsest lattice spacing: beta = gamma / h^2 must give supports that reach the next node in the
    coarsest direction too, and the time step must be set by the same spacing the supports see.
    half: only the part y <= 0 of a box symmetric about y = 0 (the half model); its face y = 0 is a
    lattice plane.
    """
    lo = np.asarray(geometry.min, dtype=float)
    hi = np.asarray(geometry.max, dtype=float)
    if half:
        hi[1] = 0.0
    extent = hi - lo
    if np.any(extent <= 0):
        raise ValueError(f"box geometry: max {list(hi)} must exceed min {list(lo)} on every axis")
    if not mesh.h > 0:
        raise ValueError(f"box mesh.h: got {mesh.h!r}; expected a positive spacing")
    n = lattice_cells(extent, mesh.h)
    spacing = extent / n

    axes = [lo[i] + spacing[i] * np.arange(n[i] + 1) for i in range(3)]
    axes[0][-1], axes[1][-1], axes[2][-1] = hi   # exact far faces, free of rounding
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    node_x = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])

    stride = np.array([(n[1] + 1) * (n[2] + 1), n[2] + 1, 1], dtype=np.int64)
    ci, cj, ck = np.meshgrid(np.arange(n[0]), np.arange(n[1]), np.arange(n[2]), indexing="ij")
    base = (np.column_stack([ci.ravel(), cj.ravel(), ck.ravel()]) @ stride)            # (C,)
    offsets = KUHN_CORNERS @ stride                                                       # (6, 4)
    cells = (base[:, None, None] + offsets[None, :, :]).reshape(-1, 4)                   # (6C, 4)

    corners = node_x[cells]                                                               # (M, 4, 3)
    point_x = corners.mean(axis=1)
    edges = corners[:, 1:, :] - corners[:, :1, :]
    point_volume = np.linalg.det(edges) / 6.0

    h_lattice = float(spacing.max())
    return Discretisation(
        node_x=node_x,
        node_h=np.full(len(node_x), h_lattice),
        point_x=point_x,
        point_volume=point_volume,
        point_h=np.full(len(point_x), h_lattice),
        cells=cells,
        info={"n_nodes": len(node_x), "n_points": len(point_x), "cells_per_axis": n.tolist(),
              "spacing": spacing.tolist(), "h": h_lattice, "volume": float(np.prod(extent))},
    )
