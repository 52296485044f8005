"""The drop-weight scene at a coarse resolution: conservation and where the crack starts."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import otmfrac
from otmfrac.analysis.forces import hammer_impulse_check

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

SCENE = Path(__file__).resolve().parents[1] / "experiments" / "scenes" / "drop_weight_hsc.yaml"


@pytest.fixture(scope="module")
def coarse_run():
    # The scene's default (h = 10 mm, 2.64 m/s) to 0.16 ms: the crack starts at about 0.14 ms.
    # (At h = 15 mm the top of the fracture band, 10 mm under the loaded face, lies within one
    # spacing of the tup, and the first failures come from there: README, "Drop-weight scene".)
    scene = otmfrac.load_scene(SCENE, ["end_time=1.6e-4", "output.snapshots=2", "output.fields=[failed]"])
    return otmfrac.run(scene, progress=False)


@pytest.mark.slow
def test_hammer_momentum_change_equals_impulse_of_impact_force(coarse_run):
    # The kernel records the exact impulse it gives the hammer each step, and the hammer moves under
    # that and gravity only: M (v(t) - v(0)) = int F dt + M g t. The stored velocity is the leapfrog
    # half-step one, so gravity's share is off by M g dt / 2 (120.6 * 9.81 * 2e-7 / 2 ~ 1e-4 N s)
    # against a momentum change of tens of N s: 1e-4 relative bounds that with margin.
    check = hammer_impulse_check(coarse_run)
    assert float(np.abs(check["relative_difference"]).max()) < 1e-4


@pytest.mark.slow
def test_energy_balance_closes_with_fracture(coarse_run):
    # Kinetic + rigid kinetic + strain + contact + fracture - external work stays constant; the
    # residual over the largest energy in play (the hammer's 420 J) stays below 1 %, the bound the
    # kernel tests hold elastic runs to, even though points fail.
    assert int(coarse_run.n_failed.values[-1]) > 0
    assert coarse_run.fracture_energy.values[-1] > 0
    assert float(coarse_run.energy_error.max()) < 0.01


@pytest.mark.slow
def test_energy_balance_holds_while_the_crack_runs_under_the_tup(coarse_run):
    # From about 0.13 ms the crack runs up under the tup, where the nodes in contact with the hammer
    # lose mass (supports cut) and take it back (the stripped nodes' inertia) from one step to the
    # next. A penalty spring's stiffness is fixed for the length of its contact (from the node's mass
    # when it began), so it holds only the work done on it. With springs that followed the current
    # mass, a node whose mass tripled in one step tripled its spring's energy: the balance gained
    # 0.33 J in that step and stood at 2.9e-3 at 0.16 ms (docs/contact.md "Spring stiffness"); with
    # fixed springs its largest value to 0.16 ms is 1.4e-4. 5e-4 separates the two by a factor of
    # three or more either way.
    crack_top = coarse_run.crack_tip_height.values
    assert np.nanmax(crack_top) > 0.09  # the crack reached the tup's zone in this run
    assert float(np.abs(coarse_run.energy_error.values).max()) < 5e-4


@pytest.mark.slow
def test_crack_starts_at_the_notch_tip(coarse_run):
    # The first points to fail sit in the ligament just above the notch tip (z = 50 mm), within two
    # spacings of it; all failed points lie in the fracture band (|x| <= 15 mm) or within the two
    # spacings a support reaches beyond it (points the crack cut off), not at the supports.
    failed = coarse_run.failed.isel(snapshot_time=-1).values.astype(bool)
    x0 = coarse_run.point_x0.values
    first_time = float(coarse_run.time[np.argmax(coarse_run.n_failed.values > 0)])
    assert first_time < 1.6e-4
    z_tip = coarse_run.crack_tip_height.values
    first_height = z_tip[np.isfinite(z_tip)][0]
    h = 0.010
    assert 0.05 <= first_height < 0.05 + 2 * h
    assert np.all(np.abs(x0[failed, 0]) < 0.015 + 2 * h)
