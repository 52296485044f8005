"""Rigid cylinders against the nodes: the gap the runner measures (runner._check_contact_gap) and the
contact lines it has the notched beam meshed with (runner.contact_lines)."""
from __future__ import annotations

import copy
import math
import warnings

import pytest

import otmfrac
from conftest import DROP_WEIGHT, SCENES
from otmfrac import runner
from otmfrac.errors import SceneError
from otmfrac.scene import scene_from_mapping

DROP = SCENES / "drop_weight_hsc.yaml"

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)


def test_a_coarse_beam_run_has_its_rollers_and_tup_on_nodes():
    # Contact acts at nodes: a roller touching the beam's face carries nothing until the beam has
    # moved by the gap between the roller and the nearest node. Before the contact lines the coarse
    # scene of conftest (h 12 / h_far 24 mm) left its rollers about a millimetre off the nearest
    # bottom nodes; now the mesh has a row of nodes on each line where a cylinder across the width
    # rests, so the gap a run records is the clearance of a node on the cylinder's surface: zero to
    # rounding (centre z -0.01 plus radius 0.01, ~1e-18 m). 1e-6 m is far below any gap that
    # matters (the warning is at 1e-4 m for these rollers) and far above rounding. No warning either.
    scene = scene_from_mapping(copy.deepcopy(DROP_WEIGHT), ["end_time=2e-6", "output.snapshots=0",
                                                           "output.fields=[]"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = otmfrac.run(scene, progress=False)
    for name in ("support_left", "support_right", "hammer"):
        assert 0.0 <= ds.attrs[f"contact_gap_{name}"] < 1e-6, (name, ds.attrs[f"contact_gap_{name}"])


def test_the_half_model_gets_its_lines_too():
    # The half mesh (symmetry [y]) had the largest gaps (0.49 mm at the paper's 2 mm): its lines run
    # from y = -B/2 to the symmetry plane. Same bound and reason as above; h_far 20 mm is the mesh
    # that left 0.70 mm in the full model before.
    scene = otmfrac.load_scene(DROP, ["symmetry=[y]", "bodies.beam.mesh.h_far=0.02"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = runner.build_model(scene)
    assert [line["face"] for line in model.info["contact_lines"]] == ["bottom", "bottom", "top"]
    for name in ("support_left", "support_right", "hammer"):
        assert 0.0 <= model.info[f"contact_gap_{name}"] < 1e-6


def test_a_gap_the_mesh_leaves_is_measured_and_warned_about():
    # A box body's lattice has no contact lines: a roller under the box midway between two lattice
    # planes (x = 0.005, planes at 0 and 0.01 m) is nearest to the bottom nodes 5 mm either side, a
    # gap of sqrt(0.005^2 + r^2) - r = 1.18 mm for r = 10 mm: recorded exactly (the lattice nodes
    # are exact to rounding, 1e-12 m) and warned about (over 1 % of r).
    data = {"name": "box-on-roller", "end_time": 1e-5,
            "materials": {"steel": {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.3}},
            "bodies": {"block": {"material": "steel", "mesh": {"h": 0.01},
                                 "geometry": {"type": "box", "min": [-0.05, -0.02, 0.0], "max": [0.05, 0.02, 0.02]}}},
            "rigid": {"roller": {"shape": {"type": "cylinder", "center": [0.005, 0.0, -0.01], "axis": [0, 1, 0],
                                           "radius": 0.01, "length": 0.06}}}}
    scene = scene_from_mapping(data)
    with pytest.warns(UserWarning, match=r"rigid\.roller touches bodies\.block, but the nearest node lies 1\.18 mm"):
        model = runner.build_model(scene)
    assert model.info["contact_gap_roller"] == pytest.approx(math.hypot(0.005, 0.01) - 0.01, abs=1e-12)
    assert "contact_lines" not in model.info


def test_a_roller_past_the_beams_end_is_refused_before_meshing(tmp_path, monkeypatch):
    # A roller that touches the beam only at its end edge (centre 6 mm past the end, 8 mm under the
    # bottom face: 10 mm from the edge, raised by 0.1 nm so that the scene's overlap test, which
    # misses an exact corner touch by rounding, sees it touching within its 1 nm tolerance) would
    # rest on a line off the face: refused by the runner naming the rigid body, its x and the face's
    # extent, before anything is meshed (the mesh cache stays empty).
    monkeypatch.setenv("OTMFRAC_CACHE", str(tmp_path))
    scene = otmfrac.load_scene(DROP, ["rigid.support_right.shape.center=[0.216, 0.0, -0.0079999999]"])
    with pytest.raises(SceneError) as err:
        runner.build_model(scene)
    message = str(err.value)
    for text in ("rigid.support_right.shape.center", "x = 0.216", "bottom face", "[0.001, 0.21]", "bodies.beam"):
        assert text in message, (text, message)
    assert err.value.key == "rigid.support_right.shape.center"
    assert not list(tmp_path.iterdir())
