"""What the stress update leaves out, and that nothing read depends on it.

The principal strains (the eigenvalues of eps = ln(F F^T) / 2) cost half of the small-strain stress.
The kernel asks for them only where they are read: the tensile energy density of erosion's
candidates whose strain trace may be positive, and the smallest stretch of the points that could set
the spacing step (core/src/material.cpp, PrincipalNeeds; Simulation::spacing_step). Elsewhere the
stress and W are the same numbers, the tensile energy is left at 0 and the stretch is only bounded.
Two things must then still hold, checked here against numpy's own eigenvalues, which share no code
with the kernel's closed-form cubic:
- the step: dt_next = cfl min_p h_p lambda_min,p / c_p over the intact points with the exact
  lambda_min (a lower bound in its place would shorten the step by about the strain, here ~1e-4);
- a checkpoint holds the full state: every intact point's tensile energy and stretch as the
  principal form gives them, the points outside the fracture region included.
"""
from __future__ import annotations

import numpy as np
import pytest

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

import otmfrac  # noqa: E402
from otmfrac import runner  # noqa: E402
from conftest import SCENES, default_beam_run  # noqa: E402

E, NU, RHO = 31e9, 0.2, 2368.0  # the drop-weight scene's concrete
MU = E / (2 * (1 + NU))
LAMBDA = E * NU / ((1 + NU) * (1 - 2 * NU))


def _principal(F: np.ndarray):
    """Smallest stretch and tensile energy density 1/2 sum <tau_i>+ <eps_i>+ (0 unless tr eps > 0)."""
    b = F @ F.transpose(0, 2, 1)
    eps = 0.5 * np.log(np.linalg.eigvalsh(b))
    tr = eps.sum(axis=1)
    tau = 2 * MU * eps + LAMBDA * tr[:, None]
    tensile = 0.5 * (np.clip(tau, 0, None) * np.clip(eps, 0, None)).sum(axis=1)
    return np.exp(eps.min(axis=1)), np.where(tr > 0, tensile, 0.0)


def test_the_step_and_a_checkpoint_see_the_principal_strains_left_out():
    # The coarse drop-weight beam 60 us after impact (the wave has crossed it; nothing has failed):
    # its gmsh mesh grades the spacing, so most points' stretches cannot set the step and are only
    # bounded (a lattice, whose points all share one spacing, needs them all), and its fracture band
    # (|x| <= 15 mm) leaves most points without a tensile energy of their own.
    scene = otmfrac.load_scene(SCENES / "drop_weight_hsc.yaml", ["end_time=6e-5"])
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    h = model.disc.point_h
    M = len(h)
    outside = np.abs(model.disc.point_x[:, 0]) > 0.015
    assert outside.sum() > M // 2
    for t in (2e-5, 3e-5, 4e-5, 5e-5, 6e-5):
        sim.advance(t)
        assert sim.n_failed == 0
        state = sim.save_state()  # (re-derives the state, and with it dt_next, from what it holds)
        F = state["point_F"].reshape(-1, 3, 3)[:M]
        stretch, tensile = _principal(F)
        # numpy's eigenvalues against the cubic's: the stretch to 1e-13, the energies to 1e-9 of the
        # largest (the rounding of b - I at strains of 1e-4 is ~1e-12 of eps).
        assert np.abs(state["stretch"] - stretch).max() < 1e-13
        assert np.abs(state["tensile_energy_density"] - tensile).max() < 1e-9 * tensile.max()
        # The step from the checkpoint's exact stretches (the same arithmetic as the kernel's, to
        # rounding; no failure yet, so no other cap than the spacing's).
        c = np.sqrt((LAMBDA + 2 * MU) / (RHO * model.disc.point_volume / state["point_volume"]))
        spacing = (h * state["stretch"] / c).min()
        assert sim.dt_next == pytest.approx(scene.cfl * spacing, rel=1e-14), t
    # Both signs of the trace outside the band, where the kernel itself keeps no tensile energy.
    assert (tensile[outside] > 0).sum() > 100 and (tensile[outside] == 0).sum() > 100
    # The tolerance tells the exact minimum from the one a lower bound would give: Gershgorin's
    # circles of eps, as the kernel bounds a stretch it leaves out, move the step by far more.
    lam, vec = np.linalg.eigh(F @ F.transpose(0, 2, 1))
    eps = np.einsum("pij,pj,pkj->pik", vec, 0.5 * np.log(lam), vec)
    diagonal = np.diagonal(eps, axis1=1, axis2=2)
    lower = 1.0 + (diagonal - (np.abs(eps).sum(axis=2) - np.abs(diagonal))).min(axis=1)
    assert (h * lower / c).min() < spacing * (1 - 1e-6)


def test_the_run_is_the_one_with_every_principal_strain(monkeypatch):
    # Against the reference switch (principal_strains_where_read=False: every point's eigenvalues at
    # every step), the coarse beam through its first 0.4 ms: the crack starts at about 0.1 ms, and as
    # it fails the points that set the spacing step the step grows onto points whose stretch was only
    # bounded, which spacing_step must then make exact (measured: about ten such steps in this run).
    # Everything the run is made of must be the same bits: a step's length off by the bounds' gap
    # (~1e-4) would move every position, and a tensile energy left out where erosion reads it would
    # move the crack.
    lean = default_beam_run(4e-4)
    reference = default_beam_run(4e-4, monkeypatch, principal_strains_where_read=False)
    assert lean.n_failed > 50
    assert (lean.step, lean.time, lean.dt_min, lean.dt_max) == (reference.step, reference.time, reference.dt_min,
                                                                reference.dt_max)
    assert np.array_equal(lean.point_x, reference.point_x)
    assert np.array_equal(lean.node_momentum(), reference.node_momentum())
    assert lean.energies() == reference.energies()
