"""Shape functions kept between solves (lme.resolve_strain, docs/lme.md "Kept shape functions").

Each test compares a run that keeps its shape functions with the same run solving them at every step
(resolve_strain = 0, the OTM of Li, Habbal & Ortiz 2010), or with a fact known without the kernel.
"""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

from test_fracture import momentum_ratio, pulled_apart_bar  # noqa: E402  (the bar pulled apart)


def _scene(name, *overrides):
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    return otmfrac.load_scene(root / "experiments/scenes" / name, list(overrides))


def _spinning_cube(resolve_strain: float, turns: float = 0.1):
    """The 5 cm steel cube spinning about a tilted axis and translating, until it has turned `turns`."""
    scene = _scene("box_free_flight.yaml", "bodies.cube.velocity=[0,0,0]", "gravity=false",
                   f"lme.resolve_strain={resolve_strain}")
    model = runner.build_model(scene)
    sim = model.sim
    x = model.disc.node_x
    axis = np.array([0.3, -0.5, 1.0]) / np.linalg.norm([0.3, -0.5, 1.0])
    omega = 2000.0 * axis  # rad/s
    centre = x.mean(axis=0)
    sim.set_node_velocity(np.cross(omega, x - centre) + np.array([1.0, 2.0, -0.5]))
    sim.initialise()
    sim.advance(2 * np.pi * turns / np.linalg.norm(omega))
    return sim, model, omega, centre


def test_a_large_rotation_keeps_the_shape_functions_and_follows_the_solved_run():
    # A free spin of 36 degrees (about 600 steps) at 2000 rad/s. The LME functions depend only on the
    # distances and directions from a point to its nodes, so under a rotation the kept functions, with
    # gradients pushed by dF^-T, are the solved ones. The kept run must therefore solve nothing after
    # t = 0, since its strain measure does not see the rotation (the strain here is the spin's
    # centrifugal stretch, rho omega^2 r^2 / E ~ 1e-4, below the tolerance 1e-3), and its points carry
    # their functions through the candidate lists' rebuilds (the spin moves them past the skin some
    # forty times; Simulation::carry_shape_functions). It
    # must follow the solved run: that strain changes the solved functions by O(1e-4) against the kept
    # ones in this nearly rigid motion; measured, the points part by 3.6e-6 of the 24 mm they moved and
    # F by 3.2e-6 (never solved again; 4e-7 and 1.5e-6 when every rebuild solved); the test allows 1e-5 of each. Without the push (stale gradients) F would lose its
    # rotation within a step (F off by O(omega dt) per step, O(1) by the end) and with dF^-1 in place of
    # dF^-T F would stop being a rotation.
    kept, model, omega, _ = _spinning_cube(1e-3)
    solved, _, _, _ = _spinning_cube(0.0)
    assert kept.step == solved.step > 500
    assert solved.solve_fraction == 1.0
    assert kept.support_rebuilds > 10 and kept.solve_fraction == 0.0
    moved = np.linalg.norm(solved.point_x - model.disc.point_x, axis=1).max()
    assert moved > 0.02
    assert np.linalg.norm(kept.point_x - solved.point_x, axis=1).max() < 1e-5 * moved
    F = kept.point_F.reshape(-1, 3, 3)
    assert np.abs(F - solved.point_F.reshape(-1, 3, 3)).max() < 1e-5
    # and F is the spin's rotation (its angle, from the trace), to the centrifugal strain
    angle = np.arccos(np.clip((np.trace(F, axis1=1, axis2=2) - 1) / 2, -1, 1))
    assert np.abs(angle - np.linalg.norm(omega) * kept.time).max() < 1e-3 * np.linalg.norm(omega) * kept.time
    assert abs(kept.energy_residual()) < 1e-6  # measured 1e-7, as the solved run


def test_kept_shape_functions_do_not_depend_on_the_skin(monkeypatch):
    # The Verlet skin is a cost parameter: it sets when the candidate lists are rebuilt. Kept shape
    # functions move into the rebuilt lists with their points (Simulation::carry_shape_functions)
    # instead of being solved again there, so the spin with a skin four times the default, rebuilt
    # at other steps, must give the same bits. (Solved again at each rebuild, as in a first version,
    # the runs would part at the first rebuild of either.)
    runs = []
    for skin in (runner.SKIN_FRACTION, 4 * runner.SKIN_FRACTION):
        monkeypatch.setattr(runner, "SKIN_FRACTION", skin)
        sim, _, _, _ = _spinning_cube(1e-3)
        runs.append((sim.support_rebuilds, sim.point_x.copy(), sim.point_F.copy(), sim.node_x.copy()))
    (thin_rebuilds, *thin), (wide_rebuilds, *wide) = runs
    assert thin_rebuilds > wide_rebuilds > 1
    for a, b in zip(thin, wide):
        assert np.array_equal(a, b)


def test_an_elastic_impact_with_kept_shape_functions_matches_the_solved_one():
    # The steel bar hitting the rigid wall at 5 m/s (bar_impact.yaml): behind the front of the
    # compression wave the strain is v / c = 1e-3. At resolve_strain = 1e-4 the points there solve
    # again a few times as the front passes, the rest keep their functions. The kept functions differ
    # from the solved ones by O(the strain since the last solve) relatively, so the wall force differs
    # by about that fraction of its peak: measured 3.5e-4 at 1e-4 (session 19's code, whose strain test
    # was not a step behind: 2.7e-4 at 1e-4, 1.0e-3 at 1e-3 and 2.4e-3 with the functions never solved
    # again, at 1e-2, above the bar's strain). The test allows 1e-3.
    overrides = ("bodies.bar.mesh.h=0.01", "end_time=6e-5", "output.snapshots=0")
    kept = otmfrac.run(_scene("bar_impact.yaml", *overrides, "lme.resolve_strain=1e-4"), progress=False)
    solved = otmfrac.run(_scene("bar_impact.yaml", *overrides, "lme.resolve_strain=0"), progress=False)
    f_kept = kept.contact_force.sel(rigid="wall", xyz="z").values
    f_solved = solved.contact_force.sel(rigid="wall", xyz="z").values
    assert kept.attrs["solve_fraction"] < 0.5
    plateau = np.abs(f_solved).max()
    assert np.abs(f_kept - f_solved).max() < 1e-3 * plateau


def _bar_breaking(resolve_strain: float, h: float = 0.01, v: float = 2.0, t_end: float = 6e-5):
    """A concrete bar whose halves move apart at +-v and break it by eigen-erosion (mid-run).

    Returns the right half's momentum at t_end over its initial one, and the Simulation.
    """
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.012, -1, -1], "max": [0.012, 1, 1]}}
    model, sim = pulled_apart_bar(fracture, h, v, t_end, lme={"resolve_strain": resolve_strain})
    sim.advance(t_end)
    return momentum_ratio(model, sim, model.disc.point_x[:, 0] > 0.02, v), sim


def test_a_crack_cut_forces_a_solve_and_the_halves_part_as_in_the_solved_run():
    # The bar breaks in its middle band within the first steps (the halves' velocity jump pulls it
    # apart). resolve_strain = 0.05 is far above any strain here, so every solve of the kept run after
    # t = 0 is one the crack forced (a point that lost a node of its support to the cut), a failed
    # point's or a rebuild's. If the cut did not force the solve, the points beside the crack would
    # keep nodes across it: measured with that solve switched off, the crack runs differently (192
    # failed points against the solved run's 376) and the right half's momentum ratio is 4e-4 lower.
    # With it both runs fail the same 376 points and the ratios agree to 1e-5. The test allows 10 % in
    # the failed count and 1e-4 in the ratio. It also guards the re-lumping of the points the cut
    # makes solve: kept, their momentum was left out of the step's sums, and without its old term put
    # back (Simulation::restore_old_momentum; measured with that switched off) the ratio fails.
    ratio_kept, kept = _bar_breaking(0.05)
    ratio_solved, solved = _bar_breaking(0.0)
    assert solved.n_failed > 0 and kept.n_failed > 0
    assert abs(kept.n_failed - solved.n_failed) < 0.1 * solved.n_failed
    assert kept.solve_fraction < 0.5
    assert abs(ratio_kept - ratio_solved) < 1e-4
