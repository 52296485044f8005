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
from otmfrac.analysis.forces import hammer_impulse_check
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


# ---------------------------------------------------------------------------------------------
# Half against full and against known answers
# ---------------------------------------------------------------------------------------------
def _both(path, overrides):
    half = otmfrac.run(otmfrac.load_scene(path, [*overrides, "symmetry=[y]"]), progress=False, threads=1)
    full = otmfrac.run(otmfrac.load_scene(path, list(overrides)), progress=False, threads=1)
    return half, full


@pytest.mark.slow
def test_bar_impact_half_gives_the_plateau_rho_c_a_v_and_the_full_model():
    # The nu = 0 bar on a rigid wall (tests/test_kernel_elastic.py): 1D wave theory gives the force
    # rho c A v for 2 L / c. The half (y <= 0, two cells across instead of four) reports the full
    # bar's force, so the same "few percent" bounds hold (6 %: the penalty contact and the coarse
    # cross-section smear the front over ~2 h). Half against full: the lattices have the same
    # spacing, but the half's nodes on y = 0 carry boundary shape functions where the full's are
    # interior ones, so the force ringing differs; measured: rms difference 2.1 % of the plateau,
    # kinetic energy within 0.07 % of its initial value, gauge strain within 0.3 % of its peak.
    # The bounds (5 %, 0.5 %, 1 %) leave room for that without letting a factor 2 or a lost mass
    # through.
    half, full = _both(SCENES / "bar_impact.yaml", ["bodies.bar.mesh.h=0.005"])
    assert half.attrs["symmetry"] == "y" and half.attrs["mirrored_n_points"] == full.attrs["n_points"]
    steel = otmfrac.load_scene(SCENES / "bar_impact.yaml").materials["steel"]
    c = np.sqrt(steel.youngs_modulus / steel.density)
    v, A, L = 5.0, 0.02 * 0.02, 0.2
    plateau = steel.density * c * A * v
    f_half = -half.contact_force.sel(rigid="wall", xyz="z").values
    f_full = -full.contact_force.sel(rigid="wall", xyz="z").values
    t = half.time.values
    on = f_half > 0.05 * plateau
    assert abs(np.median(f_half[on]) / plateau - 1) < 0.06
    assert abs((t[np.flatnonzero(on)[-1]] - t[np.flatnonzero(on)[0]]) / (2 * L / c) - 1) < 0.06
    assert np.sqrt(np.mean((f_half - f_full) ** 2)) < 0.05 * plateau
    ke_half, ke_full = half.kinetic_energy.values, full.kinetic_energy.values
    assert abs(ke_half[0] / (0.5 * steel.density * A * L * v ** 2) - 1) < 1e-9   # doubled exactly
    assert np.abs(ke_half - ke_full).max() < 0.005 * ke_full[0]
    gauge = full.gauge_strain.values
    assert np.nanmax(np.abs(half.gauge_strain.values - gauge)) < 0.01 * np.nanmax(np.abs(gauge))
    assert half.energy_error.values.max() < 0.01


CROSS_CYLINDER = {
    "name": "cross-cylinder", "end_time": 2.0e-4, "gravity": True,
    "materials": {"soft": {"density": 2000.0, "youngs_modulus": 2.0e9, "poisson_ratio": 0.25}},
    "bodies": {"block": {"material": "soft", "mesh": {"h": 0.0125},
                         "geometry": {"type": "box", "min": [-0.05, -0.05, 0.0], "max": [0.05, 0.05, 0.05]}}},
    "rigid": {"roller": {"shape": {"type": "cylinder", "center": [0.0, 0.0, 0.07], "axis": [1, 0, 0],
                                   "radius": 0.02, "length": 0.06},
                         "mass": 2.0, "velocity": [0.0, 0.0, -3.0]}},
    "output": {"interval": 1.0e-6},
}


@pytest.mark.slow
def test_free_rigid_body_across_the_plane_moves_as_in_the_full_model():
    # A free cylinder lying across the plane (axis along x) presses into a block: the half's contact
    # pushes it along y as well, which its mirror image cancels (Simulation.set_mirror_plane). So the
    # half's cylinder keeps v_y = 0 exactly and reports F_y = 0, its mass is half and its z motion is
    # the full model's. The full lattice is not mirror-symmetric (the Kuhn cells' diagonals): its
    # cylinder drifts to v_y = 4e-4 m/s. Measured: the half's v_z differs from the full's by at most
    # 2.4 % of the full's change of v_z (1.1 m/s over the run); bounded by 5 %.
    half = otmfrac.run(scene_from_mapping(CROSS_CYLINDER, ["symmetry=[y]"]), progress=False, threads=1)
    full = otmfrac.run(scene_from_mapping(CROSS_CYLINDER), progress=False, threads=1)
    v_half = half.rigid_velocity.sel(rigid="roller").values
    v_full = full.rigid_velocity.sel(rigid="roller").values
    assert np.all(v_half[:, 1] == 0.0) and np.all(half.contact_force.sel(xyz="y").values == 0.0)
    change = v_full[-1, 2] - v_full[0, 2]
    assert change > 0.5                  # the contact did slow it: the comparison is not trivial
    assert np.abs(v_half[:, 2] - v_full[:, 2]).max() < 0.05 * change
    assert abs(half.rigid_kinetic_energy.values[0] / full.rigid_kinetic_energy.values[0] - 1) < 1e-12


def _smoothed_peak(ds, name, window):
    """Peak of a force after a moving average over `window` s: the coarse contact forces ring at the
    penalty springs' period, and their raw peaks are one sample of that ringing."""
    t, f = ds.time.values, ds[name].values
    n = max(1, int(round(window / (t[1] - t[0]))))
    return float(np.convolve(f, np.ones(n) / n, mode="same").max())


@pytest.fixture(scope="module")
def drop_weight_pair():
    # The scene's default 10 mm mesh to 0.4 ms: impact peak at 0.11 ms, crack from 0.10 ms, the
    # reaction rising to its first peak by 0.22 ms (the rollers and the tup on rows of nodes: the
    # contact lines; before them the half's bottom nodes missed the rollers at 12 and 12.5 mm).
    return _both(SCENES / "drop_weight_hsc.yaml", ["end_time=4.0e-4", "output.snapshots=0", "output.fields=[]"])


@pytest.mark.slow
def test_drop_weight_half_against_full_with_fracture(drop_weight_pair):
    # Tolerances come from how far two full models of this scene at h = 10 and 10.5 mm lay apart
    # before the contact lines (neither mesh is mirror-symmetric, so the half differs from the full
    # by a mesh as they do): full 10 / full 10.5 / half 10 mm measured, before -> with contact lines
    #   hammer impulse over the run (N s)   15.37 / 15.78 / 15.34 -> 16.36 / 16.20 / 14.98   bound 12 %
    #   impact peak, 20 us average (kN)     109.6 / 125.9 / 107.9 -> 129.2 / 129.9 / 125.3   bound 20 %
    #   reaction peak, 40 us average (kN)    31.7 /  25.1 /  38.0 ->  53.3 /  55.0 /  48.5   bound 30 %
    #   crack initiation (first failure, ms) 0.1404 / 0.1403 / 0.1363 -> 0.1004 / 0.0983 / 0.1025  bound 10 us
    #   largest strain energy (J)            12.41 / 12.73 / 12.83 -> 12.59 / 12.51 / 12.29   bound 10 %
    # With the lines the rollers and the tup each rest on a row of nodes; the half's mirrored rows carry
    # 10 % (tup) and 20 % (rollers) less lumped mass than the full mesh's (its plane node on the tup
    # line, on a hull edge, has 0.3 g where the full's middle node has 1.2 g; docs/mesh.md), and the
    # penalty stiffness goes with the nodal mass, so the half's contacts are softer and its impact
    # force runs ~5 % under the full's from the first microseconds: the impulse is 8.4 % lower (the
    # full meshes agree within 1 %). Hence 12 % for the impulse.
    # A half model reported without the mirroring would be off by a factor 2 in all but the time.
    half, full = drop_weight_pair

    def impulse(ds):
        return float((ds.impact_force.values[1:] * np.diff(ds.time.values)).sum())

    assert abs(impulse(half) / impulse(full) - 1) < 0.12
    for name, window, bound in (("impact_force", 2e-5, 0.20), ("reaction_force", 4e-5, 0.30)):
        ratio = _smoothed_peak(half, name, window) / _smoothed_peak(full, name, window)
        assert abs(ratio - 1) < bound, (name, ratio)
    first = [float(ds.time[np.argmax(ds.n_failed.values > 0)]) for ds in (half, full)]
    assert min(first) > 0 and abs(first[0] - first[1]) < 1.0e-5
    assert abs(half.strain_energy.values.max() / full.strain_energy.values.max() - 1) < 0.10
    # Mid-span deflection at 0.4 ms: 0.973 / 0.961 / 0.949 mm (half / full / full 10.5 mm), bound 10 %;
    # with the contact lines 1.099 / 1.163 / 1.164 mm.
    # (With its tracer on the face y = 0, interpolated by the face's nodes alone, the half read
    # 1.021 mm and 0.16 against 0.11 mm at 0.1 ms: the runner moves it a quarter spacing off the face.)
    assert abs(half.midspan_deflection.values[-1] / full.midspan_deflection.values[-1] - 1) < 0.10
    # The hammer: the half's carries half the mass and moves as the full's (its kinetic energy is
    # doubled back exactly), and nothing pushes it across the plane.
    assert half.rigid_kinetic_energy.values[0] == pytest.approx(full.rigid_kinetic_energy.values[0], rel=1e-12)
    assert np.all(half.rigid_velocity.sel(rigid="hammer", xyz="y").values == 0.0)
    # The scene's (full) hammer mass times the hammer's velocity change is the impulse of the doubled
    # impact force plus gravity's (otmfrac.analysis.forces): the half mass and the mirroring agree to
    # the 1e-4 test_dropweight.py holds the full model to (measured 2.5e-5 for both).
    assert float(np.abs(hammer_impulse_check(half)["relative_difference"]).max()) < 1e-4
    # Energy: the residual is a ratio, the same for the half and its mirror image; both below the 1 %
    # the kernel's elastic tests hold (measured 0.42 % and 0.43 %; with the contact lines 0.67 % and 0.82 %).
    assert half.energy_error.values.max() < 0.01 and full.energy_error.values.max() < 0.01
    assert half.attrs["symmetry"] == "y" and half.attrs["n_points"] < 0.6 * full.attrs["n_points"]
    assert int(half.n_failed.values[-1]) % 2 == 0 and half.fracture_energy.values[-1] > 0


@pytest.mark.slow
def test_deformable_striker_half_against_full():
    # Contact between deformable bodies (docs/contact.md) in the half: the striker box is cut at
    # y = 0 too, and its face there is no contact surface. Compared to 0.2 ms at the scene's 15 mm:
    # the striker's initial kinetic energy is mirrored exactly (doubled half mass), the pair force
    # has no y component, and the momentum the striker gives the beam (impulse of the pair force;
    # measured 14.80 against 14.82 N s) agrees within the 5 % the hammer impulse is held to above
    # (full meshes at 10 and 10.5 mm: 2.6 % apart); the first failure (82.5 against 82.2 us)
    # within the same 10 us; the energy residual (0.65 % half, 0.67 % full) below 2 %.
    half, full = _both(SCENES / "striker_hsc.yaml", ["end_time=2.0e-4", "output.snapshots=0", "output.fields=[]"])
    assert half.kinetic_energy.values[0] == pytest.approx(full.kinetic_energy.values[0], rel=1e-9)
    assert np.all(half.body_contact_force.sel(xyz="y").values == 0.0)

    def impulse(ds):
        return float((ds.body_contact_force.sel(xyz="z").values[1:, 0] * np.diff(ds.time.values)).sum())

    assert abs(impulse(full)) > 10 and abs(impulse(half) / impulse(full) - 1) < 0.05
    first = [float(ds.time[np.argmax(ds.n_failed.values > 0)]) for ds in (half, full)]
    assert min(first) > 0 and abs(first[0] - first[1]) < 1.0e-5
    assert half.energy_error.values.max() < 0.02
