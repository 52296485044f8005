"""Eigen-erosion against Griffith: the critical load of a notched beam in slow three-point bending.

About 5-10 minutes, so it runs only with OTMFRAC_LONG_TESTS=1 (and in experiments/validation/griffith.py,
which also runs the finer resolutions and reports the trend).
"""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

import otmfrac

core = pytest.importorskip("otmfrac._core")
ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not os.environ.get("OTMFRAC_LONG_TESTS"),
                                reason="long validation run: set OTMFRAC_LONG_TESTS=1")


def _griffith():
    spec = importlib.util.spec_from_file_location("griffith", ROOT / "experiments" / "validation" / "griffith.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_critical_load_of_a_notched_beam_follows_lefm():
    # P_c = K_Ic B W^1.5 / (S f(a/W)), ASTM E399 f(0.5) = 2.663, K_Ic = sqrt(E G_c / (1 - nu^2)):
    # 3.17 kN. The critical load is the static load of the beam's bend when the first point fails
    # (otmfrac.analysis.lefm.static_initiation_load: the mid-span deflection there times the stiffness
    # fitted to the reaction before it): measured 3.65 kN at h = 12.5 mm (ratio 1.15) and 3.20 kN at
    # 10 mm (1.01); the smoothed reaction at that instant rings with the bending mode (1.30 and 0.70).
    # Allowed: 20 %, the sum of the known errors at this resolution: the calibration of C (+-8 % in G,
    # +-4 % in P), the 2 mm blunt notch and the eps = 25 mm neighbourhood against a 50 mm ligament
    # (the tip field is resolved by four points), and the first failure read at output samples.
    g = _griffith()
    scene = otmfrac.load_scene(g.SCENE, ["bodies.beam.mesh.h=0.0125", "end_time=5e-3"])
    ds = otmfrac.run(scene, progress=False)
    assert int(ds.n_failed.values[-1]) > 0
    p_init, _, _ = g.static_initiation_load(ds)
    ratio = p_init / g.lefm_critical_load(scene)
    assert abs(ratio - 1) < 0.2, ratio
