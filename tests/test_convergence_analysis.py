"""otmfrac.analysis.convergence on synthetic inputs with known answers, and the LEFM helpers."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from otmfrac.analysis import convergence as cv
from otmfrac.analysis import lefm


def _model(h, q0=2.0, c=0.7, p=1.6):
    return q0 + c * np.asarray(h, dtype=float) ** p


# ---------------------------------------------------------------------------------------------
# Orders and Richardson
# ---------------------------------------------------------------------------------------------

def test_observed_order_recovers_p_and_c_of_a_power_law():
    # |e| = C h^p exactly: the log-log least-squares line returns p and C to round-off (1e-12).
    h = np.array([0.01, 0.008, 0.0066667, 0.005, 0.004])
    p, c = cv.observed_order(h, 3.0 * h ** 1.5)
    assert p == pytest.approx(1.5, rel=1e-12)
    assert c == pytest.approx(3.0, rel=1e-10)


def test_observed_order_skips_zero_and_nan_and_needs_two_levels():
    # The finest level against itself has error 0 and a failed run NaN: both are left out, and
    # the order of the remaining exact power law is unchanged; one usable level gives NaN.
    h = np.array([0.04, 0.02, 0.01, 0.005])
    e = 0.5 * h ** 2
    e[1], e[3] = np.nan, 0.0
    assert cv.observed_order(h, e)[0] == pytest.approx(2.0, rel=1e-12)
    assert np.isnan(cv.observed_order([0.02, 0.01], [1.0, 0.0])[0])


def test_richardson_with_unequal_refinement_ratios_returns_p_and_q0():
    # q(h) = q0 + c h^p on three levels with ratios 1.5 and 1.25 (not 2): the three-level model is
    # solved exactly, so p and q0 come back to the bisection tolerance (1e-9 relative). A solver
    # that assumed a ratio of 2 would return p = log((q1-q2)/(q2-q3)) / log 2, far from 1.6.
    h = np.array([0.015, 0.01, 0.008])
    rich = cv.richardson(h, _model(h))
    assert rich["p"] == pytest.approx(1.6, rel=1e-9)
    assert rich["q0"] == pytest.approx(2.0, rel=1e-9)
    assert rich["h"] == (0.015, 0.01, 0.008)


def test_richardson_uses_the_three_finest_levels_in_any_order():
    # Five levels given shuffled, the coarsest one off the model: only the three finest count.
    h = np.array([0.004, 0.02, 0.0066667, 0.005, 0.01])
    q = _model(h, q0=-1.0, c=5.0, p=2.0)
    q[1] += 10.0
    rich = cv.richardson(h, q)
    assert rich["h"] == (0.0066667, 0.005, 0.004)
    assert rich["p"] == pytest.approx(2.0, rel=1e-9)
    assert rich["q0"] == pytest.approx(-1.0, rel=1e-9)


def test_richardson_refuses_oscillating_or_diverging_levels():
    # Differences of opposite signs (oscillation) or growing with refinement (divergence) have
    # no positive order: NaN rather than a meaningless extrapolation.
    h = [0.02, 0.01, 0.005]
    assert np.isnan(cv.richardson(h, [1.0, 1.2, 1.1])["q0"])
    assert np.isnan(cv.richardson(h, [1.0, 1.1, 1.4])["p"])
    with pytest.raises(ValueError, match="need three"):
        cv.richardson([0.02, 0.01], [1.0, 1.1])


def test_richardson_refuses_orders_outside_the_asymptotic_range():
    # q = 1 + h^0.2 converges monotonically but so slowly that extrapolating from three levels
    # would be a guess (an order of 0.04 put a crack initiation time at -1 ms): no reference.
    h = np.array([0.009, 0.0067, 0.005])
    assert np.isnan(cv.richardson(h, 1.0 + h ** 0.2)["q0"])
    # the drop-weight's dissipated energy (J) at 9 / 6.7 / 5 mm extrapolates below zero: refused
    assert np.isnan(cv.richardson(h, [5.93, 3.65, 2.17])["q0"])
    # the same levels with a second-order error are accepted and give q0 back
    assert cv.richardson(h, 1.0 + 50.0 * h ** 2)["q0"] == pytest.approx(1.0, rel=1e-9)


def test_convergence_table_against_richardson_and_cost_slope():
    # Four levels of the model and wall times ~ h^-4 (points ~ h^-3, steps ~ h^-1): the reference
    # is the extrapolated q0, the errors are c h^p, the order in h is p and the slope against wall
    # time is -p / 4 (all to 1e-8: the bisection's q0 error enters the finest errors).
    h = np.array([0.012, 0.009, 0.0067, 0.005])
    wall = 2e-8 * h ** -4.0
    table, info = cv.convergence_table(h, _model(h), wall, "richardson")
    assert info["reference_kind"] == "richardson"
    assert info["reference"] == pytest.approx(2.0, rel=1e-9)
    assert np.allclose(table["error"], 0.7 * h ** 1.6, rtol=1e-6)
    assert info["order_h"] == pytest.approx(1.6, rel=1e-6)
    assert info["order_cost"] == pytest.approx(-0.4, rel=1e-6)
    assert list(table["h"]) == sorted(h, reverse=True)
    assert info["error_monotone"] is True


def test_a_slope_through_errors_that_do_not_fall_at_every_level_is_flagged():
    # The Griffith levels of the convergence study (relative errors -17.3, -8.8, -9.4, -0.3 % at
    # 12.5 / 10 / 8 / 6.7 mm): the log-log fit gives a slope, but the error rises from 10 to 8 mm,
    # so it is not an order of convergence and the table says so.
    h = np.array([0.0125, 0.01, 0.008, 0.0067])
    exact = 3167.9
    q = exact * (1 + np.array([-0.173, -0.088, -0.094, -0.003]))
    table, info = cv.convergence_table(h, q, np.array([248.0, 1053.0, 2840.0, 4538.0]), "analytic", exact)
    assert np.isfinite(info["order_h"])
    assert info["error_monotone"] is False


def test_convergence_table_falls_back_to_the_finest_and_says_so():
    # Oscillating levels: Richardson fails, the finest run becomes the reference, its own error
    # is 0 and reference_kind records the fallback; 'analytic' without a value is an error.
    table, info = cv.convergence_table([0.02, 0.01, 0.005], [1.0, 1.2, 1.1], [1, 2, 4], "richardson")
    assert info["reference_kind"] == "finest" and info["reference"] == 1.1
    assert table["error"].iloc[-1] == 0.0
    with pytest.raises(ValueError, match="finite exact value"):
        cv.convergence_table([0.02, 0.01], [1.0, 1.1], [1, 2], "analytic")
    with pytest.raises(ValueError, match="expected one of"):
        cv.convergence_table([0.02, 0.01], [1.0, 1.1], [1, 2], "best")


def test_case_summary_of_a_parameter_sweep_has_no_order_in_the_parameter():
    # A cfl sweep against an analytic value: relative errors are (q - exact) / exact, order_h is
    # NaN (cfl is not a spacing), and Richardson is refused for it.
    values = pd.DataFrame({"cfl": [0.1, 0.2, 0.4], "q": [1.01, 1.02, 1.04], "exact_q": [1.0] * 3,
                           "wall_time": [4.0, 2.0, 1.0], "n_points": [10] * 3, "n_steps": [40, 20, 10]})
    cv.QUANTITIES["q"] = cv.Quantity("N", "test quantity", lambda ds: 0.0, lambda ds: 1.0)
    try:
        out = cv.case_summary(values, "cfl", ["q"], "analytic", order=False)
        assert np.allclose(out["relative_error"], [0.04, 0.02, 0.01])
        assert out["order_h"].isna().all()
        # error proportional to cfl, wall time inversely: slope -1 against wall time
        assert out["order_cost"].iloc[0] == pytest.approx(-1.0, rel=1e-9)
        with pytest.raises(ValueError, match="needs a spacing"):
            cv.case_summary(values, "cfl", ["q"], "richardson", order=False)
    finally:
        del cv.QUANTITIES["q"]


# ---------------------------------------------------------------------------------------------
# Bar quantities on a synthetic 1D rod-impact record
# ---------------------------------------------------------------------------------------------

_BAR_SCENE = {
    "materials": {"steel": {"density": 7850.0, "youngs_modulus": 200e9, "poisson_ratio": 0.0}},
    "bodies": {"bar": {"material": "steel", "velocity": [0, 0, -5.0],
                       "geometry": {"type": "box", "min": [-0.01, -0.01, 0.0], "max": [0.01, 0.01, 0.2]}}},
    "gauges": [{"name": "mid", "position": [0.01, 0.0, 0.1], "direction": [0, 0, 1]},
               {"name": "near", "position": [0.01, 0.0, 0.05], "direction": [0, 0, 1]},
               {"name": "far", "position": [0.01, 0.0, 0.15], "direction": [0, 0, 1]}],
}
_GAUGE_Z = {"mid": 0.1, "near": 0.05, "far": 0.15}


def _bar_record(c=5000.0, dt=2.5e-7, t_end=1.2e-4, launch=0.0):
    """The exact 1D history sampled as the kernel stores it: the force as the mean over each
    interval (t_{k-1}, t_k], the gauge strain at the sample time; `launch` (s) delays the front at
    every gauge, as the penalty contact's rise does."""
    rho, v, area, length = 7850.0, 5.0, 4e-4, 0.2
    t = np.arange(0.0, t_end + dt / 2, dt)
    duration = 2 * length / c
    overlap = np.clip(np.minimum(t, duration) - np.clip(t - dt, 0, None), 0, None)
    force = np.zeros_like(t)
    force[1:] = rho * c * v * area * overlap[1:] / dt
    strain = np.stack([np.where((t > launch + z / c) & (t < (2 * length - z) / c), -v / c, 0.0)
                       for z in _GAUGE_Z.values()], -1)
    sc = json.loads(json.dumps(_BAR_SCENE))
    sc["materials"]["steel"]["youngs_modulus"] = rho * c ** 2
    ds = xr.Dataset(
        {"contact_force": (("time", "rigid", "xyz"), np.stack([0 * force, 0 * force, -force], -1)[:, None, :]),
         "gauge_strain": (("time", "gauge"), strain)},
        coords={"time": t, "rigid": ["wall"], "xyz": ["x", "y", "z"], "gauge": list(_GAUGE_Z)},
        attrs={"scene": json.dumps(sc), "wall_time": 1.5, "n_points": 100, "n_steps": 480})
    return ds, {"plateau": rho * c * v * area, "duration": duration, "c": c}


def test_bar_quantities_match_the_1d_solution_they_were_sampled_from():
    # The synthetic record is the exact solution with c = 5000 m/s (contact 80 us sampled every
    # 0.25 us). The duration takes the middle of the first and of the last contact interval, each
    # within half an interval of the true instant: within one interval (0.25 us) in all. The
    # plateau is exact (a mean over intervals of full contact). The strain jumps at 20 us, so the
    # half-level crossing lies within one interval of it: c within 0.25 / 20 = 1.25 %.
    ds, exact = _bar_record()
    assert cv.bar_force_plateau(ds) == pytest.approx(exact["plateau"], rel=1e-12)
    assert cv.bar_contact_duration(ds) == pytest.approx(exact["duration"], abs=0.25e-6)
    assert cv.bar_wave_speed(ds) == pytest.approx(exact["c"], rel=0.0125)
    # Between the gauges at 50 and 150 mm: each front within one interval, over 20 us of flight.
    assert cv.bar_wave_speed_between_gauges(ds) == pytest.approx(exact["c"], rel=0.0125)
    analytic = cv.bar_exact(ds)
    assert analytic["bar_wave_speed"] == pytest.approx(5000.0, rel=1e-12)
    assert analytic["bar_wave_speed_between_gauges"] == pytest.approx(5000.0, rel=1e-12)
    assert analytic["bar_force_plateau"] == pytest.approx(exact["plateau"], rel=1e-12)
    assert analytic["bar_contact_duration"] == pytest.approx(80e-6, rel=1e-12)


def test_the_time_of_flight_between_gauges_leaves_out_the_contact_launch():
    # The same exact bar with its front launched 1.5 us late (the penalty contact's rise, a few time
    # steps): the arrival at the mid gauge, timed from the contact's start, takes 21.5 instead of
    # 20 us (c 7 % low), while both gauges see the same delay, so their time of flight and the
    # speed from it keep the 1.25 % of the sampling.
    ds, exact = _bar_record(launch=1.5e-6)
    assert cv.bar_wave_speed(ds) == pytest.approx(exact["c"] * 20.0 / 21.5, rel=0.0125)
    assert cv.bar_wave_speed(ds) < 0.95 * exact["c"]
    assert cv.bar_wave_speed_between_gauges(ds) == pytest.approx(exact["c"], rel=0.0125)
    one = ds.sel(gauge=["mid"])
    with pytest.raises(cv.MissingResultError, match="two gauges"):
        cv.bar_wave_speed_between_gauges(one)


def test_bar_quantities_are_nan_when_the_bar_stays_on_the_wall():
    # A run cut off during contact cannot give a contact duration: extract() returns NaN for it
    # (and an explicit error when called directly), so a short run does not stop the study.
    ds, _ = _bar_record(t_end=6e-5)
    with pytest.raises(ValueError, match="still on the wall"):
        cv.bar_contact_duration(ds)
    assert np.isnan(cv.extract(ds, ["bar_contact_duration"])["bar_contact_duration"])
    with pytest.raises(ValueError, match="unknown convergence quantities"):
        cv.extract(ds, ["no_such_quantity"])


def test_bar_exact_requires_poisson_ratio_zero():
    # The 1D solution is exact only for nu = 0; another nu must be refused, not answered.
    ds, _ = _bar_record()
    sc = json.loads(ds.attrs["scene"])
    sc["materials"]["steel"]["poisson_ratio"] = 0.3
    ds.attrs["scene"] = json.dumps(sc)
    with pytest.raises(ValueError, match="poisson_ratio"):
        cv.bar_exact(ds)


# ---------------------------------------------------------------------------------------------
# LEFM (shared with experiments/validation/griffith.py)
# ---------------------------------------------------------------------------------------------

def test_lefm_critical_load_of_the_griffith_beam():
    # ASTM E399 f(0.5) = 2.663 (tabulated) and, for B = 0.05, W = 0.1, S = 0.4 m, E = 31 GPa,
    # nu = 0.2, G_c = 141 N/m: P_c = sqrt(E G_c / (1 - nu^2)) B W^1.5 / (S f) = 3.17 kN
    # (experiments/scenes/griffith_3pb.yaml). Hand value to 4 digits.
    assert lefm.astm_e399_shape_factor(0.5) == pytest.approx(2.663, abs=5e-4)
    sc = {"bodies": {"beam": {"material": "hsc", "geometry": {
              "type": "notched_beam", "length": 0.44, "depth": 0.1, "width": 0.05, "notch_depth": 0.05}}},
          "materials": {"hsc": {"youngs_modulus": 31e9, "poisson_ratio": 0.2, "fracture": {"energy": 141.0}}},
          "rigid": {"support_left": {"shape": {"center": [-0.2, 0, -0.01]}},
                    "support_right": {"shape": {"center": [0.2, 0, -0.01]}}}}
    k_ic = np.sqrt(31e9 * 141.0 / (1 - 0.04))
    expected = k_ic * 0.05 * 0.1 ** 1.5 / (0.4 * lefm.astm_e399_shape_factor(0.5))
    assert lefm.lefm_critical_load(sc) == pytest.approx(expected, rel=1e-12)
    assert lefm.lefm_critical_load(sc) == pytest.approx(3168, rel=1e-3)
    with pytest.raises(ValueError, match="a/W"):
        lefm.astm_e399_shape_factor(1.2)


def test_peak_load_smooths_out_ringing():
    # A triangle peaking at 3 kN at 2.5 ms with a +-10 % ring at 20 kHz (period 0.05 ms, two
    # periods per 0.1 ms window): the smoothed peak is the triangle's to within the ring's
    # residual after averaging plus the triangle's rounding over the window (2 %), while the raw
    # maximum would be 10 % high.
    t = np.arange(0, 5e-3, 1e-5)
    tri = 3000.0 * (1 - np.abs(t - 2.5e-3) / 2.5e-3)
    ds = xr.Dataset({"reaction_force": ("time", tri * (1 + 0.1 * np.sin(2 * np.pi * 2e4 * t)))},
                    coords={"time": t})
    peak, when = lefm.peak_load(ds)
    assert peak == pytest.approx(3000.0, rel=0.02)
    assert when == pytest.approx(2.5e-3, abs=1e-4)


def test_initiation_load_reads_the_smoothed_load_at_the_first_failure():
    # A ramp of 1 kN/ms with a vibration spike before anything fails and the first failure at
    # 3 ms: the initiation load is the smoothed ramp there (3 kN; the 10-sample window is centred to
    # within half a sample, 5 N of the ramp, hence 2e-3), not the spike that peak_load reports; with
    # no failure it is NaN.
    t = np.arange(0, 5e-3, 1e-5)
    load = 1e6 * t + np.where(np.abs(t - 2e-3) < 5e-5, 3000.0, 0.0)
    failed = np.where(t >= 3e-3, 5, 0)
    ds = xr.Dataset({"reaction_force": ("time", load), "n_failed": ("time", failed)}, coords={"time": t})
    p_init, when = lefm.initiation_load(ds)
    assert when == pytest.approx(3e-3, abs=1e-8)
    assert p_init == pytest.approx(3000.0, rel=2e-3)
    assert lefm.peak_load(ds)[1] == pytest.approx(2e-3, abs=1e-4)
    none = ds.assign(n_failed=("time", np.zeros_like(failed)))
    assert np.isnan(lefm.initiation_load(none)[0])


def test_static_initiation_load_follows_the_bend_not_the_ringing_reaction():
    # A beam pushed down at 0.1 m/s (mid-span deflection -0.1 t) with a static stiffness of 2e7 N/m,
    # whose reaction rings with its bending mode (+-30 %, period 1 ms) about the static line, fails
    # first at 2.75 ms, on a trough: the reaction there is 0.70 of the static 5.5 kN. The fitted
    # stiffness averages the rings out (a least-squares fit over 2.75 periods keeps 0.5 % of them:
    # 5,474 N), so k delta is within 1 % of 5.5 kN, the smoothed reaction 25 % or more below it.
    t = np.arange(0, 5e-3, 1e-5)
    deflection = -0.1 * t
    reaction = 2e7 * 0.1 * t * (1 + 0.3 * np.sin(2 * np.pi * t / 1e-3))
    failed = np.where(t >= 2.75e-3 - 1e-9, 3, 0)
    ds = xr.Dataset({"reaction_force": ("time", reaction), "midspan_deflection": ("time", deflection),
                     "n_failed": ("time", failed)}, coords={"time": t})
    load, when, k = lefm.static_initiation_load(ds)
    assert when == pytest.approx(2.75e-3, abs=1e-8)
    assert load == pytest.approx(5500.0, rel=1e-2)
    assert abs(k) == pytest.approx(2e7, rel=1e-2)
    assert lefm.initiation_load(ds)[0] < 0.75 * 5500.0
    none = ds.assign(n_failed=("time", np.zeros_like(failed)))
    assert np.isnan(lefm.static_initiation_load(none)[0])
