"""The Verlet skin of the support lists is a cost parameter: results do not depend on it (issue 6).

The lists hold every node within a point's support radius plus the skin; the shape functions use only
the nodes inside the radius, so a wider skin only makes the lists longer and their rebuilds rarer.
The crack is decided before the step's shape functions, so every point is solved once, on the
supports the crack left it (solving a point twice is not idempotent to the bit: the warm start lambda
h differs from the converged multiplier by rounding, and an earlier code that re-solved the points
beside a new cut showed the skin in the last bits of every field once the beam cracked). Compared with
array_equal, not a tolerance.
"""
from __future__ import annotations

import numpy as np
import pytest

from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

from test_threads import _run  # noqa: E402  (the fracturing, contact-loaded bar)


@pytest.mark.parametrize("resolve_strain", [0.0, None])
def test_the_skin_does_not_change_a_fracturing_run(monkeypatch, resolve_strain):
    # With the shape functions solved at every step (0) and kept between solves (None: the default;
    # the skin's other part, rebuilds at other times, is tests/test_kept_shape_functions.py's spin).
    runs = []
    for skin in (runner.SKIN_FRACTION, 4 * runner.SKIN_FRACTION):
        monkeypatch.setattr(runner, "SKIN_FRACTION", skin)
        runs.append(_run(core.get_max_threads(), resolve_strain=resolve_strain))
    thin, wide = runs
    assert 0 < thin["n_failed"] < thin["failed"].size // 2  # the crack cut supports
    assert thin["step"] == wide["step"]
    for key in ("node_x", "node_v", "point_F", "failed", "impulses", "rigid_x"):
        assert np.array_equal(thin[key], wide[key], equal_nan=True), key


def test_the_fused_pass_gives_the_bits_of_the_separate_passes(monkeypatch):
    # A step makes its shape functions and the nodal sums (mass, momentum, force, the crack's rows) in
    # one pass over the node parts (Simulation::shape_functions_and_nodal_sums); on a step whose lists
    # were just rebuilt there are no parts yet and the two separate passes run, as at initialise. With
    # no skin the lists are rebuilt at every step, so that run takes only the separate passes; with the
    # default skin nearly every step takes the fused one. Two threads, so that the parts' shared
    # points and the claims of the other part's solves are exercised. With the shape functions solved
    # at every step (resolve_strain 0): kept ones are solved again at a rebuild, so the run with a
    # rebuild at every step would solve where the other keeps.
    # (Thresholds 1, 1: the bar's 8,640 points would otherwise be one part on one thread.)
    before, thresholds = core.get_max_threads(), core.get_parallel_thresholds()
    core.set_parallel_thresholds(1, 1)
    runs = []
    try:
        for skin in (0.0, runner.SKIN_FRACTION):
            monkeypatch.setattr(runner, "SKIN_FRACTION", skin)
            runs.append(_run(2, resolve_strain=0.0))
    finally:
        core.set_num_threads(before)
        core.set_parallel_thresholds(*thresholds)
    separate, fused = runs
    assert separate["rebuilds"] >= separate["step"]  # a rebuild at every step (and one at the start)
    assert fused["rebuilds"] <= fused["step"] // 4
    assert 0 < fused["n_failed"] < fused["failed"].size // 2
    assert separate["step"] == fused["step"]
    for key in ("node_x", "node_v", "point_F", "failed", "impulses", "rigid_x"):
        assert np.array_equal(separate[key], fused[key], equal_nan=True), key
