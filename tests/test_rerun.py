"""Reproducibility: what a result file records, the same scene twice, `otmfrac rerun`, and the
variable-by-variable comparison it uses."""
from __future__ import annotations

import platform

import numpy as np
import pytest
import xarray as xr

from conftest import SCENES, requires_kernel
from otmfrac import cli, io
from otmfrac.scene import load_scene

BAR = str(SCENES / "bar_impact.yaml")
BAR_ARGS = ["--set", "bodies.bar.mesh.h=0.01", "--set", "end_time=2e-5", "--set", "output.interval=1e-6",
            "--threads", "1", "--quiet"]


# --- the comparison --------------------------------------------------------------------------
def _pair():
    a = xr.Dataset({"e": ("time", [1.0, np.nan, 3.0]), "n": ("time", np.array([0, 1, 2], np.int32)),
                    "s": ("point", [1.0, 2.0])}, coords={"time": [0.0, 1.0, 2.0]})
    return a, a.copy(deep=True)


def test_compare_identical_with_nan_at_the_same_place():
    a, b = _pair()
    rows = io.compare_results(a, b)
    # NaN compares unequal to itself in IEEE arithmetic; a NaN at the same place is the same result
    assert {r["name"]: r["status"] for r in rows} == {"e": "identical", "n": "identical", "s": "identical",
                                                      "time": "identical"}


def test_compare_reports_size_of_differences():
    a, b = _pair()
    b["e"].values[2] = 3.0 + 3e-6
    b["n"].values[1] = 4
    b = b.drop_vars("s").assign(extra=("time", [0.0, 0.0, 0.0]))
    rows = {r["name"]: r for r in io.compare_results(a, b)}
    # |3 - (3 + 3e-6)| = 3e-6 and relative to max |a| = 3: 1e-6 (rounding of the addition ~4e-16)
    assert rows["e"]["status"] == "different" and rows["e"]["mismatches"] == 1
    assert rows["e"]["max_abs"] == pytest.approx(3e-6, rel=1e-9) and rows["e"]["max_rel"] == pytest.approx(1e-6, rel=1e-9)
    assert rows["n"]["status"] == "different" and rows["n"]["max_abs"] == 3.0     # integers: exact, 4 - 1
    assert rows["s"]["status"] == "only in first" and rows["extra"]["status"] == "only in second"
    a2 = a.assign(e=("time", [1.0, np.nan, 4.0]))   # NaN moved nowhere, value changed
    c = a.assign(e=("time", [np.nan, 2.0, 3.0]))    # NaN in one file where the other has a number
    assert {r["name"]: r["mismatches"] for r in io.compare_results(a, c)}["e"] == 2
    assert {r["name"]: r["status"] for r in io.compare_results(a, a2)}["e"] == "different"
    shaped = a.assign(s=("point", [1.0, 2.0, 3.0]))
    assert {r["name"]: r["status"] for r in io.compare_results(a, shaped)}["s"] == "different"


def test_result_records_how_to_make_it_again(tmp_path):
    scene = load_scene(SCENES / "box_free_flight.yaml")
    io.set_command_line(["otmfrac", "run", "box_free_flight.yaml", "--set", "end_time=1e-5"])
    try:
        ds = io.attach_metadata(xr.Dataset({"kinetic_energy": ("time", [1.0])}, coords={"time": [0.0]}), scene,
                                {"threads": 2})
    finally:
        io.set_command_line(None)
    back = io.read_result(io.write_result(ds, tmp_path / "r.nc"))
    assert back.attrs["python"] == platform.python_version() and back.attrs["numpy"] == np.__version__
    assert back.attrs["history"].endswith(": otmfrac run box_free_flight.yaml --set end_time=1e-5")
    assert back.attrs["threads"] == 2 and back.attrs["host"] and io.git_commit() in back.attrs["source"]
    assert io.scene_of(back) == scene.resolved()


# --- real runs -------------------------------------------------------------------------------
@requires_kernel
def test_same_scene_twice_gives_identical_files(tmp_path):
    a_path, b_path = tmp_path / "a.nc", tmp_path / "b.nc"
    assert cli.main(["run", BAR, "-o", str(a_path)] + BAR_ARGS) == 0
    assert cli.main(["run", BAR, "-o", str(b_path)] + BAR_ARGS) == 0
    a, b = io.read_result(a_path), io.read_result(b_path)
    assert [r for r in io.compare_results(a, b) if r["status"] != "identical"] == []
    # every attribute too, except the wall-clock ones and the history line (a timestamp)
    assert _attrs_equal(a, b), [k for k in a.attrs if str(a.attrs[k]) != str(b.attrs.get(k))]
    assert "otmfrac run" in a.attrs["history"] and "bodies.bar.mesh.h=0.01" in a.attrs["history"]


def _attrs_equal(a, b) -> bool:
    x, y = io.comparable_attributes(a), io.comparable_attributes(b)
    return set(x) == set(y) and all(np.array_equal(np.asarray(x[k]), np.asarray(y[k])) for k in x)


@requires_kernel
def test_rerun_reports_identical_then_different(tmp_path, capsys):
    path = tmp_path / "r.nc"
    assert cli.main(["run", BAR, "-o", str(path), "--checkpoint-every", "5e-6"] + BAR_ARGS) == 0
    capsys.readouterr()
    again = tmp_path / "again.nc"
    assert cli.main(["rerun", str(path), "-o", str(again), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "IDENTICAL" in out and "kinetic_energy" in out
    # the rerun repeated the checkpoints' rebuilds (the file records the interval) and threads
    back = io.read_result(again)
    assert back.attrs["checkpoint_every"] == 5e-6 and back.attrs["threads"] == 1

    tampered = tmp_path / "tampered.nc"
    ds = io.read_result(path)
    ds["kinetic_energy"].values[3] *= 1.0 + 1e-9
    io.write_result(ds, tampered)
    assert cli.main(["rerun", str(tampered), "--quiet"]) == 1
    out = capsys.readouterr().out
    line = next(l for l in out.splitlines() if l.startswith("kinetic_energy"))
    # one value changed by a relative 1e-9: reported as one mismatch with a relative size ~1e-9
    assert "different" in line and line.split()[2] == "1"
    assert 1e-10 < float(line.split()[4]) < 1e-8
    assert "DIFFERENT: 1 of" in out
