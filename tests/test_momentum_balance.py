"""Mass and momentum through fracture: what the nodes hold, plus the debris, plus the recorded defect.

The internal forces sum to zero (sum_a grad N_a = 0), the shape functions are a partition of unity
and the re-lumping l += q_new - q_old moves momentum only between nodes, so without external forces
the total momentum changes by round-off only; with them, by their impulse exactly. Two things leave
the nodes by design and are counted: the momentum of a node that a crack strips of more than half its
mass in one step (Simulation.momentum_defect) and the debris, points the crack has cut off from every
node, which fly on as free particles (Simulation.debris_momentum). Before debris existed, such a point
dropped out of the sums with its mass and momentum: 3 % of the breaking bar's mass below, 0.09 % of
the 12 mm beam's, whose momentum balance was then 0.31 % of the hammer's impulse off by step 600.
"""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

from test_fracture import pulled_apart_bar  # noqa: E402

DENSITY = 2368.0  # the pulled bar's concrete


def _nodes_and_debris(sim):
    """Total momentum held by the nodes and the debris, with the recorded defect added back."""
    return (sim.node_momentum().reshape(-1, 3).sum(axis=0) + np.asarray(sim.debris_momentum())
            + np.asarray(sim.momentum_defect()))


@pytest.mark.parametrize("resolve_strain", [0.0, 0.05])
def test_a_breaking_bar_in_free_flight_keeps_its_mass_and_momentum(resolve_strain):
    # The bar's halves part at +-2 m/s on top of a drift (1, 0.3, 0) m/s, and its middle band breaks
    # at once: within the first step some points there lose every node to the failed points' spheres
    # (debris; measured: 60-odd points, 3 % of the mass) and more are isolated. No force from outside:
    # the nodes' mass plus the debris' is the points' mass (round-off: 1e-12 relative), and the momentum
    # of nodes, debris and defect stays the initial one to 1e-12 of it (~200 steps of sums of ~500 terms
    # of 1e-16 relative error each). resolve_strain 0.05: the kept points, whose momentum both
    # re-lumping sums leave out, and those a cut makes solve, whose old term goes back (docs/lme.md).
    drift = np.array([1.0, 0.3, 0.0])
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.03, -1, -1], "max": [0.03, 1, 1]}}
    model, sim = pulled_apart_bar(fracture, h=0.01, v=2.0, t_end=4e-5, lme={"resolve_strain": resolve_strain},
                                  drift=drift)
    point_mass = DENSITY * model.disc.point_volume
    total_mass = point_mass.sum()
    p0 = sim.node_momentum().reshape(-1, 3).sum(axis=0)
    assert p0[1] == pytest.approx(total_mass * drift[1], rel=1e-12)  # (along x the nodes at x = 0 take -v)
    debris_seen = 0
    for t in np.linspace(1e-5, 4e-5, 4):
        sim.advance(t)
        debris_seen = max(debris_seen, sim.n_debris)
        assert sim.node_mass.sum() - sim.added_mass + sim.debris_mass == pytest.approx(total_mass, rel=1e-12)
        assert np.abs(_nodes_and_debris(sim) - p0).max() < 1e-12 * np.linalg.norm(p0)
    assert debris_seen > 10 and sim.n_failed > 100


def test_debris_fall_with_the_rest_under_gravity():
    # The breaking bar under gravity, step by step: the nodes' weight (their points' mass, not the
    # inertia added to stripped nodes) and the debris' kick each step by m g dtbar, so nodes + debris
    # + defect gain M g sum(dtbar) in all, to round-off (1e-12 of the momentum). Without the debris'
    # kick the sum falls short by m_debris g t (a scratch build without it: 1.8e-7 N s off, 2.5e-7 of
    # the momentum, at the second step already).
    # The first step's dtbar starts from the initial state's step: left out, as in the beam's test.
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.03, -1, -1], "max": [0.03, 1, 1]}}
    model, sim = pulled_apart_bar(fracture, h=0.01, v=2.0, t_end=4e-5, drift=(1.0, 0.3, 0.0), gravity=True)
    mass = DENSITY * model.disc.point_volume.sum()
    g = np.array([0.0, 0.0, -9.81])
    gravity_impulse = np.zeros(3)
    dt_before = None
    start = None
    while sim.time < 4e-5:
        sim.advance(sim.time + 1e-12)  # one step
        if dt_before is not None:
            gravity_impulse += mass * g * 0.5 * (dt_before + sim.dt)
        dt_before = sim.dt
        balance = _nodes_and_debris(sim) - gravity_impulse
        if start is None:
            start = balance
            continue
        assert np.abs(balance - start).max() < 1e-12 * np.linalg.norm(start), sim.step
    assert sim.n_debris > 10
    assert gravity_impulse[2] < -1e-4  # gravity's impulse (3e-4 N s) is far above the tolerance


@pytest.mark.parametrize("resolve_strain", [0.0, 0.05])
def test_a_restart_with_debris_continues_bit_for_bit(resolve_strain):
    # No node holds a debris point's velocity, so the saved state must (debris_velocity): the breaking
    # bar saved with 60 debris points and loaded into a fresh simulation goes on exactly as the one that
    # never stopped (without the velocities the debris would stand still after the restart).
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.03, -1, -1], "max": [0.03, 1, 1]}}
    settings = dict(h=0.01, v=2.0, t_end=4e-5, lme={"resolve_strain": resolve_strain}, drift=(1.0, 0.3, 0.0))
    _, going_on = pulled_apart_bar(fracture, **settings)
    going_on.advance(1.5e-5)
    assert going_on.n_debris > 10
    _, restarted = pulled_apart_bar(fracture, **settings)
    restarted.load_state(going_on.save_state())
    going_on.advance(4e-5)
    restarted.advance(4e-5)
    assert restarted.n_debris == going_on.n_debris
    assert np.array_equal(restarted.point_x, going_on.point_x)
    assert np.array_equal(restarted.point_velocity(), going_on.point_velocity())
    assert np.array_equal(restarted.debris_momentum(), going_on.debris_momentum())
    assert restarted.energies() == going_on.energies()


def test_the_result_file_records_the_debris():
    # The recorder's n_debris and debris_mass samples are the kernel's at the sample times, with the
    # registry's units, and the debris are failed points whose mass is a part of the bar's (so the
    # count cannot exceed n_failed, nor the mass the bar's); the breaking bar makes debris at once.
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.03, -1, -1], "max": [0.03, 1, 1]}}
    model, sim = pulled_apart_bar(fracture, h=0.01, v=2.0, t_end=2e-5)
    recorder = runner._Recorder(model)
    kernel = []
    for t in (1e-5, 2e-5):
        sim.advance(t)
        recorder.sample()
        kernel.append((sim.n_debris, sim.debris_mass))
    ds = recorder.dataset()
    assert ds.debris_mass.attrs["units"] == "kg" and ds.n_debris.attrs["units"] == "1"
    assert ds.n_debris.values.tolist() == [n for n, _ in kernel]
    assert ds.debris_mass.values.tolist() == [m for _, m in kernel]
    assert (ds.n_debris.values > 0).all() and (ds.n_debris.values <= ds.n_failed.values).all()
    assert (ds.debris_mass.values < DENSITY * model.disc.point_volume.sum()).all()


def test_the_drop_weight_beam_momentum_balance_closes_through_its_fracture():
    # The 12 mm beam of the default study at 1.76 m/s, step by step to step 600, through initiation
    # (step ~190) and the first 400 failures. The beam's momentum (nodes + debris + defect) changes by
    # gravity's impulse on its mass and the impulses the hammer and the supports take (recorded per
    # step, equal and opposite to the nodes' contact forces times the same dtbar). Gravity's impulse is
    # summed as the kernel kicks, M g dtbar per step, dtbar the mean of the step before and this one;
    # the first step, whose dtbar starts from the initial state's step, is left out of the comparison.
    # Measured: the balance closes to 1e-13 of the hammer's impulse (~3 N s by step 600). Before debris
    # existed it was 0.31 % off by step 600; with a kept point that the crack isolated adding its
    # momentum to q_new only (the bug fixed in 4847817; this run isolates a kept point at step 526) it
    # is off by that point's m v, 1e-4 of the impulse. The test allows 1e-9.
    scene = otmfrac.load_scene(
        _scene_path("drop_weight_hsc.yaml"),
        ["bodies.beam.mesh.h=0.012", "bodies.beam.mesh.h_far=0.015", "rigid.hammer.velocity=[0,0,-1.76]",
         "end_time=1e-3"])
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    g = np.array([0.0, 0.0, -9.81])
    mass = sim.node_mass.sum()
    impulse = np.zeros(3)
    gravity_impulse = np.zeros(3)
    dt_before = None
    start = None
    for _ in range(600):
        sim.advance(sim.time + 1e-12)  # one step
        impulse += sim.take_impulses().sum(axis=0)
        if dt_before is not None:
            gravity_impulse += mass * g * 0.5 * (dt_before + sim.dt)
        dt_before = sim.dt
        balance = _nodes_and_debris(sim) + impulse - gravity_impulse
        if start is None:
            start = balance
            continue
        assert np.abs(balance - start).max() < 1e-9 * np.abs(impulse).max(), sim.step
    assert sim.n_failed > 300


def _scene_path(name):
    from pathlib import Path
    return Path(__file__).resolve().parents[1] / "experiments/scenes" / name
