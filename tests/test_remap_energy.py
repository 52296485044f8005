"""The re-lumping's energy, `remap_energy` (variables.py; core/src/solver.cpp, the momentum transfer).

Each step the nodal masses are lumped again from the points under the new shape functions, and the
momentum the points carry moves with the mass (l_a += sum_p m_p v_p (N_new - N_old)). That transfer
conserves momentum but not kinetic energy: where the velocity varies across a support it removes a
little, as the grid transfers of PIC/FLIP schemes do. The kernel measures it as the kinetic energy of
the half-step momenta just before and after the transfer, at one configuration. Compared here:
- with the term, the energy balance of the drop-weight beam stops drifting while the beam rings and
  the hammer pushes: the drift it showed without the term was this loss;
- a body in rigid translation has no such loss (every node moves at one velocity: the mass moved
  sums to zero, and so does its kinetic energy).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import otmfrac
from otmfrac import variables

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

SCENES = Path(__file__).resolve().parents[1] / "experiments" / "scenes"


def balance(ds, with_remap: bool) -> np.ndarray:
    terms = [k for k in variables.ENERGY_TERMS if k in ds and (with_remap or k != "remap_energy")]
    total = sum(variables.ENERGY_TERMS[k] * ds[k].values for k in terms)
    largest = max(float(np.abs(ds[k].values).max()) for k in terms)
    return (total - total[0]) / largest


def test_remap_term_removes_the_drift_of_the_drop_weight_balance():
    # h 15 mm (the default study's coarsest beam), 0.9 ms: the crack has run by 0.3 ms; from then on
    # the cracked beam rings under the hammer. Measured (h 15 mm): the balance without the term drifts
    # by 1.0 % of the largest energy from 0.3 to 0.9 ms, with it by 0.02 %; remap_energy 5.9 J, 1.4 %.
    # With the shape functions solved at every step (resolve_strain 0): the scheme whose every step
    # re-lumps every point; kept functions re-lump only the points that solve, and lose less.
    scene = otmfrac.load_scene(SCENES / "drop_weight_hsc.yaml", [
        "bodies.beam.mesh.h=0.015", "bodies.beam.mesh.h_far=0.015", "end_time=9e-4", "output.interval=5e-5",
        "output.snapshots=0", "output.fields=[]", "lme.resolve_strain=0"])
    ds = otmfrac.run(scene, progress=False, threads=1)
    t = ds.time.values
    late = t >= 3e-4
    drift_without = np.ptp(balance(ds, False)[late])
    drift_with = np.ptp(balance(ds, True)[late])
    # The loss is a loss (positive), and it is what drifted: a tenth of the drift is left at most
    # (measured about a fiftieth; the factor 10 leaves room for other meshes of this beam).
    assert float(ds.remap_energy.values[-1]) > 0
    assert drift_without > 0.003
    assert drift_with < 0.1 * drift_without
    # the stored residual is the one with the term
    np.testing.assert_allclose(ds.energy_error.values[-1], abs(balance(ds, True)[-1]), rtol=1e-9)


def test_rigid_translation_has_no_remap_loss():
    # The free-flying box: every node at one velocity. Its kinetic energy is about 1 J; anything above
    # round-off (1e-12 of it) would be a transfer that does not conserve a uniform motion's energy.
    scene = otmfrac.load_scene(SCENES / "box_free_flight.yaml", ["output.snapshots=0", "output.fields=[]"])
    ds = otmfrac.run(scene, progress=False, threads=1)
    ke = float(ds.kinetic_energy.values.max())
    assert ke > 0
    assert np.abs(ds.remap_energy.values).max() < 1e-12 * ke
