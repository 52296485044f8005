"""Contact between deformable bodies against 1D wave theory (docs/contact.md).

Two nu = 0 bars along z meet end-on. With nu = 0 a bar is in uniaxial stress and strain at once, so
the 1D solution holds exactly: each bar carries a compression wave of speed c = sqrt(E / rho) away
from the interface, the interface force is constant, F = Z1 Z2 / (Z1 + Z2) dv with Z = rho c A the
bar impedance and dv the closing speed, and the bars separate once the waves have come back from
the free ends. Each test states what it compares and why its tolerance is what it is.
"""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner
from otmfrac.errors import SceneError
from otmfrac.scene import scene_from_mapping

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

STEEL = {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.0}
CONCRETE = {"density": 2400.0, "youngs_modulus": 30e9, "poisson_ratio": 0.0}
SIDE = 0.02          # square cross-section (m)
AREA = SIDE * SIDE
H = 0.005            # the rigid-wall bar test's spacing (tests/test_kernel_elastic.py)
SPEED = 5.0          # each bar's speed towards the other (m/s)


def wave_speed(m):
    return np.sqrt(m["youngs_modulus"] / m["density"])


def impedance(m):
    return m["density"] * wave_speed(m) * AREA


def two_bars(lower, upper, length_lower, length_upper, end_time, *, fields=()):
    """Bar `a` below z = 0 moving up, bar `b` above it moving down, touching at z = 0."""
    half = SIDE / 2
    return scene_from_mapping({
        "name": "two-bars", "end_time": end_time, "cfl": 0.3,
        "materials": {"lower": lower, "upper": upper},
        "bodies": {
            "a": {"material": "lower", "mesh": {"h": H}, "velocity": [0, 0, SPEED],
                  "geometry": {"type": "box", "min": [-half, -half, -length_lower], "max": [half, half, 0.0]}},
            "b": {"material": "upper", "mesh": {"h": H}, "velocity": [0, 0, -SPEED],
                  "geometry": {"type": "box", "min": [-half, -half, 0.0], "max": [half, half, length_upper]}}},
        "output": {"interval": 5e-7, "snapshots": 2 if fields else 0, "fields": list(fields)}})


def contact_window(force, t, plateau):
    """Samples in contact, the contact duration and the mean force over the middle half of the contact.
    The penalty springs make the interface force oscillate about the plateau (period ~ 11 steps,
    omega dt = sqrt(penalty), ~4 us here) and the discrete wave fronts smear its rise and fall over a
    few h / c: the plateau is the time mean over many periods, and the duration is the width at half
    the plateau of the force averaged over 4 us (unbiased by the symmetric smear of the front)."""
    on = np.flatnonzero(force > 0.05 * plateau)
    middle = on[len(on) // 4: 3 * len(on) // 4]
    dt = np.median(np.diff(t))
    window = max(1, int(round(4e-6 / dt)))
    smooth = np.convolve(force, np.ones(window) / window, mode="same")
    half = np.flatnonzero(smooth > 0.5 * plateau)
    return on, t[half[-1]] - t[half[0]], force[middle].mean()


def test_identical_bars_meet_with_force_rho_c_v_a_for_2l_over_c_and_bounce_back():
    # By symmetry the interface of two identical bars at +-v stays at rest: each bar sees a rigid
    # wall, so the rigid-wall bar test's accuracy carries over: there the plateau comes within 4 % at
    # this h (tests/test_kernel_elastic.py). Tolerance 4 % on the plateau (the mean over the middle
    # half of the contact) and on the duration (half-height width, see contact_window): the front is
    # smeared over ~2 h, h / L = 2.5 %, symmetrically at the rise and the fall.
    # Rebound: each bar's mean velocity reversed to within 5 % of v (the rigid-wall test keeps 95 % of
    # the kinetic energy); energy residual below 1 % like there; the recorded contact force acts on
    # `b` (positive z: the lower bar pushes the upper one up).
    L = 0.2  # the rigid-wall test's length: a plateau long enough for the median to see it
    c = wave_speed(STEEL)
    ds = otmfrac.run(two_bars(STEEL, STEEL, L, L, 2.5 * L / c, fields=["velocity"]), progress=False, threads=1)
    plateau = STEEL["density"] * c * AREA * SPEED
    assert list(ds.body_pair.values) == ["a/b"]
    f = ds.body_contact_force.sel(body_pair="a/b")
    t = ds.time.values
    on, duration, mean = contact_window(f.sel(xyz="z").values, t, plateau)
    assert abs(mean / plateau - 1) < 0.04
    assert abs(duration / (2 * L / c) - 1) < 0.04
    # frictionless on a flat face: the push is along the face normal, which tilts only as the face
    # bulges (Poisson-free, so by the lattice's shear alone): sideways below 2 % of the plateau
    assert np.abs(f.sel(xyz=["x", "y"]).values).max() < 0.02 * plateau
    vz = ds.velocity.isel(snapshot_time=-1).sel(xyz="z").values
    n_a = len(vz) // 2  # same lattice: the first half of the points are bar a's
    assert abs(vz[:n_a].mean() + SPEED) < 0.05 * SPEED
    assert abs(vz[n_a:].mean() - SPEED) < 0.05 * SPEED
    assert ds.energy_error.values.max() < 0.01


def _advance_recording(model, times):
    """Steps the kernel to each time; per interval the pair impulse, and the momentum of each body."""
    sim = model.sim
    off = model.node_offsets
    impulses, momenta, reached = [], [], []
    for t in times:
        sim.advance(t)
        reached.append(sim.time)  # a step may overshoot the target: the impulse is over the real interval
        impulses.append(sim.take_pair_impulses()[0])
        l = sim.node_momentum()
        momenta.append([l[off[i]:off[i + 1]].sum(axis=0) for i in range(len(off) - 1)])
    return np.asarray(reached), np.asarray(impulses), np.asarray(momenta)


def test_steel_bar_on_concrete_bar_impedance_ratio_force_velocities_and_momentum():
    # Steel (Z1) meets a concrete-like bar (Z2 ~ Z1 / 4.7) at a closing speed dv = 2 v. The lengths
    # are in the ratio of the wave speeds, so both waves return to the interface together at
    # T = 2 L1 / c1 and the bars leave with uniform velocities 2 u* -+ v, u* = v (Z1 - Z2) / (Z1 + Z2)
    # the interface velocity while in contact (1D characteristics, as in Graff, Wave Motion in
    # Elastic Solids, ch. 2). Tolerances: plateau and duration 4 % as for identical bars;
    # the velocities after within 5 % of dv (the rigid-wall test's 95 % energy recovery; the spread of
    # the discrete wave fronts leaves some energy in vibration). Momentum is exact: every pair force is
    # applied equal and opposite and internal forces sum to zero, so the total drifts by round-off only
    # (1e-12 of m v over ~200 steps), and body b's momentum changes by exactly the impulse recorded
    # for the pair (same round-off). The time step is the steel's: cfl h / c_steel at t = 0, exactly.
    L1 = 0.2
    c1, c2 = wave_speed(STEEL), wave_speed(CONCRETE)
    L2 = L1 * c2 / c1
    T = 2 * L1 / c1
    scene = two_bars(STEEL, CONCRETE, L1, L2, 1.5 * T)
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    assert sim.dt_next == pytest.approx(scene.cfl * H / c1, rel=1e-12)
    assert sim.dt_next < scene.cfl * H / c2
    off = model.node_offsets
    p0 = sim.node_momentum()
    p_start = np.array([p0[off[i]:off[i + 1]].sum(axis=0) for i in range(2)])
    times = np.arange(1, int(np.ceil(scene.end_time / scene.output.interval)) + 1) * scene.output.interval
    t, impulses, momenta = _advance_recording(model, times)
    force = impulses[:, 2] / np.diff(np.concatenate([[0.0], t]))

    Z1, Z2 = impedance(STEEL), impedance(CONCRETE)
    plateau = Z1 * Z2 / (Z1 + Z2) * 2 * SPEED
    on, duration, mean = contact_window(force, t, plateau)
    assert abs(mean / plateau - 1) < 0.04
    assert abs(duration / T - 1) < 0.04

    scale = np.abs(p_start).sum()
    total = momenta.sum(axis=1)
    assert np.abs(total - p_start.sum(axis=0)).max() < 1e-12 * scale
    assert np.abs(momenta[:, 1] - p_start[1] - np.cumsum(impulses, axis=0)).max() < 1e-12 * scale

    mass = sim.node_mass
    m = [mass[off[i]:off[i + 1]].sum() for i in range(2)]
    u_star = SPEED * (Z1 - Z2) / (Z1 + Z2)
    v_after = momenta[-1, :, 2] / m
    assert abs(v_after[0] - (2 * u_star - SPEED)) < 0.05 * 2 * SPEED
    assert abs(v_after[1] - (2 * u_star + SPEED)) < 0.05 * 2 * SPEED
    assert force[-5:].max() == 0.0  # apart for good
    assert sim.energy_residual() < 0.01


def test_bars_meshed_at_different_spacings_meet_like_matched_ones():
    # Identical steel bars, one at h = 5 mm and one at 10 mm: the faces do not match (the fine face
    # has nodes between the coarse one's), which node-to-surface contact handles as a flat face
    # (docs/contact.md). The 1D answer is that of the identical bars, with the same tolerances (4 %
    # on plateau and duration); the rebound keeps 95 % of the kinetic energy as against the wall; the
    # sideways force stays below 5 % of the plateau (the coarse face's triangles tilt as it bulges).
    L = 0.2
    c = wave_speed(STEEL)
    data = two_bars(STEEL, STEEL, L, L, 2.5 * L / c).resolved()
    data["bodies"]["b"]["mesh"].update(h=2 * H, h_far=2 * H)
    ds = otmfrac.run(scene_from_mapping(data), progress=False, threads=1)
    plateau = STEEL["density"] * c * AREA * SPEED
    f = ds.body_contact_force.sel(body_pair="a/b")
    on, duration, mean = contact_window(f.sel(xyz="z").values, ds.time.values, plateau)
    assert abs(mean / plateau - 1) < 0.04
    assert abs(duration / (2 * L / c) - 1) < 0.04
    assert np.abs(f.sel(xyz=["x", "y"]).values).max() < 0.05 * plateau
    ke = ds.kinetic_energy.values
    assert ke[-1] > 0.95 * ke[0]
    assert ds.energy_error.values.max() < 0.01


def test_overlapping_bodies_are_a_scene_error():
    # Bar b moved 1 mm into bar a: the penalty springs would start compressed; the scene check names
    # both bodies and the overlap before anything is discretised.
    data = two_bars(STEEL, STEEL, 0.05, 0.05, 1e-6).resolved()
    data["bodies"]["b"]["geometry"]["min"][2] = -0.001
    with pytest.raises(SceneError, match=r"bodies.b: overlaps body 'a' by 0.001 m"):
        scene_from_mapping(data)


def test_one_body_has_no_body_contact_search_or_variable():
    # A scene uses only what it declares: a lone body without rigid bodies never enters the contact
    # phase (its timer stays exactly zero) and its result has no body_contact_force.
    scene = two_bars(STEEL, STEEL, 0.05, 0.05, 2e-6)
    data = scene.resolved()
    del data["bodies"]["b"]
    ds = otmfrac.run(scene_from_mapping(data), progress=False, threads=1)
    assert "body_contact_force" not in ds and "body_pair" not in ds.coords
    assert ds.attrs["timer_contact"] == 0.0


def test_striker_scene_steps_with_the_steel_time_step():
    # The stiff scene of issue 5 (experiments/scenes/striker_hsc.yaml): the global minimum over the
    # points at t = 0 must be the steel striker's cfl h / c_P (P-wave speed with nu = 0.3), below the
    # concrete's everywhere. The striker touches the beam at t = 0: after a few steps the beam pushes
    # it up (positive z on beam/striker) and the energy residual is at the level of the bar tests
    # (below 1e-2). The striker is meshed at 10 mm here (a lattice of exactly 10 mm cells in the 60 x 90
    # x 300 mm block): at the scene's 15 mm the margin was 3.5 % and gmsh's remeshing of the beam for
    # its contact lines moved the smallest beam point_h (at the notch tip) from 10.1 to 9.4 mm, which
    # made the concrete's step the smaller one (7.37e-7 against the steel's 7.68e-7 s); at 10 mm the
    # steel's is 5.1e-7 s, 30 % below.
    from pathlib import Path
    scene = otmfrac.load_scene(Path(__file__).resolve().parents[1] / "experiments/scenes/striker_hsc.yaml",
                               ["bodies.striker.mesh.h=0.01"])
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    steel, hsc = scene.materials["steel"], scene.materials["hsc"]
    assert sim.dt_next == pytest.approx(scene.cfl * scene.bodies["striker"].mesh.h / steel.p_wave_speed, rel=1e-12)
    beam_h_min = model.disc.point_h[:model.point_offsets[1]].min()
    assert sim.dt_next < scene.cfl * beam_h_min / hsc.p_wave_speed
    sim.advance(5 * sim.dt_next)
    assert sim.take_pair_impulses()[0][2] > 0
    assert sim.energy_residual() < 1e-2
    assert model.pairs == [("beam", "striker")]


def test_stopped_and_restarted_two_body_run_gives_the_same_file(tmp_path, monkeypatch):
    # Checkpoint/restart carries the body-pair impulses and series: a run stopped after its second
    # checkpoint (mid-contact) and restarted must write the uninterrupted run's file bit for bit.
    import yaml
    from otmfrac import checkpoint as ck
    from otmfrac import cli, io
    monkeypatch.setattr(io, "git_commit", lambda: "0" * 40)
    path = tmp_path / "bars.yaml"
    path.write_text(yaml.safe_dump(two_bars(STEEL, CONCRETE, 0.05, 0.035, 2e-5).resolved()))
    args = ["--set", "output.interval=1e-6", "--threads", "1", "--quiet", "--checkpoint-every", "5e-6"]
    ref, out = tmp_path / "ref.nc", tmp_path / "stopped.nc"
    assert cli.main(["run", str(path), "-o", str(ref)] + args) == 0
    from conftest import stop_after_checkpoints
    original = ck.write_checkpoint
    stop_after_checkpoints(monkeypatch, 2)
    assert cli.main(["run", str(path), "-o", str(out)] + args) == 130
    monkeypatch.setattr(ck, "write_checkpoint", original)
    assert cli.main(["run", str(path), "-o", str(out), "--restart"] + args[:-2]) == 0
    a, b = io.read_result(ref), io.read_result(out)
    assert float(np.abs(a.body_contact_force).max()) > 0  # the pair was in contact
    rows = io.compare_results(a, b)
    assert "body_contact_force" in {r["name"] for r in rows}
    assert [r for r in rows if r["status"] != "identical"] == []


def test_boundary_triangles_close_the_box_and_face_outwards():
    # The contact surface of a body is its tetrahedra's unshared faces: for a box lattice their areas
    # add up to the box's surface area (to round-off) and every normal points away from the box's
    # centre (the outward orientation the kernel's sign of penetration relies on).
    from otmfrac.discretise import discretise
    scene = two_bars(STEEL, STEEL, 0.05, 0.03, 1e-6)
    body = scene.bodies["a"]
    disc = discretise(body)
    tri = runner.boundary_triangles(disc.cells, disc.node_x)
    x0, x1, x2 = (disc.node_x[tri[:, k]] for k in range(3))
    normal = np.cross(x1 - x0, x2 - x0)
    ext = np.asarray(body.geometry.max) - np.asarray(body.geometry.min)
    surface = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    assert 0.5 * np.linalg.norm(normal, axis=1).sum() == pytest.approx(surface, rel=1e-12)
    centre = 0.5 * (np.asarray(body.geometry.max) + np.asarray(body.geometry.min))
    assert (np.einsum("ij,ij->i", normal, (x0 + x1 + x2) / 3 - centre) > 0).all()
