"""Crack front, crack speed, initiation and mean speeds on synthetic fronts with known speeds."""
import numpy as np
import pytest

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis import crack

T_INIT = fx.T_CONTACT + fx.T_INIT_AFTER_CONTACT
T_KINK = T_INIT + (fx.Z_KINK - fx.Z_FIRST) / fx.SPEED_FAST
T_TOP = T_KINK + (fx.Z_TOP - fx.Z_KINK) / fx.SPEED_SLOW


def test_front_is_running_maximum_and_nan_before_initiation():
    ds = fx.make_result()
    t = ds["time"].values
    tip = ds["crack_tip_height"].values.copy()
    # a dip: the highest failed point leaves the notch band for a few samples
    dip = (t > T_KINK) & (t < T_KINK + 10e-6)
    tip[dip] = 0.055
    ds["crack_tip_height"] = ("time", tip)
    front = crack.crack_front(ds).values
    assert np.all(np.isnan(front[t < T_INIT - 1e-9]))
    assert np.all(np.diff(front[t >= T_INIT - 1e-9]) >= 0)
    # the dip is bridged by the height reached just before it
    k_before = np.flatnonzero(dip)[0] - 1
    assert np.all(front[dip] == tip[k_before])
    assert crack.crack_front(ds).attrs["units"] == "m"


def test_speed_of_piecewise_linear_front():
    ds = fx.make_result()
    window = 20e-6
    t = ds["time"].values
    v = crack.crack_speed(ds, window).values
    # a local linear fit is exact where the window sees one straight piece: 400 m/s up to the
    # kink, 100 m/s after it, 0 once the front has reached the top; 1e-6 is fit round-off
    margin = window / 2 + 1e-9
    fast = (t > T_INIT - 1e-9) & (t < T_KINK - margin)
    slow = (t > T_KINK + margin) & (t < T_TOP - margin)
    done = t > T_TOP + margin
    assert fast.sum() >= 5 and slow.sum() >= 50
    np.testing.assert_allclose(v[fast], fx.SPEED_FAST, rtol=1e-6)
    np.testing.assert_allclose(v[slow], fx.SPEED_SLOW, rtol=1e-6)
    np.testing.assert_allclose(v[done], 0.0, atol=1e-6)
    assert np.all(np.isnan(v[t < T_INIT - 1e-9]))
    # across the kink the fit blends the two speeds, never leaving their range
    blend = (t >= T_KINK - margin) & (t <= T_KINK + margin)
    assert np.all((v[blend] <= fx.SPEED_FAST * (1 + 1e-9)) & (v[blend] >= fx.SPEED_SLOW * (1 - 1e-9)))


def test_speed_of_staircase_front():
    # a run's front advances in steps of the point spacing (2 mm); the fitted speed then
    # oscillates about the true one. The staircase error alternates in sign along the front, so
    # averaged over each straight piece it cancels up to the partial steps at the piece's ends:
    # 5 % holds with a window of at least two step periods (5 us at 400 m/s, 20 us at 100 m/s)
    ds = fx.make_result()
    t = ds["time"].values
    tip = ds["crack_tip_height"].values
    ds["crack_tip_height"] = ("time", np.floor(tip / 0.002 + 1e-9) * 0.002)
    window = 40e-6
    v = crack.crack_speed(ds, window).values
    margin = window / 2 + 1e-9
    fast = (t > T_INIT + margin) & (t < T_KINK - margin)
    slow = (t > T_KINK + margin) & (t < T_TOP - margin)
    assert np.mean(v[fast]) == pytest.approx(fx.SPEED_FAST, rel=0.05)
    assert np.mean(v[slow]) == pytest.approx(fx.SPEED_SLOW, rel=0.05)
    # and pointwise the slope error of a least-squares line through a staircase of step dz is at
    # most ~1.5 dz / window (|deviation| <= dz / 2 over a uniform window): 75 m/s here
    assert np.max(np.abs(v[slow] - fx.SPEED_SLOW)) < 1.5 * 0.002 / window


def test_contact_and_initiation_times():
    ds = fx.make_result()
    # both events fall on sample times in the fixture, so equality holds to round-off (1e-12 s)
    assert crack.first_contact_time(ds) == pytest.approx(fx.T_CONTACT, abs=1e-12)
    assert crack.initiation_time(ds) == pytest.approx(fx.T_INIT_AFTER_CONTACT, abs=1e-12)
    assert crack.initiation_time(ds, relative=False) == pytest.approx(T_INIT, abs=1e-12)
    assert np.isnan(crack.initiation_time(fx.make_result(with_crack=False)))
    # without a hammer there is no contact to measure from
    with pytest.raises(KeyError, match="impact_force"):
        crack.initiation_time(fx.make_result(with_hammer=False))
    with pytest.raises(ValueError, match="threshold"):
        crack.first_contact_time(ds, threshold=2.0)


def test_mean_crack_speeds():
    ds = fx.make_result()
    # the front first appears at 52 mm (above z0 = 50 mm), so t(z0) is the initiation time; it
    # then needs 18 mm / 400 m/s + 20 mm / 100 m/s to reach 90 mm. Linear interpolation of a
    # piecewise-linear front is exact, hence the 1e-9 tolerance
    expected = 0.040 / ((fx.Z_KINK - fx.Z_FIRST) / fx.SPEED_FAST + (0.090 - fx.Z_KINK) / fx.SPEED_SLOW)
    assert crack.mean_crack_speed(ds) == pytest.approx(expected, rel=1e-9)
    assert crack.mean_crack_speed(ds, 0.055, 0.065) == pytest.approx(fx.SPEED_FAST, rel=1e-9)
    assert crack.mean_crack_speed(ds, 0.075, 0.095) == pytest.approx(fx.SPEED_SLOW, rel=1e-9)
    # the first 10 mm of growth (52 -> 62 mm) all run at the fast speed
    assert crack.initial_crack_speed(ds, 0.010) == pytest.approx(fx.SPEED_FAST, rel=1e-9)
    assert np.isnan(crack.mean_crack_speed(ds, 0.05, 0.2))      # the beam is only 100 mm deep
    assert np.isnan(crack.mean_crack_speed(fx.make_result(with_crack=False)))
    with pytest.raises(ValueError, match="z1"):
        crack.mean_crack_speed(ds, 0.09, 0.05)
