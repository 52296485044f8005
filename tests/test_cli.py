"""The command line: check output, run with a stand-in runner (exit statuses, no partial files),
VTK export, progress reporting, and real runs when the kernel is built."""
from __future__ import annotations

import io as _io
import json
import sys
import types
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import xarray as xr
import yaml

import otmfrac
from conftest import DROP_WEIGHT, SCENES, requires_kernel
from otmfrac import cli, io
from otmfrac.errors import InstabilityError
from otmfrac.progress import make_progress
from otmfrac.scene import load_scene


@pytest.mark.parametrize("path", sorted(SCENES.glob("*.yaml")), ids=lambda p: p.name)
def test_every_experiment_scene_checks(path, capsys):
    assert cli.main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    resolved = yaml.safe_load(out)              # the printed scene is YAML (the sizes are comments)
    assert resolved == load_scene(path).resolved()
    assert "material points" in out and "time step" in out


def test_check_json(drop_weight_file, capsys):
    assert cli.main(["check", str(drop_weight_file), "--json", "--set", "bodies.beam.mesh.h=0.01"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene"]["bodies"]["beam"]["mesh"]["h"] == 0.01
    assert set(doc["sizes"]) == {"n_nodes", "n_points", "time_step", "n_steps", "memory_bytes", "runtime_s"}
    assert doc["sizes"]["n_points"] > doc["sizes"]["n_nodes"] > 0


def _fake_result(scene):
    t = np.linspace(0.0, scene.end_time, 5)
    n = 4
    ds = xr.Dataset({"kinetic_energy": ("time", np.ones(5)), "energy_error": ("time", [0, 1e-4, 2e-4, 3e-4, 4e-4]),
                     "n_failed": ("time", np.array([0, 0, 1, 2, 3], np.int32)),
                     "point_x0": (("point", "xyz"), np.arange(3 * n, dtype=float).reshape(n, 3)),
                     "displacement": (("snapshot_time", "point", "xyz"), np.ones((2, n, 3))),
                     "failed": (("snapshot_time", "point"), np.array([[0, 0, 0, 0], [0, 1, 0, 1]], np.int8))},
                    coords={"time": t, "xyz": ["x", "y", "z"], "snapshot_time": [0.0, scene.end_time]})
    return io.attach_metadata(ds, scene, {"n_steps": 42, "wall_time": 1.5, "n_nodes": 3, "n_points": n,
                                          "time_step_min": 1e-7, "time_step_max": 1e-7, "threads": 1})


@pytest.fixture
def fake_runner(monkeypatch):
    """Replace otmfrac.runner with a stand-in whose behaviour each test sets."""
    module = types.ModuleType("otmfrac.runner")
    module.calls = []
    module.behaviour = "ok"

    def run(scene, progress=None, threads=None):
        module.calls.append({"scene": scene, "progress": progress, "threads": threads})
        if module.behaviour == "unstable":
            raise InstabilityError("step 17, t = 3.4e-06 s: non-finite velocity at point (0, 0, 0.1)",
                                   step=17, time=3.4e-6, cause="non-finite velocity", point=(0, 0, 0.1))
        if module.behaviour == "interrupt":
            raise KeyboardInterrupt
        return _fake_result(scene)
    module.run = run
    monkeypatch.setitem(sys.modules, "otmfrac.runner", module)
    monkeypatch.setattr(otmfrac, "runner", module, raising=False)
    return module


def test_run_writes_result_and_summary(fake_runner, drop_weight_file, tmp_path, capsys):
    out = tmp_path / "res" / "r.nc"
    status = cli.main(["run", str(drop_weight_file), "-o", str(out), "--threads", "2",
                       "--set", "rigid.hammer.velocity=[0, 0, -3.83]"])
    stdout = capsys.readouterr().out
    assert status == 0
    call = fake_runner.calls[0]
    assert call["threads"] == 2 and call["scene"].rigid["hammer"].velocity == [0.0, 0.0, -3.83]
    back = io.read_result(out)
    assert back.attrs["n_steps"] == 42
    # one line naming the scene, steps, time, wall time, failures, energy error and the path
    line, = stdout.strip().splitlines()
    for text in ("drop-weight-test", "42 steps", "0.001 s simulated", "1.5 s wall", "3 failed points",
                 "4.00e-04", str(out)):
        assert text in line, (text, line)


def test_run_default_output_name(fake_runner, drop_weight_file, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(drop_weight_file)]) == 0
    assert (tmp_path / "drop-weight-test.nc").is_file()


@pytest.mark.parametrize("behaviour, status", [("unstable", 3), ("interrupt", 130)])
def test_failed_run_leaves_no_file(behaviour, status, fake_runner, drop_weight_file, tmp_path, capsys):
    fake_runner.behaviour = behaviour
    out = tmp_path / "r.nc"
    assert cli.main(["run", str(drop_weight_file), "-o", str(out)]) == status
    err = capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == [drop_weight_file]
    if behaviour == "unstable":
        assert "step 17" in err and "3.4e-06" in err and "non-finite velocity" in err


def test_export_vtk(fake_runner, drop_weight_file, tmp_path, capsys):
    out = tmp_path / "r.nc"
    assert cli.main(["run", str(drop_weight_file), "-o", str(out)]) == 0
    assert cli.main(["export-vtk", str(out), str(tmp_path / "vtk")]) == 0
    pvd = ET.parse(tmp_path / "vtk" / "r.pvd").getroot()
    entries = pvd.findall("./Collection/DataSet")
    assert [float(e.get("timestep")) for e in entries] == [0.0, 1.0e-3]
    vtu = ET.parse(tmp_path / "vtk" / entries[1].get("file")).getroot()
    piece = vtu.find("./UnstructuredGrid/Piece")
    assert piece.get("NumberOfPoints") == "4" and piece.get("NumberOfCells") == "4"
    points = np.array(piece.find("./Points/DataArray").text.split(), float).reshape(4, 3)
    # no `position` field: coordinates are point_x0 + displacement (displacement is all ones)
    np.testing.assert_array_equal(points, np.arange(12.0).reshape(4, 3) + 1.0)
    arrays = {a.get("Name"): a for a in piece.findall("./PointData/DataArray")}
    assert set(arrays) == {"displacement", "failed"}
    assert arrays["failed"].get("type") == "Int8" and arrays["failed"].text.split() == ["0", "1", "0", "1"]
    types_ = piece.find("./Cells/DataArray[@Name='types']").text.split()
    assert types_ == ["1"] * 4                   # VTK_VERTEX


def test_export_vtk_without_snapshots(tmp_path, capsys):
    scene = load_scene(SCENES / "box_free_flight.yaml")
    ds = io.attach_metadata(xr.Dataset({"kinetic_energy": ("time", [1.0, 1.0])}, coords={"time": [0, 1e-5]}),
                            scene, {})
    path = io.write_result(ds, tmp_path / "plain.nc")
    assert cli.main(["export-vtk", str(path), str(tmp_path / "vtk")]) == 2
    err = capsys.readouterr().err
    assert "plain.nc" in err and "no field snapshots" in err
    assert cli.main(["export-vtk", str(tmp_path / "none.nc"), str(tmp_path / "vtk")]) == 2


# --- progress ------------------------------------------------------------------------------
class _Stream(_io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


def test_progress_log_lines_when_not_a_terminal():
    stream = _Stream(False)
    with make_progress(1.0e-3, log_interval_s=3600, stream=stream) as p:
        for i in range(1, 11):
            p.update(i * 1e-4, i * 10, 2.1e-7)
    lines = stream.getvalue().splitlines()
    # the interval (an hour) is never reached, so only the closing line is written, for the last update
    assert lines == ["t = 1.000e-03 s of 1.0e-03 s (100%), step 100, dt 2.1e-07 s, " + lines[0].split(", ")[-1]]
    stream = _Stream(False)
    with make_progress(1.0e-3, log_interval_s=0.0, stream=stream) as p:
        for i in range(1, 4):
            p.update(i * 1e-4, i, 1e-7)
    assert len(stream.getvalue().splitlines()) == 3   # interval 0: every update, no duplicate at the end


def test_progress_quiet_and_bar():
    stream = _Stream(False)
    with make_progress(1.0e-3, enabled=False, log_interval_s=0.0, stream=stream) as p:
        p.update(5e-4, 5, 1e-7)
    assert stream.getvalue() == ""
    tty = _Stream(True)
    with make_progress(1.0e-3, stream=tty) as p:
        p.update(5e-4, 5, 1e-7)
    assert "us" in tty.getvalue() and "step 5" in tty.getvalue()   # a tqdm bar in microseconds


# --- real runs -----------------------------------------------------------------------------
@requires_kernel
def test_real_free_flight_run(tmp_path, capsys):
    out = tmp_path / "ff.nc"
    assert cli.main(["run", str(SCENES / "box_free_flight.yaml"), "-o", str(out), "--threads", "1", "--quiet"]) == 0
    ds = io.read_result(out)
    v = ds["velocity"].isel(snapshot_time=-1).values
    # a free body in free flight keeps its initial velocity; 1e-9 m/s is far above rounding of ~1e-15
    np.testing.assert_allclose(v, np.tile([1.0, 0.5, -2.0], (len(v), 1)), atol=1e-9)
    assert cli.main(["export-vtk", str(out), str(tmp_path / "vtk")]) == 0
    assert len(list((tmp_path / "vtk").glob("*.vtu"))) == ds.sizes["snapshot_time"]


@requires_kernel
@pytest.mark.slow
def test_real_bar_impact_rebounds(tmp_path):
    out = tmp_path / "bar.nc"
    assert cli.main(["run", str(SCENES / "bar_impact.yaml"), "-o", str(out), "--quiet"]) == 0
    ds = io.read_result(out)
    f = -ds["contact_force"].sel(rigid="wall", xyz="z").values
    t = ds["time"].values
    impulse = np.sum(f[1:] * np.diff(t))
    # momentum 2 m v for an elastic rebound: m = 7850 * 8e-5 kg, v = 5 m/s -> 6.28 N s; the discrete
    # penalty contact is not perfectly elastic, so 10 % is allowed
    assert impulse == pytest.approx(2 * 7850 * 8e-5 * 5.0, rel=0.1)
