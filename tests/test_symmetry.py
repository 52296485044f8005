"""The symmetric half model (scene key `symmetry: [y]`) against the full model and known answers.

A half model meshes only y <= 0, holds the nodes on y = 0 in y, gives free rigid bodies half their
mass, and reports every result variable for the full (mirrored) model (io.mirror_to_full). The full
meshes are not mirror-symmetric themselves (gmsh, and the Kuhn lattice's diagonals), and near the
plane the half's LME shape functions are boundary ones: so half and full differ by a discretisation
difference, which the tolerances below are measured against.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import otmfrac
from conftest import DROP_WEIGHT
from otmfrac import variables
from otmfrac.discretise import discretise
from otmfrac.errors import SceneError
from otmfrac.io import mirror_to_full
from otmfrac.scene import estimate_sizes, scene_from_mapping

SCENES = Path(__file__).resolve().parents[1] / "experiments" / "scenes"


def _scene(data=None, overrides=()):
    return scene_from_mapping(copy.deepcopy(DROP_WEIGHT) if data is None else data, ["symmetry=[y]", *overrides])


# ---------------------------------------------------------------------------------------------
# Validation: before anything is computed, with the key, the value and what was expected
# ---------------------------------------------------------------------------------------------
def _with(path, value):
    data = copy.deepcopy(DROP_WEIGHT)
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    return data


BAD = [
    ("plane x", None, ["symmetry=[x]"], ["symmetry", "['x']", "expected [] or ['y']"]),
    ("plane y twice", None, ["symmetry=[y, y]"], ["symmetry", "each plane once"]),
    ("rigid off the plane", None, ["rigid.hammer.shape.center=[0.0, 0.01, 0.125]"],
     ["rigid.hammer.shape.center", "0.01", "on the plane y = 0"]),
    ("rigid axis oblique", None, ["rigid.hammer.shape.axis=[0, 1, 1]"],
     ["rigid.hammer.shape.axis", "along y or perpendicular"]),
    ("rigid velocity across", None, ["rigid.hammer.velocity=[0.0, 0.1, -2.64]"],
     ["rigid.hammer.velocity", "zero y component"]),
    ("body velocity across", None, ["bodies.beam.velocity=[0.0, 0.5, 0.0]"],
     ["bodies.beam.velocity", "zero y component"]),
    ("fixed box off-centre", None, ["bodies.beam.fixed=[{min: [-0.21, -0.05, 0.0], max: [-0.2, 0.0, 0.1]}]"],
     ["bodies.beam.fixed[0]", "symmetric about y = 0"]),
    ("fracture region off-centre", None, ["materials.hsc.fracture.region={min: [-0.015, -0.06, 0.0], max: [0.015, 0.03, 0.09]}"],
     ["materials.hsc.fracture.region", "symmetric about y = 0"]),
    ("plane normal across", None, ["rigid.floor={shape: {type: plane, point: [0, 0, -0.5], normal: [0, 1, 1]}}"],
     ["rigid.floor.shape.normal", "zero y component"]),
    ("gauge in the other half", _with(("gauges",), [{"name": "g", "position": [0.01, 0.05, 0.06],
                                                     "direction": [1, 0, 0]}]), [],
     ["gauges[0].position", "y <= 0", "y = -0.05"]),
    ("box off-centre", _with(("bodies",), {"b": {"material": "hsc", "mesh": {"h": 0.01},
                                                 "geometry": {"type": "box", "min": [0, -0.02, 0.2],
                                                              "max": [0.1, 0.04, 0.3]}}}), [],
     ["bodies.b.geometry", "symmetric about y = 0"]),
]


@pytest.mark.parametrize("case, data, overrides, expected", BAD, ids=[c[0] for c in BAD])
def test_unsymmetric_scene_is_an_error_naming_key_value_and_expectation(case, data, overrides, expected):
    # Each of these breaks the mirror symmetry in one place (or asks for an unsupported plane): a half
    # model of it would describe a different problem, so validation must refuse it by name.
    with pytest.raises(SceneError) as err:
        _scene(data, overrides)
    for text in expected:
        assert text in str(err.value), (text, str(err.value))


def test_symmetric_scenes_validate():
    # The three-point-bend scenes, the bar and the drop-weight scene with a symmetric fixed box are
    # symmetric about y = 0: no error.
    for name in ("drop_weight_hsc.yaml", "griffith_3pb.yaml", "bar_impact.yaml"):
        otmfrac.load_scene(SCENES / name, ["symmetry=[y]"])
    _scene(None, ["bodies.beam.fixed=[{min: [-0.21, -0.05, 0.0], max: [-0.2, 0.05, 0.1]}]"])


# ---------------------------------------------------------------------------------------------
# Discretisation of the half
# ---------------------------------------------------------------------------------------------
def test_half_beam_mesh_has_its_mid_plane_nodes_exactly_on_y_0():
    # The symmetry condition selects nodes by y == 0.0 exactly: the face must be there to the bit,
    # no vertex may lie beyond it, and the tetrahedra must fill exactly half the beam (volume to
    # rounding; gmsh meshes the half box with the slot cut out).
    scene = _scene(None, ["bodies.beam.mesh.h=0.015", "bodies.beam.mesh.h_far=0.02"])
    beam = scene.bodies["beam"]
    half = discretise(beam, symmetry=["y"])
    g = beam.geometry
    volume = g.length * g.width * g.depth / 2 - g.notch_width * g.notch_depth * g.width / 2
    assert half.node_x[:, 1].max() == 0.0
    on_plane = half.node_x[:, 1] == 0.0
    assert on_plane.sum() > 20
    assert abs(half.point_volume.sum() / volume - 1) < 1e-9
    assert np.all(half.point_x[:, 1] < 0)
    # the notch blocker still spans the modelled width
    c, e1 = half.blockers[0, :3], half.blockers[0, 3:6]
    assert c[1] - e1[1] <= -g.width / 2 and c[1] + e1[1] >= 0.0


def test_half_box_is_the_lattice_of_the_part_y_le_0():
    # The box's half is its own lattice: the y = 0 face is a lattice plane (exact zeros) and the
    # counts are those of the half box; the size estimate (`otmfrac check`) counts the same.
    scene = otmfrac.load_scene(SCENES / "bar_impact.yaml", ["symmetry=[y]"])
    half = discretise(scene.bodies["bar"], symmetry=["y"])
    assert half.node_x[:, 1].max() == 0.0 and half.node_x[:, 1].min() == -0.01
    assert (half.n_nodes, half.n_points) == (estimate_sizes(scene)["n_nodes"], estimate_sizes(scene)["n_points"])
    full = discretise(scene.bodies["bar"])
    assert half.n_points * 2 == full.n_points


# ---------------------------------------------------------------------------------------------
# The mirror rules
# ---------------------------------------------------------------------------------------------
def test_every_registered_variable_has_a_mirror_rule():
    # A variable without a rule would make mirror_to_full fail (or, with a default, be doubled or not
    # by accident): every entry of the registry states one.
    for table in (variables.TIME_SERIES, variables.SNAPSHOT_FIELDS, variables.STATIC, variables.COORDINATES):
        for name, v in table.items():
            assert v.mirror in variables.MIRROR_RULES, name


def test_mirror_to_full_doubles_extensive_and_cancels_the_normal_component():
    # Scalars marked SUM double, vectors marked SUM_VECTOR double in the plane and lose the normal
    # component (their mirror images cancel it), everything else is left alone, and units stay.
    t = np.arange(3.0)
    ds = xr.Dataset({
        "strain_energy": ("time", t + 1), "n_failed": ("time", np.array([0, 1, 2], np.int32)),
        "energy_error": ("time", t / 10), "rigid_velocity": (("time", "rigid", "xyz"), np.ones((3, 1, 3))),
        "contact_force": (("time", "rigid", "xyz"), np.ones((3, 1, 3)) * [1.0, 2.0, 3.0])},
        coords={"time": t, "xyz": ["x", "y", "z"]})
    ds["strain_energy"].attrs["units"] = "J"
    full = mirror_to_full(ds, 1)
    assert np.array_equal(full.strain_energy, 2 * (t + 1)) and full.strain_energy.attrs["units"] == "J"
    assert np.array_equal(full.n_failed, [0, 2, 4]) and full.n_failed.dtype == np.int32
    assert np.array_equal(full.energy_error, ds.energy_error)
    assert np.array_equal(full.rigid_velocity, ds.rigid_velocity)
    assert np.array_equal(full.contact_force.values[0, 0], [2.0, 0.0, 6.0])
