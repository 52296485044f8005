"""The box discretisation: a regular lattice split into Kuhn tetrahedra."""
from collections import Counter
from types import SimpleNamespace

import numpy as np
import pytest

from otmfrac.discretise import discretise, discretise_box, fixed_flags
from otmfrac.errors import SceneError
from otmfrac.scene import Body


def _box(lo, hi, h):
    return discretise_box(SimpleNamespace(min=lo, max=hi), SimpleNamespace(h=h))


@pytest.fixture(scope="module")
def disc():
    # unequal extents and a spacing that does not divide them evenly exercise the rounding of n_i
    return _box([-0.1, 0.0, 0.2], [0.13, 0.05, 0.27], 0.011)


def test_volumes_sum_to_box(disc):
    # the six Kuhn tetrahedra tile each cell exactly, so only rounding separates the sum from the
    # box volume: 1e-12 relative is ~1e4 ulps, ample for ~1e4 terms
    assert disc.point_volume.sum() == pytest.approx(0.23 * 0.05 * 0.07, rel=1e-12)
    assert np.all(disc.point_volume > 0)


def test_counts(disc):
    n = np.maximum(1, np.round(np.array([0.23, 0.05, 0.07]) / 0.011)).astype(int)
    # (n+1) nodes per axis and six tetrahedra per cell
    assert disc.n_nodes == np.prod(n + 1)
    assert disc.n_points == 6 * np.prod(n)
    cube = _box([0, 0, 0], [1, 1, 1], 0.25)
    assert cube.n_nodes == 5 ** 3 and cube.n_points == 6 * 4 ** 3


def test_centroids_inside_tetrahedra_and_box(disc):
    corners = disc.node_x[disc.cells]
    # barycentric coordinates of the point in its own tetrahedron: all must be 1/4 for a centroid,
    # checked to 1e-9 (well above rounding, far below any real misplacement)
    edges = corners[:, 1:, :] - corners[:, :1, :]
    lam = np.linalg.solve(np.transpose(edges, (0, 2, 1)), (disc.point_x - corners[:, 0, :])[..., None])[..., 0]
    assert np.allclose(lam, 0.25, atol=1e-9)
    lo, hi = np.array([-0.1, 0.0, 0.2]), np.array([0.13, 0.05, 0.27])
    assert np.all(disc.point_x > lo) and np.all(disc.point_x < hi)
    assert disc.node_x.min(axis=0) == pytest.approx(lo) and disc.node_x.max(axis=0) == pytest.approx(hi)


def test_kuhn_split_is_conforming(disc):
    # every triangular face is either on the boundary (one tetrahedron) or interior (exactly two)
    faces = Counter()
    for drop in range(4):
        tri = np.sort(np.delete(disc.cells, drop, axis=1), axis=1)
        faces.update(map(tuple, tri))
    counts = np.array(list(faces.values()))
    assert counts.max() == 2
    x = disc.node_x
    lo, hi = x.min(axis=0), x.max(axis=0)
    for face, count in faces.items():
        if count == 1:
            # a face seen once must lie in one of the six outer planes of the box
            p = x[list(face)]
            on = np.any(np.all(np.isclose(p, lo), axis=0) | np.all(np.isclose(p, hi), axis=0))
            assert on, f"face {face} is used once but is not on the boundary"


def test_spacing_is_coarsest_direction():
    # extents 0.1 and 0.03 with h = 0.02: 5 cells of 0.02 along x, 2 cells of 0.015 along z;
    # node_h must be the coarser 0.02 (the supports have to reach across the coarse direction)
    d = _box([0, 0, 0], [0.1, 0.1, 0.03], 0.02)
    assert np.allclose(d.node_h, 0.02) and np.allclose(d.point_h, 0.02)


def test_large_box_is_whole():
    # A box of 96,000 points (the paper's size), built by whole-array operations: the counts of a
    # lattice of 40 x 20 x 20 cells, every node used by some tetrahedron and none twice at one place,
    # and the volumes summing to the box's (96,000 terms of equal size: 1e-12 relative is ~1e4 ulps).
    # How long it takes (about 0.2 s) is not asserted: a pass/fail test does not time.
    d = _box([0, 0, 0], [0.2, 0.1, 0.1], 0.005)
    assert d.n_points == 6 * 40 * 20 * 20 and d.n_nodes == 41 * 21 * 21
    assert np.unique(d.cells).size == d.n_nodes
    assert np.unique(np.round(d.node_x / 0.005).astype(int), axis=0).shape[0] == d.n_nodes
    assert d.point_volume.sum() == pytest.approx(0.2 * 0.1 * 0.1, rel=1e-12)


def test_discretise_dispatch_and_fixed_flags():
    body = Body.model_validate({"material": "m", "geometry": {"type": "box", "min": [0, 0, 0], "max": [0.1, 0.02, 0.02]},
                                "mesh": {"h": 0.01},
                                "fixed": [{"min": [0, -1, -1], "max": [0, 1, 1], "components": ["x"]},
                                          {"min": [-1, -1, -1], "max": [0.011, 1, 1], "components": ["y", "z"]}]})
    d = discretise(body)
    flags = fixed_flags(d.node_x, body.fixed)
    at_x0 = np.isclose(d.node_x[:, 0], 0.0)
    at_x1 = np.isclose(d.node_x[:, 0], 0.01)
    # x = 0 plane: both boxes (bits x|y|z); x = 0.01: only the second (y|z); beyond: free
    assert np.all(flags[at_x0] == 0b111)
    assert np.all(flags[at_x1] == 0b110)
    assert np.all(flags[~(at_x0 | at_x1)] == 0)
    assert flags.dtype == np.uint8


def test_fixed_box_without_nodes_is_an_error():
    d = _box([0, 0, 0], [0.1, 0.1, 0.1], 0.05)
    box = SimpleNamespace(min=[0.01, 0.01, 0.01], max=[0.02, 0.02, 0.02], components=["x"])
    with pytest.raises(SceneError, match=r"bodies\.b\.fixed\[0\].*holds no node"):
        fixed_flags(d.node_x, [box], key="bodies.b.fixed")
