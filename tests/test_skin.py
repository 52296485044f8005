"""The Verlet skin of the support lists is a cost parameter: results do not depend on it (issue 6).

The lists hold every node within a point's support radius plus the skin; the shape functions use only
the nodes inside the radius, so a wider skin only makes the lists longer and their rebuilds rarer.
Where a crack cuts supports, a point is solved again only when it lost a node inside its radius:
re-solving the others (which lost only skin pairs) is not idempotent to the bit (the warm start lambda h
differs from the converged multiplier by rounding), and the skin then showed in the last bits of
every field once the beam cracked. Compared with array_equal, not a tolerance.
"""
from __future__ import annotations

import numpy as np
import pytest

from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

from test_threads import _run  # noqa: E402  (the fracturing, contact-loaded bar)


def test_the_skin_does_not_change_a_fracturing_run(monkeypatch):
    runs = []
    for skin in (runner.SKIN_FRACTION, 4 * runner.SKIN_FRACTION):
        monkeypatch.setattr(runner, "SKIN_FRACTION", skin)
        runs.append(_run(core.get_max_threads()))
    thin, wide = runs
    assert 0 < thin["n_failed"] < thin["failed"].size // 2  # the crack cut supports
    assert thin["step"] == wide["step"]
    for key in ("node_x", "node_v", "point_F", "failed", "impulses", "rigid_x"):
        assert np.array_equal(thin[key], wide[key], equal_nan=True), key
