"""What every discretiser hands to the kernel: nodes, material points and their sizes."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Discretisation:
    """Nodes and material points of one deformable body, as flat row-major arrays.

    node_x (N, 3) m, node_h (N,) m: nodal spacing around each node (sets beta = gamma / h^2);
    point_x (M, 3) m, point_volume (M,) m^3, point_h (M,) m: nodal spacing around each point
    (sets beta at the point and the critical time step). `cells` (M, 4) are the tetrahedra the
    points sit in (vertex indices into node_x), kept for VTK export and mesh quality.
    `blockers` are planar rectangles no shape-function support may cross (the notch faces):
    each row is (centre xyz, edge-1 half-vector xyz, edge-2 half-vector xyz).
    """

    node_x: np.ndarray
    node_h: np.ndarray
    point_x: np.ndarray
    point_volume: np.ndarray
    point_h: np.ndarray
    cells: np.ndarray
    blockers: np.ndarray = field(default_factory=lambda: np.zeros((0, 9)))
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.node_x = np.ascontiguousarray(self.node_x, dtype=np.float64).reshape(-1, 3)
        self.node_h = np.ascontiguousarray(self.node_h, dtype=np.float64).reshape(-1)
        self.point_x = np.ascontiguousarray(self.point_x, dtype=np.float64).reshape(-1, 3)
        self.point_volume = np.ascontiguousarray(self.point_volume, dtype=np.float64).reshape(-1)
        self.point_h = np.ascontiguousarray(self.point_h, dtype=np.float64).reshape(-1)
        self.cells = np.ascontiguousarray(self.cells, dtype=np.int64).reshape(-1, 4)
        self.blockers = np.ascontiguousarray(self.blockers, dtype=np.float64).reshape(-1, 9)

    @property
    def n_nodes(self) -> int:
        return len(self.node_x)

    @property
    def n_points(self) -> int:
        return len(self.point_x)
