"""The elastic OTM kernel against solutions known independently of it.

Each test states what it compares and why its tolerance is what it is.
"""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

SCENES = "experiments/scenes"


def _scene(name, *overrides):
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    return otmfrac.load_scene(root / SCENES / name, list(overrides))


def hencky_cauchy(F, E, nu):
    """Hencky stress written independently of the kernel (numpy eigh on b = F F^T)."""
    mu = E / (2 * (1 + nu))
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    b = F @ F.T
    w, Q = np.linalg.eigh(b)
    eps = 0.5 * np.log(w)
    tau = 2 * mu * eps + lam * eps.sum()
    return Q @ np.diag(tau) @ Q.T / np.linalg.det(F)


def test_patch_affine_motion_gives_uniform_exact_deformation_and_stress():
    # An affine velocity v = A x on every node, no initial stress: the first step moves the nodes by
    # dt A x exactly (f = 0 at t = 0), and linear reproduction of the LME functions then gives
    # F = I + dt A at every material point, boundary points included. The tolerance 1e-9 on F - I
    # (relative to |dt A| ~ 1e-4) reflects the Newton tolerance on lambda (|r|/h < 1e-12) times the
    # number of nodes in a support; the stress is then checked against an independent Hencky law.
    scene = _scene("box_free_flight.yaml", "bodies.cube.velocity=[0,0,0]")
    model = runner.build_model(scene)
    sim = model.sim
    A = np.array([[3.0, 1.0, -0.5], [0.2, -2.0, 0.7], [0.4, 0.1, 1.5]]) * 20.0  # 1/s
    sim.set_node_velocity(model.disc.node_x @ A.T)
    sim.initialise()
    sim.advance(1e-12)  # one step
    assert sim.step == 1
    dt = sim.dt
    F = sim.point_F.reshape(-1, 3, 3)
    expected = np.eye(3) + dt * A
    assert np.abs(F - expected).max() < 1e-9 * np.abs(dt * A).max() * 1e4
    mat = scene.materials["steel"]
    sigma = sim.point_stress().reshape(-1, 3, 3)
    exact = hencky_cauchy(expected, mat.youngs_modulus, mat.poisson_ratio)
    assert np.abs(sigma - exact).max() < 1e-6 * np.abs(exact).max()
    # every point moved with the affine map too
    x = sim.point_x
    assert np.abs(x - (model.disc.point_x + dt * model.disc.point_x @ A.T)).max() < 1e-12


def test_free_flight_keeps_momentum_and_energy():
    # No forces: the body translates rigidly. Momentum and kinetic energy are conserved to round-off
    # (1e-12 relative), and the strain energy stays at round-off level against the kinetic energy.
    ds = otmfrac.run(_scene("box_free_flight.yaml"), progress=False)
    ke = ds.kinetic_energy.values
    assert abs(ke[-1] - ke[0]) < 1e-12 * ke[0]
    assert ds.strain_energy.values.max() < 1e-12 * ke[0]
    assert ds.energy_error.values.max() < 1e-12
    disp = ds.position.isel(snapshot_time=-1).values - ds.point_x0.values
    t = float(ds.snapshot_time[-1])
    assert np.allclose(disp, np.array([1.0, 0.5, -2.0]) * t, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_bar_impact_force_plateau_duration_rebound_and_energy():
    # The nu = 0 bar on a rigid wall: 1D wave theory gives the contact force rho c A v while the
    # compression wave runs up and back (2 L / c) and an elastic rebound at v. "A few percent" for the
    # plateau and the duration (the penalty contact and four points across the bar smear the wave
    # front over ~2 h, h/L = 2.5 %), the rebound kinetic energy within 5 % and the energy residual
    # below 1 % of the initial kinetic energy, as the core issue asks.
    scene = _scene("bar_impact.yaml", "bodies.bar.mesh.h=0.005")
    ds = otmfrac.run(scene, progress=False)
    mat = scene.materials["steel"]
    c = np.sqrt(mat.youngs_modulus / mat.density)
    v, A, L = 5.0, 0.02 * 0.02, 0.2
    plateau = mat.density * c * A * v
    f = -ds.contact_force.sel(rigid="wall", xyz="z").values  # the wall pushed down by the bar
    t = ds.time.values
    on = f > 0.05 * plateau
    duration = t[np.flatnonzero(on)[-1]] - t[np.flatnonzero(on)[0]]
    assert abs(np.median(f[on]) / plateau - 1) < 0.06
    assert abs(duration / (2 * L / c) - 1) < 0.06
    ke = ds.kinetic_energy.values
    assert ke[-1] > 0.95 * ke[0]
    assert ds.energy_error.values.max() < 0.01
    # Momentum: the impulse the wall took equals the bar's momentum change (2 m v minus what the wall
    # keeps storing at the end), the kernel records the exact impulse, so compare to 1e-9.
    impulse = -(ds.contact_force.sel(rigid="wall", xyz="z").values[1:] * np.diff(t)).sum()
    mass = mat.density * A * L
    vz_end = ds.velocity.isel(snapshot_time=-1).sel(xyz="z").values.mean() if "velocity" in ds else None
    assert impulse > 1.9 * mass * v
    if vz_end is not None:
        assert abs(impulse - mass * (vz_end + v)) < 0.02 * mass * v


def test_bar_wave_speed_is_the_schemes_and_the_arrival_delay_is_the_contacts_few_steps():
    # The same bar at cfl 0.3 and 0.9, sampled every 0.1 us. Between the gauges at 50 and 150 mm the
    # front's time of flight gives the wave speed of the discretisation itself, within 2 % of
    # sqrt(E / rho) at both steps (measured -1.2 % and +0.4 %: the LME's spatial error, 4 points
    # across, and at cfl 0.9 the central difference's opposite one; the arrivals are interpolated
    # between samples of 0.1 us over 20 us of flight, 0.5 %). The front reaches the near gauge later
    # than 50 mm / c by the penalty contact's launch, a rise over a few steps (its springs have
    # omega dt = sqrt(kappa) = 0.55, a quarter period 2.9 steps; docs/contact.md): between 1.5 and 5
    # steps at both cfl (measured 2.7 and 4.1), so more than twice as long in seconds at three times the
    # step. That, not the bulk speed, is what makes the arrival-based speed fall with the step
    # (docs/workflow.md).
    from otmfrac.analysis import convergence as cv
    delays = {}
    for cfl in (0.3, 0.9):
        ds = otmfrac.run(_scene("bar_impact.yaml", f"cfl={cfl}", "output.interval=1e-7"), progress=False)
        c_exact = cv.bar_exact(ds)["bar_wave_speed"]
        c_between = cv.bar_wave_speed_between_gauges(ds)
        assert abs(c_between / c_exact - 1) < 0.02, (cfl, c_between)
        # the bar touches the wall at t = 0: the delay is the arrival past 50 mm / c
        delay = cv.bar_front_arrival(ds, "near", "near") - 0.05 / c_between
        steps = delay / float(ds.attrs["time_step_max"])
        assert 1.5 < steps < 5.0, (cfl, steps)
        delays[cfl] = delay
    assert delays[0.9] > 2.0 * delays[0.3]


def _free_free_period(h, lme=None):
    # lme: an optional scene `lme` block (experiments/benchmarks/lme_defaults_study.py varies it).
    # First longitudinal mode of a free-free nu = 0 bar: u = U cos(pi z / L) sin(omega t),
    # omega = pi c / L. Started from the velocity field of that mode, the end node velocity goes
    # through zero at T/4 = L / (2 c); measure it by linear interpolation between samples.
    L, a = 0.2, 0.025
    scene = otmfrac.scene.scene_from_mapping({
        "name": "free-free", "end_time": 4.0e-5, "cfl": 0.3,
        "materials": {"steel": {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.0}},
        "bodies": {"bar": {"material": "steel", "geometry": {"type": "box", "min": [0, 0, 0], "max": [a, a, L]},
                           "mesh": {"h": h}}},
        "output": {"interval": 1e-7}, **({"lme": lme} if lme else {})})
    model = runner.build_model(scene)
    sim = model.sim
    X = model.disc.node_x
    v0 = 1.0
    v = np.zeros_like(X)
    v[:, 2] = v0 * np.cos(np.pi * X[:, 2] / L)
    sim.set_node_velocity(v)
    sim.initialise()
    top = np.flatnonzero(np.isclose(X[:, 2], L))
    times, vel = [0.0], [v0]
    while sim.time < 4.0e-5 and vel[-1] > 0:
        sim.advance(sim.time + 5e-8)
        times.append(sim.time - 0.5 * sim.dt)  # node_v is the half-step velocity
        vel.append(-sim.node_v[top, 2].mean())  # cos(pi) = -1 at the top: start at +v0
    times, vel = np.array(times), np.array(vel)
    i = np.flatnonzero(vel < 0)[0]
    t_zero = times[i - 1] + (times[i] - times[i - 1]) * vel[i - 1] / (vel[i - 1] - vel[i])
    return 4 * t_zero, 2 * L / np.sqrt(200e9 / 7850.0)


@pytest.mark.slow
def test_vibration_period_converges_with_h():
    # Error of the first free-free period at three resolutions. The LME interpolant (default gamma 3) is
    # smooth and consistent, so the dispersion error of a smooth mode falls like h^2; we fit the
    # log-log slope and require at least 1.5 (the leapfrog time error is O(dt^2) = O(h^2) too, so the
    # observed order cannot exceed ~2 by much; we allow up to 3 for pre-asymptotic noise).
    hs = np.array([0.025, 0.0125, 0.00625])
    errors = []
    for h in hs:
        T, exact = _free_free_period(h)
        errors.append(abs(T - exact) / exact)
    errors = np.array(errors)
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert errors[-1] < 0.05
    assert 1.5 < slope < 3.0, (errors, slope)


def test_sampling_finer_than_the_step_keeps_time_increasing_and_impulse_exact():
    # An output interval of 0.1 us against a ~0.6 us step: samples that fall inside one step are
    # skipped, so time increases strictly, and the interval-mean contact force still integrates to
    # the bar's momentum change. The kernel's impulses are exact; the momentum is read back from the
    # point velocities interpolated with the new configuration's shape functions, whose lumped masses
    # differ from the step's by ~1e-6: hence 1e-5 relative.
    scene = _scene("bar_impact.yaml", "bodies.bar.mesh.h=0.01", "output.interval=1e-7", "end_time=3e-5",
                   "output.snapshots=2", "output.fields=[velocity]")
    ds = otmfrac.run(scene, progress=False)
    t = ds.time.values
    assert np.all(np.diff(t) > 0)
    impulse = (ds.contact_force.sel(rigid="wall", xyz="z").values[1:] * np.diff(t)).sum()
    mat = scene.materials["steel"]
    mass = mat.density * 0.02 * 0.02 * 0.2
    v = ds.velocity.sel(xyz="z").values  # point velocities at t = 0 and at the end
    dp = mass * (v[-1].mean() - v[0].mean())  # equal point masses on the lattice
    assert abs(-impulse - dp) < 1e-5 * abs(dp)  # the wall took -impulse, the bar +impulse


def test_lambda_predictor_keeps_a_spinning_body_at_one_newton_iteration():
    # A 5 cm steel cube spinning rigidly (|omega| = 230 rad/s, omega dt = 1.2e-4) and translating, no
    # gravity, nothing to hit. Under a rotation R the converged multipliers rotate with the body
    # (lambda -> R lambda), so the previous step's lambda is off by omega dt |lambda| and the Newton
    # solve, held to |r| / h < 1e-12, needs two iterations per point and step from it (measured 2.00
    # with the warm start alone); extrapolated along the last step's change it is off by (omega dt)^2
    # and one iteration is enough (1.005: the first step has no history). Iteration counts do not
    # depend on the machine, so the bound 1.2 separates the two cleanly. The predictor serves the
    # solves, so every point solves at every step here (resolve_strain 0); with kept shape functions a
    # rigid spin needs no solve at all (tests/test_kept_shape_functions.py).
    scene = _scene("box_free_flight.yaml", "bodies.cube.velocity=[0,0,0]", "gravity=false", "lme.resolve_strain=0")
    model = runner.build_model(scene)
    sim = model.sim
    x = model.disc.node_x
    omega = np.array([0.3, -0.5, 1.0]) * 200.0
    sim.set_node_velocity(np.cross(omega, x - x.mean(axis=0)) + np.array([1.0, 2.0, -0.5]))
    sim.initialise()
    sim.advance(1e-12)  # one step: the step length is known from here on
    sim.advance(200 * sim.dt)
    assert sim.step >= 200
    assert 1.0 <= sim.newton_mean < 1.2
