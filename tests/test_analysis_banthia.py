"""Banthia's generalised inertial load, bending load and fracture energy on synthetic inputs."""
import json

import numpy as np
import pytest
import xarray as xr

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis import banthia


def test_inertial_load_hand_value():
    # by hand: 2368 * 0.01 * 1000 * (0.3/3 + 8 * 0.06^3 / (3 * 0.3^2)) = 23680 * (0.1 + 0.0064) = 2519.552 N
    assert banthia.generalised_inertial_load(1000.0, 2368.0, 0.01, 0.3, 0.06) == pytest.approx(2519.552, rel=1e-12)
    # no overhang: the linear-profile factor is l/3 alone
    assert banthia.generalised_inertial_load(1.0, 1.0, 1.0, 3.0, 0.0) == pytest.approx(1.0, rel=1e-12)
    # DataArray in, DataArray with units out
    da = banthia.generalised_inertial_load(xr.DataArray([0.0, 1000.0], dims="time"), 2368.0, 0.01, 0.3, 0.06)
    assert da.attrs["units"] == "N" and float(da[1]) == pytest.approx(2519.552, rel=1e-12)


@pytest.mark.parametrize("key,args", [("density", (1.0, -1.0, 0.01, 0.3, 0.06)),
                                      ("span", (1.0, 2368.0, 0.01, 0.0, 0.06)),
                                      ("overhang", (1.0, 2368.0, 0.01, 0.3, -0.01))])
def test_inertial_load_rejects_bad_input(key, args):
    with pytest.raises(ValueError, match=key):
        banthia.generalised_inertial_load(*args)


def test_beam_parameters_from_scene():
    p = banthia.beam_parameters(fx.make_result())
    # span from the support centres at +-0.15 m, overhang (0.42 - 0.30) / 2, B D, B (D - a0)
    assert p["span"] == pytest.approx(0.30, rel=1e-12)
    assert p["overhang"] == pytest.approx(0.06, rel=1e-12)
    assert p["area"] == pytest.approx(0.01, rel=1e-12)
    assert p["ligament_area"] == pytest.approx(0.005, rel=1e-12)
    assert p["density"] == 2368.0
    assert p["fracture_energy_input"] == 141.0
    assert p["impact_speed"] == pytest.approx(2.64, rel=1e-12)
    assert p["hammer_mass"] == 120.6


def test_beam_parameters_without_supports_names_the_problem():
    with pytest.raises(KeyError, match="support"):
        banthia.beam_parameters(fx.make_result(with_supports=False))


def test_constant_load_over_linear_displacement_is_load_times_displacement():
    load, speed = 12.0e3, 3.0
    ds = fx.constant_load_dataset(load, speed)
    u = ds["load_line_displacement"].values
    for variant in ("bending", "reaction"):
        for rule in ("trapezoid", "interval_mean"):
            out = banthia.banthia_energy(ds, variant, smoothing_time=10e-6, rule=rule)
            # a linear deflection has zero acceleration, so P_b = P_t; the area of a rectangle is
            # P u with either rule; 1e-9 relative covers the cumulative-sum round-off
            np.testing.assert_allclose(out["energy"].values, load * u, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(out["specific_energy"].values, load * u / 0.005, rtol=1e-9, atol=1e-9)
            assert out["specific_energy"].attrs["units"] == "J m-2"


def test_rules_differ_as_documented_for_a_ramp():
    # P = k t against u = v t: the exact area is k v t^2 / 2, which the trapezoid reproduces; the
    # interval-mean rule reads P_k as the mean over the interval ending at t_k and so adds
    # k v t dt / 2 (here the synthetic P_k is the end value, not the interval mean)
    ds = fx.constant_load_dataset(0.0, 2.0, n=51, dt=1e-6)
    t = ds["time"].values
    k = 1e9
    ds["reaction_force"] = ("time", k * t)
    trap = banthia.banthia_energy(ds, "reaction", rule="trapezoid")["energy"].values
    mean = banthia.banthia_energy(ds, "reaction", rule="interval_mean")["energy"].values
    np.testing.assert_allclose(trap, k * 2.0 * t ** 2 / 2, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(mean, k * 2.0 * (t ** 2 / 2 + t * 1e-6 / 2), rtol=1e-9, atol=1e-15)


def test_midspan_acceleration_and_bending_load_of_a_quadratic_deflection():
    ds = fx.make_result()
    window = 20e-6
    a = banthia.midspan_acceleration(ds, window)
    t = ds["time"].values
    # the deflection is 0.5 a t^2 after contact and 0 before; the local quadratic fit is exact
    # wherever its window lies on one side of the kink at contact (1e-6 relative: round-off of
    # a fit to values ~1e-7 m)
    away = np.abs(t - fx.T_CONTACT) > window / 2 + 1e-9
    after = away & (t > fx.T_CONTACT)
    np.testing.assert_allclose(a.values[after], fx.MIDSPAN_ACCEL, rtol=1e-6)
    np.testing.assert_allclose(a.values[away & (t < fx.T_CONTACT)], 0.0, atol=1e-6)
    assert a.attrs["units"] == "m s-2"
    pb = banthia.bending_load(ds, window)
    inertial = 2368.0 * 0.01 * fx.MIDSPAN_ACCEL * (0.1 + 8 * 0.06 ** 3 / (3 * 0.09))   # 5039.1 N by hand
    np.testing.assert_allclose(pb.values[after], ds["impact_force"].values[after] - inertial, rtol=1e-6, atol=1e-3)


def test_too_short_smoothing_window_is_rejected():
    with pytest.raises(ValueError, match="smoothing_time"):
        banthia.midspan_acceleration(fx.make_result(), smoothing_time=1e-6)


def test_unknown_load_variant_is_rejected():
    with pytest.raises(ValueError, match="load = 'tup'"):
        banthia.banthia_energy(fx.make_result(), load="tup")


def test_banthia_table():
    runs = [fx.make_result(impact_speed=v) for v in (1.76, 2.64)]
    table = banthia.banthia_table(runs, ["slow", "fast"])
    assert list(table.index) == ["slow", "fast"]
    np.testing.assert_allclose(table["impact_speed"], [1.76, 2.64], rtol=1e-12)
    # the synthetic crack dissipates G_c over the full ligament by the end, so the simulation's
    # own G_F equals the input 141 J/m^2 (round-off only)
    np.testing.assert_allclose(table["G_F_dissipated"], 141.0, rtol=1e-12)
    assert np.all(table["G_c"] == 141.0)
    for variant in ("bending", "reaction"):
        # ratio is by definition G_F / G_F_dissipated
        np.testing.assert_allclose(table[f"ratio_{variant}"], table[f"G_F_{variant}"] / 141.0, rtol=1e-12)
        assert np.all(np.isfinite(table[f"G_F_{variant}"]))
    # the reaction variant is the reaction force integrated against the load-line displacement
    direct = banthia.banthia_energy(runs[1], "reaction")["specific_energy"].values[-1]
    assert table.loc["fast", "G_F_reaction"] == pytest.approx(direct, rel=1e-12)
    assert table.attrs["units"]["G_F_bending"] == "J m-2"
    with pytest.raises(ValueError, match="labels"):
        banthia.banthia_table(runs, ["only one"])


def test_notch_deeper_than_beam_is_rejected():
    ds = fx.make_result()
    sc = json.loads(ds.attrs["scene"])
    sc["bodies"]["beam"]["geometry"]["notch_depth"] = 0.12
    ds.attrs["scene"] = json.dumps(sc)
    with pytest.raises(ValueError, match="notch_depth"):
        banthia.beam_parameters(ds)


def test_banthia_table_tolerates_a_run_without_supports():
    # a sweep may hold a run that is not a three-point bend: its row is NaN where the span or
    # the reaction is needed, the impact speed still comes from the hammer's initial velocity
    table = banthia.banthia_table([fx.make_result(with_supports=False), fx.make_result()], ["free", "bend"])
    assert np.isnan(table.loc["free", "G_F_bending"]) and np.isnan(table.loc["free", "G_F_dissipated"])
    assert table.loc["free", "impact_speed"] == pytest.approx(2.64, rel=1e-12)
    assert table.loc["bend", "G_F_dissipated"] == pytest.approx(141.0, rel=1e-12)
