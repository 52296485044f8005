"""Contact dashpots (`contact.damping_ratio`, docs/contact.md "Damping").

The penalty spring of each contact node rings at its own period (omega dt0 = sqrt(penalty), about
11 steps): the contact force then oscillates about the 1D plateau by tens of per cent. A dashpot of
damping ratio zeta in parallel with each spring removes that ringing. What it dissipates is recorded
(`contact_dissipation`) and enters the energy balance. Compared here, on the nu = 0 bar on a rigid
wall (experiments/scenes/bar_impact.yaml), with the 1D solution: the plateau rho c A v, the size of
the ringing, and the energy balance with and without the dashpots' work.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import otmfrac
from otmfrac.errors import SceneError
from otmfrac.scene import scene_from_mapping

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

BAR = Path(__file__).resolve().parents[1] / "experiments/scenes/bar_impact.yaml"


def bar_run(zeta):
    # h = 10 mm keeps the run to about a second; sampling at 0.1 us (a sixth of the step) resolves
    # the spring's period of about 11 steps instead of averaging it away.
    scene = otmfrac.load_scene(BAR, ["bodies.bar.mesh.h=0.01", "output.interval=1e-7", "output.snapshots=0",
                                     "output.fields=[]", f"contact.damping_ratio={zeta}"])
    ds = otmfrac.run(scene, progress=False, threads=1)
    mat = scene.materials["steel"]
    c = np.sqrt(mat.youngs_modulus / mat.density)
    plateau = mat.density * c * 0.02 * 0.02 * 5.0
    t = ds.time.values
    force = -ds.contact_force.sel(rigid="wall", xyz="z").values
    # the middle of the contact, away from the smeared arrival and release of the wave
    middle = (t > 0.2 * 0.4 / c) & (t < 0.8 * 0.4 / c)
    return ds, force[middle], plateau


def test_dashpots_remove_the_ringing_keep_the_plateau_and_close_the_energy_balance():
    undamped, f0, plateau = bar_run(0.0)
    damped, f1, _ = bar_run(0.2)
    ringing0 = np.std(f0) / np.mean(f0)
    ringing1 = np.std(f1) / np.mean(f1)
    # Measured 0.22 undamped and 0.006 at zeta = 0.2: demand at least five times less.
    assert ringing0 > 0.1
    assert ringing1 < ringing0 / 5
    # The dashpots act on the spring's relative motion, not on the wave: the plateau stays the 1D
    # one (measured +0.05 %; the 1 % tolerance is the undamped bar test's scale at this h).
    assert abs(np.median(f1) / plateau - 1) < 0.01
    # An elastic contact stores no dissipation variable; a damped one records a positive work.
    assert "contact_dissipation" not in undamped
    dissipated = float(damped.contact_dissipation.values[-1])
    ke0 = float(damped.kinetic_energy.values[0])
    assert 0 < dissipated < 0.05 * ke0   # measured 1.7 % of the impact energy
    # The balance closes with it (residual 0.38 % measured, 0.18 % undamped; the same 1 % as the
    # bar test) and would not without it: the dissipated energy is several times that residual.
    residual = float(damped.energy_error.values.max())
    assert residual < 0.01
    assert dissipated > 3 * residual * ke0
    # A dashpot only takes energy out; in the discrete kick its work over a sample can dip where a
    # node leaves the wall within the step (measured: by 0.1 % of the total at most), never by much.
    assert np.all(np.diff(damped.contact_dissipation.values) >= -0.01 * dissipated)


def test_damped_contact_between_bodies_conserves_momentum_and_energy():
    # Two identical nu = 0 steel bars, each at 5 m/s towards the other (tests/test_deformable_contact.py):
    # the dashpot forces are equal and opposite like the springs', so the total momentum stays zero
    # to round-off, and the balance closes with their work counted.
    half = 0.01
    steel = {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.0}
    scene = scene_from_mapping({
        "name": "two-bars-damped", "end_time": 4e-5, "cfl": 0.3, "contact": {"damping_ratio": 0.2},
        "materials": {"steel": steel},
        "bodies": {
            "a": {"material": "steel", "mesh": {"h": 0.01}, "velocity": [0, 0, 5.0],
                  "geometry": {"type": "box", "min": [-half, -half, -0.1], "max": [half, half, 0.0]}},
            "b": {"material": "steel", "mesh": {"h": 0.01}, "velocity": [0, 0, -5.0],
                  "geometry": {"type": "box", "min": [-half, -half, 0.0], "max": [half, half, 0.1]}}},
        "output": {"interval": 5e-7, "snapshots": 1, "fields": ["velocity"]}})
    ds = otmfrac.run(scene, progress=False, threads=1)
    dissipated = float(ds.contact_dissipation.values[-1])
    ke0 = float(ds.kinetic_energy.values[0])
    assert dissipated > 0
    assert float(ds.energy_error.values.max()) < 0.01
    # momentum of the lumped point masses (equal masses per point on the two identical lattices)
    v = ds.velocity.isel(snapshot_time=-1).sel(xyz="z").values
    assert abs(v.mean()) < 1e-9 * 5.0
    assert dissipated < 0.05 * ke0


@pytest.mark.parametrize("value", [-0.1, 1.5])
def test_damping_ratio_outside_zero_to_one_is_a_scene_error(value):
    # Above 1 the explicit step of a damped spring needs omega dt <= 2 (sqrt(1 + zeta^2) - zeta),
    # which the default spring no longer meets near zeta = 1.6: refused before any computation.
    with pytest.raises(SceneError, match="contact.damping_ratio"):
        otmfrac.load_scene(BAR, [f"contact.damping_ratio={value}"])


@pytest.mark.parametrize("zeta", [0.0, 0.2])
def test_runner_and_analysis_read_one_list_of_energy_terms(zeta):
    # The runner's energy_error and otmfrac.analysis.energy both sum variables.ENERGY_TERMS; with
    # dashpots (contact_dissipation stored) and without (left out, taken as zero) they must agree at
    # the end of the run, where the runner's largest-energy-so-far is the whole run's largest. Each
    # sums the same stored float64 series, so only round-off (1e-12 of the residual's unit) separates them.
    from otmfrac.analysis.energy import energy_balance
    ds, _, _ = bar_run(zeta)
    eb = energy_balance(ds)
    assert float(eb["residual"].values[-1]) == pytest.approx(float(ds.energy_error.values[-1]), abs=1e-12)
    assert ("contact_dissipation" in ds) == (zeta > 0)
    # a term left out of one of the two sums would show here: the dashpots' work is 1.7 % of the
    # impact energy and the residual with it 0.4 % (test above)
    assert float(ds.energy_error.values[-1]) < 0.01


def test_kernel_energies_are_keyed_by_the_registry():
    # The kernel's sim.energies() names its terms as variables.ENERGY_TERMS does, so the runner's
    # sampler and the scripts read the balance by the registry alone: a term added to one and not the
    # other, or renamed in one, fails here. The balance summed from the dict with the registry's
    # signs must give the kernel's own residual (Energies::total against its t = 0 value, over the
    # largest term seen at any step), step by step through the impact, up to round-off; a wrong sign
    # would be off by the size of that term (the bar's kinetic energy moves into strain energy).
    from otmfrac import runner
    from otmfrac.variables import ENERGY_TERMS
    sim = runner.build_model(otmfrac.load_scene(BAR)).sim
    sim.initialise()
    e0 = sim.energies()
    assert set(e0) == set(ENERGY_TERMS)
    total0 = sum(sign * e0[k] for k, sign in ENERGY_TERMS.items())
    scale = max(abs(v) for v in e0.values())
    for _ in range(40):
        sim.advance(sim.time + 0.5 * sim.dt_next)  # one step
        e = sim.energies()
        scale = max(scale, max(abs(v) for v in e.values()))
        total = sum(sign * e[k] for k, sign in ENERGY_TERMS.items())
        assert abs(total - total0) / scale == pytest.approx(sim.energy_residual(), abs=1e-12)
    assert e["strain_energy"] > 1e-3 * scale  # the impact has begun: the terms are not all constant
