"""Space-filling-curve orderings of nodes and material points (cache locality of the kernel).

The kernel's gather and scatter loops run over points and read the nodes of each point's support
(and the reverse, node by node). When points that are close in space are also close in memory, and
so are their nodes, those reads hit the caches. A mesher's output order rarely gives that; sorting
nodes and points along a Morton (Z-order) or Hilbert curve does. The order changes no physics: the
kernel sums each node's and each point's contributions in a fixed order of its own lists, so results
differ from the unordered run only by the rounding of sums taken in another order.

Keys: coordinates are quantised to `bits` bits per axis over the bounding box of the array, with
one scale for all three axes (the curve keeps the aspect ratio), then interleaved with x as the most
significant bit of each level. Hilbert keys use Skilling's transform (J. Skilling, "Programming the
Hilbert curve", AIP Conf. Proc. 707, 381, 2004) to the transposed index before interleaving.
experiments/benchmarks/bench_step.cpp computes the same keys in C++.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .base import Discretisation

#: Bits per axis: 3 x 21 = 63 bits fit an unsigned 64-bit key. At 21 bits a 1 m bounding box is
#: resolved to 0.5 micrometre, far below any nodal spacing, so ties only occur for coincident points.
DEFAULT_BITS = 21
CURVES = ("hilbert", "morton")


def _check_positions(x: np.ndarray, key: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{key}: got an array of shape {x.shape}; expected (n, 3) positions")
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{key}: row {i} is {x[i].tolist()}; expected finite coordinates")
    return x


def _check_bits(bits: int) -> int:
    if not isinstance(bits, (int, np.integer)) or isinstance(bits, bool) or not 1 <= bits <= DEFAULT_BITS:
        raise ValueError(f"bits: got {bits!r}; expected an integer from 1 to {DEFAULT_BITS}")
    return int(bits)


def quantise(x: np.ndarray, bits: int = DEFAULT_BITS) -> np.ndarray:
    """(n, 3) uint64 grid coordinates in [0, 2^bits - 1] over the bounding box of x (one scale)."""
    x = _check_positions(x, "positions")
    bits = _check_bits(bits)
    if len(x) == 0:
        return np.zeros((0, 3), dtype=np.uint64)
    lo = x.min(axis=0)
    span = float((x.max(axis=0) - lo).max())
    top = (1 << bits) - 1
    scale = top / span if span > 0 else 0.0
    q = np.floor((x - lo) * scale)
    return np.clip(q, 0, top).astype(np.uint64)


def _spread3(v: np.ndarray) -> np.ndarray:
    """Bit i of v (21 bits) moved to bit 3i."""
    x = v.astype(np.uint64) & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def _interleave(q: np.ndarray) -> np.ndarray:
    return (_spread3(q[:, 0]) << np.uint64(2)) | (_spread3(q[:, 1]) << np.uint64(1)) | _spread3(q[:, 2])


def morton_keys(x: np.ndarray, bits: int = DEFAULT_BITS) -> np.ndarray:
    """Z-order keys (uint64) of positions x (n, 3)."""
    return _interleave(quantise(x, bits))


def hilbert_keys_from_grid(q: np.ndarray, bits: int = DEFAULT_BITS) -> np.ndarray:
    """Hilbert keys (uint64) of integer grid coordinates q (n, 3), each in [0, 2^bits)."""
    bits = _check_bits(bits)
    X = np.array(q, dtype=np.uint64).reshape(-1, 3).copy()
    if len(X) and int(X.max()) >= (1 << bits):
        raise ValueError(f"grid coordinates: largest is {int(X.max())}; expected below 2^bits = {1 << bits}")
    zero = np.uint64(0)
    Q = 1 << (bits - 1)
    # Undo the excess work of the Gray code, level by level from the top (Skilling's "inverse undo").
    while Q > 1:
        P = np.uint64(Q - 1)
        q_bit = np.uint64(Q)
        for i in range(3):
            hit = (X[:, i] & q_bit) != zero
            t = np.where(hit, zero, (X[:, 0] ^ X[:, i]) & P)
            X[:, 0] ^= np.where(hit, P, t)
            if i:
                X[:, i] ^= t
        Q >>= 1
    # Gray encode.
    X[:, 1] ^= X[:, 0]
    X[:, 2] ^= X[:, 1]
    t = np.zeros(len(X), dtype=np.uint64)
    Q = 1 << (bits - 1)
    while Q > 1:
        t ^= np.where((X[:, 2] & np.uint64(Q)) != zero, np.uint64(Q - 1), zero)
        Q >>= 1
    X ^= t[:, None]
    return _interleave(X)


def hilbert_keys(x: np.ndarray, bits: int = DEFAULT_BITS) -> np.ndarray:
    """Hilbert-curve keys (uint64) of positions x (n, 3)."""
    return hilbert_keys_from_grid(quantise(x, bits), bits)


def curve_order(x: np.ndarray, curve: str = "hilbert", bits: int = DEFAULT_BITS) -> np.ndarray:
    """Permutation p (int64) that sorts x along the curve: x[p] is the ordered array.

    Stable: points with equal keys keep their input order, so the result is deterministic.
    """
    if curve not in CURVES:
        raise ValueError(f"curve: got {curve!r}; expected one of {', '.join(CURVES)}")
    keys = hilbert_keys(x, bits) if curve == "hilbert" else morton_keys(x, bits)
    return np.argsort(keys, kind="stable").astype(np.int64)


def inverse_permutation(p: np.ndarray) -> np.ndarray:
    """inv with inv[p[i]] = i: maps an old index to its new position."""
    p = np.asarray(p, dtype=np.int64)
    inv = np.empty_like(p)
    inv[p] = np.arange(len(p), dtype=np.int64)
    return inv


def order_discretisation(disc: Discretisation, curve: str = "hilbert",
                         return_permutations: bool = False):
    """A new Discretisation with nodes and points sorted along a space-filling curve.

    Nodes and points are ordered separately, each over its own bounding box (so a point and the
    nodes around it land at similar fractions of their arrays). Every per-node and per-point array
    is permuted consistently, `cells` is remapped to the new node indices (and follows its points),
    `blockers` are geometric and unchanged, and `info` gains "ordering": curve. The input is not
    modified. With return_permutations, returns (disc, node_perm, point_perm) where
    new.node_x == old.node_x[node_perm] and new.point_x == old.point_x[point_perm].
    """
    if not isinstance(disc, Discretisation):
        raise TypeError(f"disc: got {type(disc).__name__}; expected a Discretisation")
    node_perm = curve_order(disc.node_x, curve)
    point_perm = curve_order(disc.point_x, curve)
    node_new = inverse_permutation(node_perm)
    if len(disc.cells) not in (0, disc.n_points):
        raise ValueError(f"cells: got {len(disc.cells)} rows; expected one per material point "
                         f"({disc.n_points}) or none")
    cells = disc.cells[point_perm] if len(disc.cells) else disc.cells.copy()
    if cells.size and (cells.min() < 0 or cells.max() >= disc.n_nodes):
        raise ValueError(f"cells: node indices span {int(cells.min())}..{int(cells.max())}; expected "
                         f"0..{disc.n_nodes - 1}")
    info = dict(disc.info)
    info["ordering"] = curve
    ordered = dataclasses.replace(
        disc,
        node_x=disc.node_x[node_perm],
        node_h=disc.node_h[node_perm],
        point_x=disc.point_x[point_perm],
        point_volume=disc.point_volume[point_perm],
        point_h=disc.point_h[point_perm],
        cells=node_new[cells] if cells.size else cells.copy(),
        blockers=disc.blockers.copy(),
        info=info,
    )
    if return_permutations:
        return ordered, node_perm, point_perm
    return ordered
