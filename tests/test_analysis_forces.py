"""Force peaks and the hammer's momentum balance on synthetic runs."""
import json

import numpy as np
import pytest

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis import forces


def test_peaks_of_half_sine_pulses():
    ds = fx.make_result()
    # the half-sine peaks fall on sample times, so value and time are exact to round-off
    value, when = forces.peak(ds, "impact_force")
    assert value == pytest.approx(fx.IMPACT_PEAK, rel=1e-12)
    assert when == pytest.approx(fx.IMPACT_PEAK_TIME, abs=1e-12)
    value, when = forces.peak(ds, "reaction")
    assert value == pytest.approx(fx.REACTION_PEAK, rel=1e-12)
    assert when == pytest.approx(fx.REACTION_PEAK_TIME, abs=1e-12)
    with pytest.raises(ValueError, match="name = 'tup'"):
        forces.peak(ds, "tup")
    with pytest.raises(KeyError, match="reaction_force"):
        forces.peak(fx.make_result(with_supports=False), "reaction")


@pytest.mark.parametrize("gravity", [True, False])
def test_momentum_balance_closes_for_a_consistent_hammer(gravity):
    ds = fx.make_result(gravity=gravity)
    check = forces.hammer_impulse_check(ds)
    # the fixture integrates the hammer's velocity from exactly these forces: only round-off
    # (~1e-16 of the ~11 N s impulse, summed over 400 steps) separates the two
    assert float(check["relative_difference"]) < 1e-10
    assert check.attrs["gravity"] == (9.81 if gravity else 0.0)
    assert check["impulse"].attrs["units"] == "N s"
    # the impact pulse's impulse is 2 P T / pi = 11.46 N s: the hammer loses about that momentum
    pulse = 2 * fx.IMPACT_PEAK * fx.IMPACT_DURATION / np.pi
    g = 9.81 if gravity else 0.0
    expected_end = pulse - fx.HAMMER_MASS * g * fx.END
    assert float(check["momentum_change"][-1]) == pytest.approx(expected_end, rel=1e-3)  # sampled sine: O(dt^2)


def test_momentum_balance_detects_wrong_gravity_and_missing_hammer():
    ds = fx.make_result(gravity=True)
    # checking with gravity off leaves the gravity impulse m g t unexplained
    check = forces.hammer_impulse_check(ds, gravity=0.0)
    missing = fx.HAMMER_MASS * 9.81 * fx.END
    scale = float(np.max(np.abs(check["momentum_change"])))
    assert float(check["relative_difference"]) == pytest.approx(missing / scale, rel=1e-9)
    with pytest.raises(KeyError, match="hammer"):
        forces.hammer_impulse_check(fx.make_result(with_hammer=False))
    sc = json.loads(ds.attrs["scene"])
    del sc["rigid"]["hammer"]["mass"]
    ds.attrs["scene"] = json.dumps(sc)
    with pytest.raises(ValueError, match="rigid.hammer.mass"):
        forces.hammer_impulse_check(ds)
