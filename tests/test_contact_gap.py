"""The gap between a touching rigid cylinder and the nearest node (runner._check_contact_gap)."""
from __future__ import annotations

import warnings

import pytest

import otmfrac
from conftest import SCENES

DROP = SCENES / "drop_weight_hsc.yaml"
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)


def test_a_support_the_mesh_holds_off_is_measured_and_warned_about():
    # Contact acts at nodes: a roller touching the beam's face carries nothing until the beam has
    # moved by the gap between the roller and the nearest node. The 2 mm half mesh of the paper scene
    # leaves 0.49 mm (its reaction stayed 0 until 0.4 ms, README); the coarse default 10 mm full mesh
    # 0.014-0.023 mm. The gap is recorded per cylinder and a gap over 1 % of the radius is warned about.
    # Cheap stand-in for the 2 mm mesh: h_far 20 mm puts the nearest bottom nodes 0.70 mm off the rollers.
    coarse = otmfrac.load_scene(DROP, ["bodies.beam.mesh.h_far=0.02"])
    with pytest.warns(UserWarning, match=r"rigid\.support_left touches bodies\.beam, but the nearest node lies"):
        model = runner.build_model(coarse)
    assert model.info["contact_gap_support_left"] > 0.01 * coarse.rigid["support_left"].shape.radius
    fine = otmfrac.load_scene(DROP)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default mesh must not warn
        model = runner.build_model(fine)
    assert 0 <= model.info["contact_gap_support_left"] < 0.01 * fine.rigid["support_left"].shape.radius
    # the hammer touches the top face at a node line (the notch plane is meshed): no gap
    assert model.info["contact_gap_hammer"] < 1e-6
