"""summary_row: the scalar results of a run, NaN (never an exception) where data is missing."""
import math

import numpy as np
import pytest

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis.summary import SUMMARY_UNITS, summary_row


def test_full_run():
    row = summary_row(fx.make_result())
    assert list(row) == list(SUMMARY_UNITS)
    assert all(isinstance(v, float) for v in row.values())
    # times are since first contact; all events fall on samples, so 1e-12 s is round-off
    assert row["peak_impact_force"] == pytest.approx(fx.IMPACT_PEAK, rel=1e-12)
    assert row["peak_impact_force_time"] == pytest.approx(fx.IMPACT_PEAK_TIME - fx.T_CONTACT, abs=1e-12)
    assert row["peak_reaction_force_time"] == pytest.approx(fx.REACTION_PEAK_TIME - fx.T_CONTACT, abs=1e-12)
    assert row["crack_initiation_time"] == pytest.approx(fx.T_INIT_AFTER_CONTACT, abs=1e-12)
    assert row["initial_crack_speed_10mm"] == pytest.approx(fx.SPEED_FAST, rel=1e-9)
    assert 100.0 < row["mean_crack_speed_50_90mm"] < 400.0
    # the synthetic crack breaks the ligament: G_c B (D - a0) = 141 * 0.005 = 0.705 J
    assert row["fracture_energy_dissipated"] == pytest.approx(0.705, rel=1e-12)
    assert row["G_F_dissipated"] == pytest.approx(141.0, rel=1e-12)
    assert math.isfinite(row["G_F_bending"]) and math.isfinite(row["G_F_reaction"])
    assert row["energy_error_max"] < 1e-12
    assert row["n_failed_final"] == 25.0      # (100 - 52) mm / 2 mm + 1 in the fixture
    assert (row["wall_time"], row["n_steps"], row["n_points"], row["n_nodes"]) == (12.5, 4000, 5678, 1234)


def test_run_without_hammer_gives_nan_not_an_error():
    row = summary_row(fx.make_result(with_hammer=False))
    for key in ("peak_impact_force", "peak_impact_force_time", "peak_reaction_force_time",
                "crack_initiation_time", "G_F_bending", "G_F_reaction"):
        assert math.isnan(row[key]), key
    # what needs no hammer is still there
    assert row["peak_reaction_force"] == pytest.approx(fx.REACTION_PEAK, rel=1e-12)
    assert row["initial_crack_speed_10mm"] == pytest.approx(fx.SPEED_FAST, rel=1e-9)


def test_run_without_supports_crack_or_attributes():
    ds = fx.make_result(with_supports=False, with_crack=False)
    for name in ("n_nodes", "wall_time", "scene"):
        del ds.attrs[name]
    row = summary_row(ds)
    for key in ("peak_reaction_force", "mean_crack_speed_50_90mm", "initial_crack_speed_10mm",
                "crack_initiation_time", "G_F_dissipated", "G_F_reaction", "G_F_bending",
                "n_nodes", "wall_time"):
        assert math.isnan(row[key]), key
    assert row["peak_impact_force"] == pytest.approx(fx.IMPACT_PEAK, rel=1e-12)
    assert row["n_failed_final"] == 0.0


def test_bare_dataset():
    # a dataset with only a time axis: every entry NaN, nothing raised
    ds = fx.make_result()[["time"]]
    ds.attrs = {}
    row = summary_row(ds)
    assert all(np.isnan(v) for v in row.values())


def test_same_row_after_a_netcdf_round_trip(tmp_path):
    # result files come back from netCDF with string coordinates and the scene as a text
    # attribute; the row must not depend on that (NaN-aware exact equality: same numbers in, same out)
    import xarray as xr
    ds = fx.make_result()
    path = tmp_path / "run.nc"
    ds.to_netcdf(path)
    with xr.open_dataset(path) as back:
        row_back = summary_row(back)
    row = summary_row(ds)
    for key in row:
        assert (row[key] == row_back[key]) or (np.isnan(row[key]) and np.isnan(row_back[key])), key
