"""Space-filling-curve orderings: key properties, consistent permutation of a Discretisation."""
from types import SimpleNamespace

import numpy as np
import pytest

from otmfrac.discretise import discretise_box
from otmfrac.discretise.base import Discretisation
from otmfrac.discretise.ordering import (curve_order, hilbert_keys, hilbert_keys_from_grid, inverse_permutation,
                                         morton_keys, order_discretisation, quantise)


def grid(n: int) -> np.ndarray:
    return np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)


def small_box(extent=(0.08, 0.04, 0.03)) -> Discretisation:
    geometry = SimpleNamespace(min=[0.0, 0.0, 0.0], max=list(extent))
    return discretise_box(geometry, SimpleNamespace(h=0.01))


def shuffled(disc: Discretisation, seed: int = 3) -> Discretisation:
    """The same box with nodes and points in random order (what an unordered mesher gives)."""
    rng = np.random.default_rng(seed)
    pn = rng.permutation(disc.n_nodes)
    pp = rng.permutation(disc.n_points)
    return Discretisation(node_x=disc.node_x[pn], node_h=disc.node_h[pn], point_x=disc.point_x[pp],
                          point_volume=disc.point_volume[pp], point_h=disc.point_h[pp],
                          cells=inverse_permutation(pn)[disc.cells[pp]], blockers=disc.blockers, info=dict(disc.info))


def test_morton_keys_interleave_with_x_most_significant():
    # Unit steps along x, y, z on a 1-bit grid set bits 2, 1, 0: exact integers, no tolerance.
    x = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=float)
    assert morton_keys(x, bits=1).tolist() == [0, 4, 2, 1, 7]


@pytest.mark.parametrize("bits", [3, 21])
def test_hilbert_curve_visits_a_cube_in_unit_steps(bits):
    # The defining property of the Hilbert curve: consecutive cells of a 2^k cube are face
    # neighbours (L1 distance exactly 1), and every cell is visited once. Morton order jumps.
    g = grid(8)
    keys = hilbert_keys_from_grid(g, bits)
    assert len(np.unique(keys)) == len(g)
    steps = np.abs(np.diff(g[np.argsort(keys)], axis=0)).sum(axis=1)
    assert steps.min() == 1 and steps.max() == 1
    if bits == 3:
        assert keys.min() == 0 and keys.max() == 511  # a bijection onto 0 .. 2^9 - 1
    morton_steps = np.abs(np.diff(g[np.argsort(morton_keys(g.astype(float), 3))], axis=0)).sum(axis=1)
    assert morton_steps.max() > 1


def test_quantise_uses_one_scale_and_the_full_range():
    # A 2 x 1 x 1 box: x spans the full 2^bits - 1, y and z half of it (one scale keeps the aspect).
    x = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 1.0]])
    q = quantise(x, bits=4)
    assert q.tolist() == [[0, 0, 0], [15, 7, 7]]


def test_curve_order_is_a_stable_permutation():
    rng = np.random.default_rng(0)
    x = rng.random((500, 3))
    x[10] = x[20]  # a tie: stable order keeps 10 before 20
    for curve in ("hilbert", "morton"):
        p = curve_order(x, curve)
        assert sorted(p.tolist()) == list(range(500))
        keys = hilbert_keys(x) if curve == "hilbert" else morton_keys(x)
        assert np.all(np.diff(keys[p].astype(np.float64)) >= 0)
        assert p.tolist().index(10) < p.tolist().index(20)


def test_order_discretisation_permutes_everything_consistently():
    original = shuffled(small_box())
    before = original.node_x.copy()
    ordered, pn, pp = order_discretisation(original, return_permutations=True)
    # The input is untouched.
    assert np.array_equal(original.node_x, before)
    # Arrays are the old ones permuted (exact copies: no tolerance).
    assert np.array_equal(ordered.node_x, original.node_x[pn])
    assert np.array_equal(ordered.point_x, original.point_x[pp])
    assert np.array_equal(ordered.point_volume, original.point_volume[pp])
    assert np.array_equal(ordered.point_h, original.point_h[pp])
    assert np.array_equal(ordered.node_h, original.node_h[pn])
    # Each point still sits in its tetrahedron: the remapped cells name the same corner positions,
    # whose centroid is the point (to rounding of the 4-term mean, 1e-15 m on a 0.08 m box).
    assert np.array_equal(ordered.node_x[ordered.cells], original.node_x[original.cells][pp])
    assert np.abs(ordered.node_x[ordered.cells].mean(axis=1) - ordered.point_x).max() < 1e-15
    assert ordered.info["ordering"] == "hilbert"
    assert np.array_equal(ordered.blockers, original.blockers)


def test_ordering_brings_a_points_nodes_close_in_memory():
    # Locality the kernel's loops see, on a shuffled 16 x 8 x 8-cell box (1377 nodes): the median
    # spread of node indices within one tetrahedron (shuffled ~n_nodes / 2, measured 849; Hilbert 30,
    # Morton 45, the lattice's own x-major order 91) and the median jump of the first corner between
    # consecutive points (shuffled 410, ordered 0: the six tetrahedra of a cell stay together). The
    # bounds (10x, and under the lattice order) leave room for a different but still local curve; a
    # broken permutation or key would not pass.
    lattice = small_box((0.16, 0.08, 0.08))
    original = shuffled(lattice)

    def spread(d: Discretisation) -> float:
        return float(np.median(d.cells.max(axis=1) - d.cells.min(axis=1)))

    def jump(d: Discretisation) -> float:
        return float(np.median(np.abs(np.diff(d.cells[:, 0]))))

    for curve in ("hilbert", "morton"):
        ordered = order_discretisation(original, curve=curve)
        assert spread(ordered) * 10 < spread(original)
        assert spread(ordered) < spread(lattice)
        assert jump(ordered) * 10 < jump(original)


def test_bad_input_names_the_key():
    disc = small_box()
    with pytest.raises(ValueError, match="curve: got 'peano'"):
        order_discretisation(disc, curve="peano")
    x = np.zeros((3, 3))
    x[1, 2] = np.nan
    with pytest.raises(ValueError, match="positions: row 1"):
        morton_keys(x)
    with pytest.raises(ValueError, match="bits: got 0"):
        morton_keys(np.zeros((2, 3)), bits=0)
    with pytest.raises(ValueError, match="expected \\(n, 3\\)"):
        hilbert_keys(np.zeros((4, 2)))
    with pytest.raises(TypeError, match="disc: got dict"):
        order_discretisation({})
    bad = small_box()
    bad.cells = bad.cells[:-1]
    with pytest.raises(ValueError, match="cells: got"):
        order_discretisation(bad)
