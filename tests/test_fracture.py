"""Eigen-erosion and crack separation against facts known independently of the kernel."""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner
from otmfrac.calibration import erosion_constant

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)


def pulled_apart_bar(fracture: dict, h: float, v: float, t_end: float, lme: dict | None = None,
                     drift=(0.0, 0.0, 0.0), gravity: bool = False):
    """A 0.2 m concrete bar along x whose halves start moving apart at +-v (plus a uniform drift
    velocity): (model, sim), initialised."""
    scene = otmfrac.scene.scene_from_mapping({
        "name": "pulled-bar", "end_time": t_end, "gravity": gravity, **({"lme": lme} if lme else {}),
        "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2, "fracture": fracture}},
        "bodies": {"bar": {"material": "c", "geometry": {"type": "box", "min": [-0.1, 0, 0], "max": [0.1, 0.04, 0.04]},
                           "mesh": {"h": h}}}})
    model = runner.build_model(scene)
    sim = model.sim
    velocity = np.zeros_like(model.disc.node_x)
    velocity[:, 0] = np.where(model.disc.node_x[:, 0] > 0, v, -v)
    velocity += np.asarray(drift, dtype=float)
    sim.set_node_velocity(velocity)
    sim.initialise()
    return model, sim


def momentum_ratio(model, sim, right: np.ndarray, v: float) -> float:
    """Momentum of the points `right` along x now over the momentum they started with (density 2368)."""
    mass = 2368.0 * model.disc.point_volume
    return float((mass[right] * sim.point_velocity()[right, 0]).sum() / (mass[right].sum() * v))


def _pulled_bar(band_halfwidth_over_h: float, h: float = 0.01, v: float = 1.0, t_end: float = 4e-5):
    """A concrete bar whose halves move apart at +-v, with the points within the band failed.

    Returns the momentum of the right half at t_end over its initial momentum: 1 when nothing crosses
    the band, well below 1 (negative here) when the intact bar pulls the halves back.
    """
    # G_c so large that nothing fails by itself: only the band is cut
    model, sim = pulled_apart_bar({"model": "eigenerosion", "energy": 1e9}, h, v, t_end)
    points = model.disc.point_x
    band = np.flatnonzero(np.abs(points[:, 0]) < band_halfwidth_over_h * h)
    if len(band):
        sim.fail_points(band.tolist())
    sim.advance(t_end)
    return momentum_ratio(model, sim, points[:, 0] > band_halfwidth_over_h * h, v)


def test_failed_band_transmits_no_force_across_it():
    # In 40 us a P wave (3800 m/s) crosses the 0.1 m half-bar about 1.5 times: an intact bar turns the
    # halves' momentum around (ratio -0.47), a cut bar leaves it unchanged (ratio 1). A band of failed
    # points cuts the supports that pass within 0.65 h of a failed point: measured leaks (change of the
    # ratio) are 0.6 % through a band one cell thick, 0.4 % through two, 1e-13 through four; the test
    # allows 2 %, 1 % and 1e-9: the thin bands leak through the gaps between the failed points' spheres.
    assert _pulled_bar(0.0) < 0.0
    assert abs(_pulled_bar(0.5) - 1.0) < 0.02
    assert abs(_pulled_bar(1.0) - 1.0) < 0.01
    assert abs(_pulled_bar(2.0) - 1.0) < 1e-9


def test_lefm_calibration_of_the_erosion_constant_is_stable():
    # C from the near-tip LEFM field (otmfrac.calibration) must not depend much on the neighbourhood
    # size: Griffith's G = K^2 (1 - nu^2) / E is reached at the same K for eps = 2 h and 3 h within the
    # scatter of the random clouds (about 7 %), and the default C = 5 lies within that range.
    c2, s2 = erosion_constant(2.0)
    c3, s3 = erosion_constant(3.0)
    assert abs(c2 - c3) < 2 * (s2 + s3) + 0.1 * c2
    from otmfrac.scene import DEFAULT_EROSION_CONSTANT
    assert abs(DEFAULT_EROSION_CONSTANT - c2) < 0.1 * c2


def test_a_failed_point_keeps_the_deformation_it_failed_with():
    # A failed point's LME solve gives N alone (its mass and momentum, its motion): no gradients, so
    # its F and volume stay those of its failure instead of following gradients that nothing reads
    # (beside the crack they ran off: in the broken paper beam 8,438 of 8,994 failed points had a
    # non-finite F before). The pulled bar breaks in its middle band at once; between two later times
    # the F of every point failed by the first is unchanged bit for bit and finite, while the intact
    # points' F moves.
    fracture = {"model": "eigenerosion", "energy": 50.0, "region": {"min": [-0.03, -1, -1], "max": [0.03, 1, 1]}}
    _, sim = pulled_apart_bar(fracture, h=0.01, v=2.0, t_end=4e-5)
    sim.advance(2e-5)
    failed = np.asarray(sim.point_failed) != 0
    F_then = np.array(sim.point_F)
    assert failed.sum() > 100
    sim.advance(4e-5)
    F_now = np.array(sim.point_F)
    assert np.array_equal(F_now[failed], F_then[failed])
    assert np.isfinite(F_now).all()
    intact = np.asarray(sim.point_failed) == 0
    assert np.abs(F_now[intact] - F_then[intact]).max() > 1e-6


def test_failing_points_before_initialise_is_refused_by_name():
    # fail_points() needs the initial state (initialise() sizes and resets the failed flags): called
    # before it, it had written past the end of an empty array (a segmentation fault) and would have
    # been undone by initialise() anyway. Now a clear error, and nothing is failed; after
    # initialise() the same call fails the points.
    scene = otmfrac.scene.scene_from_mapping({
        "name": "bar", "end_time": 1e-5,
        "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2,
                            "fracture": {"model": "eigenerosion", "energy": 50.0}}},
        "bodies": {"bar": {"material": "c", "geometry": {"type": "box", "min": [-0.1, 0, 0], "max": [0.1, 0.04, 0.04]},
                           "mesh": {"h": 0.01}}}})
    sim = runner.build_model(scene).sim
    core = runner._core()
    with pytest.raises(core.InstabilityError, match=r"fail_points\(\) before initialise\(\)"):
        sim.fail_points([0, 1, 2])
    sim.initialise()
    assert sim.n_failed == 0
    sim.fail_points([0, 1, 2])
    # (and the points their cuts leave without a support: isolated, as in any cut)
    assert all(np.asarray(sim.point_failed)[:3] != 0) and sim.n_failed >= 3
