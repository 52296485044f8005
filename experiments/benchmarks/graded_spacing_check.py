"""Accuracy of the gmsh nodal spacing definitions on a graded tetrahedral mesh: the free-free period.

    python experiments/benchmarks/graded_spacing_check.py [--h 0.004] [--h-far 0.008]

The bar of tests/test_kernel_elastic.py's `_free_free_period` (25 x 25 x 200 mm, steel, nu = 0,
first longitudinal mode, exact period 2 L / c) is meshed with gmsh instead of the box lattice:
`h` within 20 mm of the mid-length plane z = L/2, growing linearly to `h_far` over 40 mm, the same
kind of size field and mesher settings as the notched beam. The same mesh is run with two
definitions of the nodal spacing h_p, which sets beta = gamma / h_p^2, the support radius and the
time step, both `notched_beam.nodal_spacing` (scene key `bodies.NAME.mesh.spacing`): "edge", the mean
length of the edges at each node, and "volume", (6 V)^(1/3) of the node's mean tetrahedron volume V
(lattice-consistent; docs/performance.md).
Prints per definition the period error against theory, the nonzero shape functions per point and the
first time step.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import otmfrac
from otmfrac import runner
from otmfrac.discretise.base import Discretisation
# The discretiser's two definitions (scene key bodies.NAME.mesh.spacing).
from otmfrac.discretise.notched_beam import nodal_spacing

ROOT = Path(__file__).resolve().parents[2]
L, A = 0.2, 0.025  # the test helper's bar
# Only to count the shape functions and read the first step of the same discretisation.
SUPPORT_SCENE = {"name": "support", "end_time": 1e-6, "cfl": 0.3,
                 "materials": {"steel": {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.0}},
                 "bodies": {"bar": {"material": "steel", "geometry": {"type": "box", "min": [0, 0, 0], "max": [A, A, L]},
                                    "mesh": {"h": 0.01}}}}


def mesh_graded_bar(h: float, h_far: float) -> tuple[np.ndarray, np.ndarray]:
    import gmsh
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("graded_bar")
        gmsh.model.occ.addBox(0.0, 0.0, 0.0, A, A, L)
        gmsh.model.occ.synchronize()
        fid = gmsh.model.mesh.field.add("MathEval")
        gmsh.model.mesh.field.setString(
            fid, "F", f"({h!r}) + ({h_far - h!r})*Min(1, Max(0, (Fabs(z - {L / 2!r}) - 0.02)/0.04))")
        gmsh.model.mesh.field.setAsBackgroundMesh(fid)
        for key in ("Mesh.MeshSizeFromPoints", "Mesh.MeshSizeFromCurvature", "Mesh.MeshSizeExtendFromBoundary"):
            gmsh.option.setNumber(key, 0)
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)
        gmsh.option.setNumber("Mesh.Optimize", 1)
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, _, conn = gmsh.model.mesh.getElements(3)
        conn = np.asarray(conn[0], dtype=np.int64).reshape(-1, 4)
        used = np.unique(conn)
        lookup = np.full(int(np.max(tags)) + 1, -1, dtype=np.int64)
        lookup[np.asarray(tags, dtype=np.int64)] = np.arange(len(tags))
        return np.asarray(coords).reshape(-1, 3)[lookup[used]], np.searchsorted(used, conn)
    finally:
        gmsh.finalize()


def discretisation(node_x: np.ndarray, cells: np.ndarray, node_h: np.ndarray) -> Discretisation:
    c = node_x[cells]
    signed = np.einsum("ij,ij->i", np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), c[:, 3] - c[:, 0]) / 6.0
    return Discretisation(node_x=node_x, node_h=node_h, point_x=c.mean(axis=1), point_volume=np.abs(signed),
                          point_h=node_h[cells].mean(axis=1), cells=cells, blockers=np.zeros((0, 9)), info={})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--h", type=float, default=0.004)
    ap.add_argument("--h-far", type=float, default=0.008)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    from test_kernel_elastic import _free_free_period

    node_x, cells = mesh_graded_bar(args.h, args.h_far)
    c = node_x[cells]
    volume = np.abs(np.einsum("ij,ij->i", np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), c[:, 3] - c[:, 0])) / 6.0
    print(f"graded bar: {len(node_x)} nodes, {len(cells)} points, h {args.h} -> h_far {args.h_far} m")
    original = runner.discretise
    for name in ("edge", "volume"):
        node_h = nodal_spacing(node_x, cells, volume, name)
        disc = discretisation(node_x, cells, node_h)
        runner.discretise = lambda body, disc=disc, **_: disc  # the helper's scene has a box body: use the gmsh bar
        try:
            period, exact = _free_free_period(args.h)
            model = runner.build_model(otmfrac.scene.scene_from_mapping(SUPPORT_SCENE))
            model.sim.initialise()
            support, dt = model.sim.mean_support_size(), model.sim.dt_next
        finally:
            runner.discretise = original
        print(f"  {name:6s}: min point_h {1e3 * disc.point_h.min():.3f} mm, period error {100 * (period / exact - 1):+.3f} %, "
              f"nonzero N {support:.1f}/point, first dt {dt:.3g} s")


if __name__ == "__main__":
    main()
