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
    # 3.17 kN. The critical load is the smoothed reaction when the first point fails
    # (otmfrac.analysis.lefm.initiation_load): at the defaults (gamma 3, tolerance 1e-4, 5 ms)
    # measured 2.62 kN at h = 12.5 mm (ratio 0.83) and 2.89 kN at 10 mm (0.91). Allowed: 20 %, the
    # sum of the known errors at this resolution: the calibration of C (+-8 % in G, +-4 % in P), the
    # beam's vibration under the constant-velocity loading (+-6 % after the 0.1 ms smoothing; the
    # smoothed peak reached 1.35 P_c on a vibration before any failure), the 2 mm blunt notch and
    # the eps = 25 mm neighbourhood against a 50 mm ligament (the tip field is resolved by four points).
    g = _griffith()
    scene = otmfrac.load_scene(g.SCENE, ["bodies.beam.mesh.h=0.0125", "end_time=5e-3"])
    ds = otmfrac.run(scene, progress=False)
    assert int(ds.n_failed.values[-1]) > 0
    p_init, _ = g.initiation_load(ds)
    ratio = p_init / g.lefm_critical_load(scene)
    assert abs(ratio - 1) < 0.2, ratio
