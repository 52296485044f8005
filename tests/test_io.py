"""Result files: metadata, atomic writes, and clear errors for files that are not otmfrac results."""
from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from conftest import DROP_WEIGHT
from otmfrac import io, variables
from otmfrac.errors import ResultFileError
from otmfrac.scene import Scene, scene_from_mapping

EXTRA = {"n_nodes": 12, "n_points": 30, "n_steps": 100, "time_step_min": 1.0e-7, "time_step_max": 2.0e-7,
         "wall_time": 3.5, "threads": 2}


def _dataset(n_time=21, n_points=30, n_snap=3):
    t = np.linspace(0.0, 1.0e-3, n_time)
    rng = np.random.default_rng(0)
    return xr.Dataset(
        {"kinetic_energy": ("time", rng.random(n_time)),
         "n_failed": ("time", np.arange(n_time, dtype=np.int32)),
         "contact_force": (("time", "rigid", "xyz"), rng.random((n_time, 3, 3))),
         "gauge_strain": (("time", "gauge"), rng.random((n_time, 1))),
         "crack_tip_height": ("time", np.where(t > 5e-4, 0.06, np.nan)),
         "failed": (("snapshot_time", "point"), (rng.random((n_snap, n_points)) > 0.5).astype(np.int8)),
         "displacement": (("snapshot_time", "point", "xyz"), rng.random((n_snap, n_points, 3)))},
        coords={"time": t, "rigid": ["hammer", "support_left", "support_right"], "gauge": ["g1"],
                "xyz": ["x", "y", "z"], "snapshot_time": np.linspace(0, 1e-3, n_snap)})


@pytest.fixture
def scene() -> Scene:
    return scene_from_mapping(DROP_WEIGHT)


def test_round_trip_keeps_values_attrs_and_units(scene, tmp_path):
    ds = io.attach_metadata(_dataset(), scene, EXTRA)
    path = io.write_result(ds, tmp_path / "sub" / "r.nc")
    back = io.read_result(path)
    # exact equality: netCDF stores the doubles and integers bit for bit
    xr.testing.assert_identical(back, ds)
    for name in ds.data_vars:
        np.testing.assert_array_equal(back[name].values, ds[name].values)
        assert back[name].attrs["units"] == variables.attrs(name)["units"]
        assert back[name].attrs["long_name"] == variables.attrs(name)["long_name"]
    assert back["failed"].dtype == np.int8
    assert list(back["rigid"].values) == ["hammer", "support_left", "support_right"]
    assert back["time"].attrs["units"] == "s"
    for key in ("Conventions", "title", "source", "history", "scene", "n_nodes", "n_points", "n_steps",
                "time_step_min", "time_step_max", "wall_time", "threads", "host"):
        assert key in back.attrs, key
    assert back.attrs["Conventions"] == "CF-1.10"
    assert back.attrs["source"].startswith("otmfrac 0.1.0 (git ")
    assert back.attrs["n_steps"] == 100 and back.attrs["wall_time"] == 3.5
    # the stored scene re-validates to the same scene
    assert Scene.model_validate(json.loads(back.attrs["scene"])) == scene


def test_unregistered_variable_is_an_error(scene):
    ds = _dataset()
    ds["mystery"] = ("time", np.zeros(ds.sizes["time"]))
    with pytest.raises(KeyError, match="mystery"):
        io.attach_metadata(ds, scene, EXTRA)


def test_git_commit_fallbacks(monkeypatch):
    def no_git(*a, **k):
        raise OSError("no git here")
    monkeypatch.setattr(io.subprocess, "run", no_git)
    monkeypatch.setenv("OTMFRAC_GIT_COMMIT", "abc123")
    assert io.git_commit() == "abc123"
    monkeypatch.delenv("OTMFRAC_GIT_COMMIT")
    assert io.git_commit() == "unknown"
    assert io.source_attribute().endswith("(git unknown)")


def test_failing_write_leaves_no_file(scene, tmp_path, monkeypatch):
    ds = io.attach_metadata(_dataset(), scene, EXTRA)
    target = tmp_path / "r.nc"

    def half_write(self, path, *a, **k):
        with open(path, "wb") as f:
            f.write(b"CDF partial")       # a partial file at the temporary name, then a failure
        raise RuntimeError("disk full")
    monkeypatch.setattr(xr.Dataset, "to_netcdf", half_write)
    with pytest.raises(RuntimeError, match="disk full"):
        io.write_result(ds, target)
    assert list(tmp_path.iterdir()) == []   # neither the target nor the temporary file remain


def test_failing_write_keeps_previous_file(scene, tmp_path):
    target = tmp_path / "r.nc"
    io.write_result(io.attach_metadata(_dataset(), scene, EXTRA), target)
    before = target.read_bytes()
    bad = _dataset()
    bad.attrs["unstorable"] = {"a": 1}      # netCDF attributes cannot hold a mapping: the write fails
    with pytest.raises(Exception):
        io.write_result(bad, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.nc"]


def test_interrupted_write_leaves_no_file(scene, tmp_path, monkeypatch):
    # Ctrl-C during the write is a BaseException, not an Exception: it must clean up as well
    def interrupted(self, path, *a, **k):
        open(path, "wb").close()
        raise KeyboardInterrupt
    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        io.write_result(_dataset(), tmp_path / "r.nc")
    assert list(tmp_path.iterdir()) == []


def test_truncated_file(scene, tmp_path):
    path = io.write_result(io.attach_metadata(_dataset(n_time=2000), scene, EXTRA), tmp_path / "r.nc")
    data = path.read_bytes()
    cut = tmp_path / "cut.nc"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ResultFileError, match="cut.nc"):
        io.read_result(cut)


def test_foreign_netcdf_and_non_netcdf(tmp_path):
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"a": ("x", [1.0, 2.0])}, attrs={"source": "some other model"}).to_netcdf(foreign)
    with pytest.raises(ResultFileError, match=r"foreign\.nc.*'some other model'"):
        io.read_result(foreign)
    text = tmp_path / "notes.nc"
    text.write_text("not a netCDF file\n")
    with pytest.raises(ResultFileError, match=r"notes\.nc"):
        io.read_result(text)
    with pytest.raises(ResultFileError, match=r"absent\.nc.*does not exist"):
        io.read_result(tmp_path / "absent.nc")
