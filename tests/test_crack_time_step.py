"""The time step after the first failure (docs/stability.md "After the first failure").

A crack strips some nodes of most of their lumped mass while an intact point still stiffens them; such a
node oscillates on its own far above the intact omega_max (power iteration: omega_max^2 up 40x on the
coarse beam at 195 us), and with the old Gershgorin-ratio cap it set the step of the whole run. The
kernel now gives those nodes the inertia that brings them back to the spacing step (add_crack_mass) and
holds the step below 0.8 of 2 / omega_S, omega_S from the mass-scaled Gershgorin bound.
"""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from conftest import SCENES, default_beam_run, requires_kernel
from otmfrac import runner

BEAM = SCENES / "drop_weight_hsc.yaml"
# The coarse beam of experiments/validation/stability.py at the scene's 2.64 m/s: the crack starts at
# 132 us and 425-560 points fail by 0.3 ms; 3,837 points, about 5 s on one thread.
COARSE_BEAM = ["bodies.beam.mesh.h=0.015", "bodies.beam.mesh.h_far=0.02", "end_time=3e-4"]


@pytest.fixture(scope="module")
def coarse_beam_run():
    core = pytest.importorskip("otmfrac._core")
    core.set_num_threads(1)
    model = runner.build_model(otmfrac.load_scene(BEAM, COARSE_BEAM))
    sim = model.sim
    sim.initialise()
    beam_mass = float(np.sum(sim.node_mass))
    rows = []

    def record():
        # the lagged bound of the step over the exact one of the same state (NaN where none was made)
        lagged = sim.lagged_omega2_last
        ratio = lagged / float(np.max(sim.gershgorin_rows(mass_scaled=True))) if np.isfinite(lagged) else np.nan
        rows.append((sim.time, sim.dt, sim.n_failed, sim.added_mass, ratio))
        return True

    sim.advance(3e-4, record, 1)
    return sim, beam_mass, np.array(rows)


@requires_kernel
def test_post_failure_step_stays_near_the_intact_one(coarse_beam_run):
    # Before: the step fell to 4.72e-7 s from 8.11e-7 (0.58, docs/stability.md "All cases"), and with the
    # mass-scaled bound alone to 2.70e-7 (0.35), because the stripped nodes' modes are real (power
    # iteration confirms them). With their inertia restored it stays at the spacing step (measured
    # ratio 1.0: the spacing estimate itself moves by a few per cent as the beam deforms). 0.9 leaves
    # that drift room and fails both earlier versions.
    sim, _, rows = coarse_beam_run
    t, dt, failed = rows[:, 0], rows[:, 1], rows[:, 2]
    assert failed[-1] > 300  # the crack did run: the case tests the cracked state
    intact = dt[failed == 0][1:]  # step 0 is the Taylor start
    cracked = dt[failed > 0]
    assert cracked.min() > 0.9 * intact.min()


@requires_kernel
def test_added_inertia_is_negligible_and_the_energy_balance_holds(coarse_beam_run):
    # The inertia given to stripped crack-face nodes is not in the beam's mass: it must stay a small
    # fraction of it (measured: at most 2.9e-4 of the beam's 9.9 kg, 2.9 g at 220 us) so that the
    # momentum and kinetic energy it carries do not matter, and the energy residual must stay at the
    # level of the runs before the change (1.67e-3 at 0.3 ms; 1.0e-3 at the end, 2.0e-3 at most,
    # measured here): 5e-3 flags a run made unstable.
    sim, beam_mass, rows = coarse_beam_run
    added = rows[:, 3]
    assert added.max() > 0.0  # the mechanism was used (else the first test proves nothing about it)
    assert added.max() < 1e-3 * beam_mass
    assert sim.energy_residual() < 5e-3


@requires_kernel
def test_lagged_bound_is_above_the_exact_one_and_spares_its_passes(coarse_beam_run):
    # After the first failure the step is also held below 2 / omega_S, omega_S^2 the mass-scaled
    # Gershgorin bound, two passes over the entries. The shape pass sums the same rows with the nodal
    # masses of the step before; scaled for the masses that changed by up to 5 % and summed exactly for
    # the points at nodes that lost more, they bound the exact rows from above, and where that bound
    # already allows the spacing's step the exact rows are not summed (the step is the same to the bit:
    # the default run and the paper's 1 ms compared on all variables with the build before). Here, at
    # every step of the coarse beam from its first failure to 0.3 ms at which the lagged bound was
    # made, it is compared with the exact bound of the same state: never below it (it would be if a
    # mass-changed node's points were left out: 0.986 at its lowest, checked with a scratch change),
    # and at most twice it (measured 1.0003-1.13, median 1.05), so that most steps skip (236 of 236).
    sim, _, rows = coarse_beam_run
    ratios = rows[:, 4][np.isfinite(rows[:, 4])]
    assert len(ratios) > 100 and sim.n_failed > 300
    assert ratios.min() >= 1.0
    assert ratios.max() < 2.0
    assert sim.gershgorin_skips > 0.5 * len(ratios)


@requires_kernel
def test_exact_bound_from_the_few_refusing_nodes_is_the_full_passes_to_the_bit(monkeypatch):
    # Where the lagged bound refuses the spacing's step, the exact rows are summed only for the nodes
    # whose lagged rows refuse it (one or two here; every other node's exact row lies below its lagged
    # one), in gershgorin_row_sums' order of additions. Against the reference switch (every node's
    # exact rows whenever the lagged bound refuses), the default beam to 0.3 ms: the crack has run, and
    # the few nodes' rows replaced the full pass at 183 of its 499 steps (measured with a scratch
    # counter: at 138 of the first 150 the cap they gave set the step, at 12 none of them refused it).
    # A step off by one ulp would move every position. (Summed point by point without the blocks'
    # grouping, the run came out otherwise and this test failed, the skips 137 against 146: checked
    # with a scratch change.)
    lean = default_beam_run(3e-4)
    reference = default_beam_run(3e-4, monkeypatch, exact_rows_of_few_nodes=False)
    assert lean.n_failed > 500
    assert lean.few_row_steps > 100 and reference.few_row_steps == 0
    assert lean.gershgorin_skips == reference.gershgorin_skips
    assert (lean.step, lean.time, lean.dt_min, lean.dt_max) == (reference.step, reference.time, reference.dt_min,
                                                                reference.dt_max)
    assert np.array_equal(lean.point_x, reference.point_x)
    assert np.array_equal(lean.node_momentum(), reference.node_momentum())
    assert lean.energies() == reference.energies()


# The paper's mesh (h 2 mm at the mid-section, graded to 16 mm, refined over +-3 mm) and the raised
# fracture band of README's 1 ms runs, the full model (no symmetry), to 0.135 ms: the crack starts
# at 0.086 ms and is at ~70 mm by then; ~1,060 steps, about a minute on two threads.
PAPER_FULL_MODEL = ["bodies.beam.mesh.h=0.002", "bodies.beam.mesh.h_far=0.016",
                    "bodies.beam.mesh.refine_halfwidth=0.003",
                    "materials.hsc.fracture.region.max=[0.015,0.06,0.098]", "end_time=1.35e-4"]


@requires_kernel
def test_paper_full_model_keeps_the_spacing_step_while_the_crack_runs():
    # A node on the beam's side face, left by the opening crack with 0.100 of its mass at t = 0 and one
    # intact point in its support (no failed one), was just above the stranded-node fraction of 0.1:
    # it got no inertia, and from 0.128 ms its row held the whole model's step at 7.4e-8 s, 0.58 of
    # the spacing's 1.27e-7 s, for 72 us (8,527 steps to 1 ms against the half model's 7,824;
    # docs/performance.md "Twenty-first part"). Counted as stranded now (below 0.4 of its mass and
    # held by at most 8 intact points) it takes the inertia, and the step stays within 3 % of the
    # intact one to 0.135 ms (measured 0.97 at its lowest); 0.85 leaves the spacing's own drift room
    # and fails the old rule.
    pytest.importorskip("otmfrac._core")
    model = runner.build_model(otmfrac.load_scene(BEAM, PAPER_FULL_MODEL))
    sim = model.sim
    sim.initialise()
    rows = []

    def record():
        rows.append((sim.dt, sim.n_failed))
        return True

    sim.advance(1.35e-4, record, 1)
    dt, failed = np.array(rows).T
    assert failed[-1] > 5000  # the crack has run through the refined band: the state this is about
    intact = dt[failed == 0][1:]
    assert dt[failed > 0].min() > 0.85 * intact.min()
