"""More malformed input (issue 7), beyond the scene cases of test_bad_input.py: study files, result
files given to export-vtk / rerun / analysis, command arguments, a resolution the machine's memory
cannot hold, and impossible geometry. Each is refused with exit status 2 (or, for the library
functions, the documented exception) and a message naming the key or file and what was expected.
"""
from __future__ import annotations

import importlib.util
import json
import re
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import otmfrac
from conftest import DROP_WEIGHT, REPO, SCENES, requires_kernel
from otmfrac import cli, io
from otmfrac.scene import load_scene


def _forbid_runner(monkeypatch):
    """A runner that fails the test if reached: refused input must stop before any computation."""
    fake = types.ModuleType("otmfrac.runner")

    def run(*a, **k):
        raise AssertionError("the runner was called for refused input")
    fake.run = run
    monkeypatch.setitem(sys.modules, "otmfrac.runner", fake)
    monkeypatch.setattr(otmfrac, "runner", fake, raising=False)


def _expect(status, err, expected):
    assert status == 2, err
    for text in expected:
        assert text in err, f"{text!r} not in:\n{err}"
    assert "Traceback" not in err


# --- study files ---------------------------------------------------------------------------
def _studylib():
    pytest.importorskip("snakemake")
    path = REPO / "workflows" / "scripts" / "studylib.py"
    spec = importlib.util.spec_from_file_location("studylib", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("studylib", module)
    spec.loader.exec_module(module)
    return module


def _study(**changes):
    study = {"name": "t", "scene": "experiments/scenes/bar_impact.yaml", "sweep": {"bodies.bar.mesh.h": [0.01, 0.005]}}
    study.update(changes)
    return {k: v for k, v in study.items() if v is not None}


STUDY_CASES = [
    ("threads 0", _study(threads=0), ["threads", "0", "minimum"]),
    ("name with a slash", _study(name="a/b"), ["name", "'a/b'", "does not match"]),
    ("scene missing", _study(scene=None), ["'scene' is a required property"]),
    ("banthia not a boolean", _study(banthia="yes"), ["banthia", "'yes'", "boolean"]),
    ("derived without key", _study(sweep={"speed": [1.0]}, derived={"speed": {"template": "{value}"}}),
     ["derived.speed", "'key' is a required property"]),
    ("repeated sweep value", _study(sweep={"bodies.bar.mesh.h": [0.01, 0.01]}),
     ["sweep.bodies.bar.mesh.h", "distinct values"]),
    ("sweep of mixed types", _study(sweep={"bodies.bar.mesh.h": [0.01, "fine"]}),
     ["sweep.bodies.bar.mesh.h", "mix types"]),
    ("malformed fixed key", _study(set={"bodies..h": 0.01}), ["set", "'bodies..h'", "does not match"]),
    ("empty results_dir", _study(results_dir=""), ["results_dir", "''"]),
]


@pytest.mark.parametrize("case, study, expected", STUDY_CASES, ids=[c[0] for c in STUDY_CASES])
def test_study_rejected(case, study, expected):
    studylib = _studylib()
    with pytest.raises(studylib.StudyError) as info:
        studylib.validate_study(study, source="my-study.yaml")
    message = str(info.value)
    assert message.startswith("my-study.yaml: ")       # names the file
    for text in expected:
        assert text in message, f"{case}: {text!r} not in {message!r}"
    assert "\n" not in message                           # one line, not jsonschema's dump


# --- result files ----------------------------------------------------------------------------
@pytest.fixture
def result_file(tmp_path):
    """A small genuine result file (written by io, no kernel needed) of the free-flight box."""
    scene = load_scene(SCENES / "box_free_flight.yaml")
    n = 3
    ds = xr.Dataset({"kinetic_energy": ("time", [1.0, 1.0]),
                     "point_x0": (("point", "xyz"), np.zeros((n, 3))),
                     "displacement": (("snapshot_time", "point", "xyz"), np.zeros((1, n, 3)))},
                    coords={"time": [0.0, 1e-5], "xyz": ["x", "y", "z"], "snapshot_time": [1e-5]})
    io.attach_metadata(ds, scene, {"threads": 1, "n_steps": 3})
    return io.write_result(ds, tmp_path / "good.nc")


def _variant(result_file, tmp_path, kind):
    path = tmp_path / f"{kind}.nc"
    if kind == "truncated":
        path.write_bytes(result_file.read_bytes()[:300])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "text":
        path.write_text("time,kinetic_energy\n0,1\n")
    elif kind == "foreign":
        xr.Dataset({"t2m": ("x", [280.0, 281.0])}, attrs={"source": "ERA5 reanalysis"}).to_netcdf(path)
    else:
        ds = io.read_result(result_file)
        if kind == "no-scene":
            del ds.attrs["scene"]
        elif kind == "scene-not-json":
            ds.attrs["scene"] = "{name: box"
        elif kind == "scene-invalid":
            data = json.loads(ds.attrs["scene"])
            data["end_time"] = -1.0
            ds.attrs["scene"] = json.dumps(data)
        elif kind == "threads-text":
            ds.attrs["threads"] = "many"
        io.write_result(ds, path)
    return path


RESULT_CASES = [
    ("export-vtk", "truncated", ["truncated.nc", "not netCDF, or truncated"]),
    ("export-vtk", "foreign", ["foreign.nc", "'ERA5 reanalysis'", "expected one starting with 'otmfrac'"]),
    ("export-vtk", "text", ["text.nc", "cannot be read as netCDF"]),
    ("rerun", "truncated", ["truncated.nc", "truncated"]),
    ("rerun", "empty", ["empty.nc", "cannot be read as netCDF"]),
    ("rerun", "foreign", ["foreign.nc", "not an otmfrac result"]),
    ("rerun", "missing", ["missing.nc", "does not exist"]),
    ("rerun", "no-scene", ["no-scene.nc", "no global attribute 'scene'"]),
    ("rerun", "scene-not-json", ["scene-not-json.nc", "not valid JSON"]),
    ("rerun", "scene-invalid", ["scene-invalid.nc", "attribute 'scene'", "end_time", "got -1.0"]),
    ("rerun", "threads-text", ["threads-text.nc", "'threads'", "'many'", "integer"]),
]


@pytest.mark.parametrize("command, kind, expected", RESULT_CASES, ids=[f"{c}-{k}" for c, k, _ in RESULT_CASES])
def test_bad_result_file(command, kind, expected, result_file, tmp_path, capsys, monkeypatch):
    _forbid_runner(monkeypatch)
    path = tmp_path / "missing.nc" if kind == "missing" else _variant(result_file, tmp_path, kind)
    args = [command, str(path)] + ([str(tmp_path / "vtk")] if command == "export-vtk" else [])
    status = cli.main(args)
    _expect(status, capsys.readouterr().err, expected)


def test_analysis_names_the_missing_variable(result_file):
    # the energy balance needs strain_energy (and the other terms); the box result lacks them
    from otmfrac.analysis._common import MissingResultError
    from otmfrac.analysis.energy import energy_balance
    with pytest.raises(MissingResultError, match=r"'[a-z_]+_energy' is needed but absent.*kinetic_energy"):
        energy_balance(io.read_result(result_file))


# --- command arguments -----------------------------------------------------------------------
ARG_CASES = [
    ("checkpoint every -1", ["--checkpoint-every", "-1"], ["--checkpoint-every", "-1", "positive"]),
    ("checkpoint every 0", ["--checkpoint-every", "0"], ["--checkpoint-every", "got 0", "positive"]),
    ("checkpoint every nan", ["--checkpoint-every", "nan"], ["--checkpoint-every", "nan", "finite"]),
    ("checkpoint every text", ["--checkpoint-every", "often"], ["--checkpoint-every", "'often'"]),
    ("checkpoint past end_time", ["--checkpoint-every", "1.0"], ["--checkpoint-every", "1.0", "at most end_time"]),
    ("restart without a file", ["--restart"], ["out.nc.restart.npz", "does not exist"]),
    ("threads negative", ["--threads", "-2"], ["--threads", "-2", "positive integer"]),
    ("threads 0", ["--threads", "0"], ["--threads", "got 0", "positive integer"]),
]


@pytest.mark.parametrize("case, extra, expected", ARG_CASES, ids=[c[0] for c in ARG_CASES])
def test_bad_run_arguments(case, extra, expected, drop_weight_file, tmp_path, capsys, monkeypatch):
    _forbid_runner(monkeypatch)
    out = tmp_path / "out.nc"
    status = cli.main(["run", str(drop_weight_file), "-o", str(out)] + extra)
    _expect(status, capsys.readouterr().err, expected)
    assert not out.exists()


def test_truncated_restart_file(drop_weight_file, tmp_path, capsys, monkeypatch):
    _forbid_runner(monkeypatch)
    out = tmp_path / "out.nc"
    (tmp_path / "out.nc.restart.npz").write_bytes(b"PK\x03\x04 cut short")
    status = cli.main(["run", str(drop_weight_file), "-o", str(out), "--restart"])
    _expect(status, capsys.readouterr().err, ["out.nc.restart.npz", "cannot be read"])


def test_rerun_without_argument(capsys):
    assert cli.main(["rerun"]) == 2
    assert "result" in capsys.readouterr().err


# --- memory ----------------------------------------------------------------------------------
# h = 0.2 mm across the whole beam: ~1e9 material points, terabytes by the estimate, more than any
# machine this runs on has
HUGE = ["--set", "bodies.beam.mesh.h=0.0002", "--set", "bodies.beam.mesh.h_far=0.0002"]


@pytest.mark.parametrize("command", ["check", "run"])
def test_resolution_beyond_memory(command, drop_weight_file, tmp_path, capsys, monkeypatch):
    _forbid_runner(monkeypatch)
    monkeypatch.delenv(cli.MEMORY_ENV, raising=False)
    args = [command, str(drop_weight_file)] + HUGE + (["-o", str(tmp_path / "o.nc")] if command == "run" else [])
    status = cli.main(args)
    err = capsys.readouterr().err
    _expect(status, err, ["bodies.beam.mesh.h = 0.0002", "estimated", "TiB", "physical memory", "coarser"])
    assert "material points" in err


def test_memory_limit_from_environment(drop_weight_file, capsys, monkeypatch):
    # the coarse scene needs tens of MB by the estimate: a 1 MB "machine" refuses it, naming both
    monkeypatch.setenv(cli.MEMORY_ENV, "1e6")
    status = cli.main(["check", str(drop_weight_file)])
    _expect(status, capsys.readouterr().err, ["MiB of memory", "976.6 KiB of physical memory"])
    monkeypatch.setenv(cli.MEMORY_ENV, "lots")
    status = cli.main(["check", str(drop_weight_file)])
    _expect(status, capsys.readouterr().err, [cli.MEMORY_ENV, "'lots'", "number of bytes"])


# --- impossible geometry ---------------------------------------------------------------------
GEOMETRY_CASES = [
    ("left support outside the beam", ["rigid.support_left.shape.center=[-0.3, 0, -0.01]"],
     ["rigid.support_left.shape.center", "x = -0.3", "-0.21 to 0.21", "under the body"]),
    ("right support outside the beam", ["rigid.support_right.shape.center=[0.25, 0, -0.01]"],
     ["rigid.support_right.shape.center", "x = 0.25"]),
    ("gauge above the beam", ["gauges=[{name: g1, position: [0.01, 0.0, 0.2], direction: [1, 0, 0]}]"],
     ["gauges[0].position", "0.2", "inside or on the surface"]),
    ("gauge beyond the beam's end", ["gauges=[{name: g1, position: [0.3, -0.05, 0.06], direction: [1, 0, 0]}]"],
     ["gauges[0].position", "0.3", "inside or on the surface"]),
]


@pytest.mark.parametrize("case, overrides, expected", GEOMETRY_CASES, ids=[c[0] for c in GEOMETRY_CASES])
@pytest.mark.parametrize("command", ["check", "run"])
def test_impossible_geometry(case, overrides, expected, command, drop_weight_file, tmp_path, capsys, monkeypatch):
    _forbid_runner(monkeypatch)
    args = [command, str(drop_weight_file)] + [a for o in overrides for a in ("--set", o)]
    if command == "run":
        args += ["-o", str(tmp_path / "o.nc")]
    _expect(cli.main(args), capsys.readouterr().err, expected)
    assert not (tmp_path / "o.nc").exists()


@requires_kernel
def test_fixed_box_without_nodes(tmp_path, capsys):
    # a fixed box beside the bar holds no node: found at discretisation, before any step
    status = cli.main(["run", str(SCENES / "bar_impact.yaml"), "-o", str(tmp_path / "o.nc"), "--quiet",
                       "--set", "bodies.bar.mesh.h=0.01",
                       "--set", "bodies.bar.fixed=[{min: [0.5, 0.5, 0.5], max: [0.6, 0.6, 0.6], components: [z]}]"])
    _expect(status, capsys.readouterr().err, ["bodies.bar.fixed[0]"])
    assert not (tmp_path / "o.nc").exists()


@requires_kernel
def test_the_kernel_state_is_not_read_before_initialise():
    # The Simulation's state arrays exist once initialise() has set them up; before it, reading them
    # had crashed the interpreter (a read past an empty array: save_state, energies, point_velocity,
    # node_momentum, energy_residual, highest_frequency2, and the views read by NumPy). Each accessor
    # must raise, naming itself and what to do, and work after initialise().
    from otmfrac import runner
    sim = runner.build_model(load_scene(SCENES / "box_free_flight.yaml")).sim
    calls = {"save_state()": lambda: sim.save_state(), "energies()": lambda: sim.energies(),
             "point_velocity()": lambda: sim.point_velocity(), "node_momentum()": lambda: sim.node_momentum(),
             "energy_residual()": lambda: sim.energy_residual(), "highest_frequency2()": lambda: sim.highest_frequency2(),
             "point_x": lambda: sim.point_x, "point_F": lambda: sim.point_F, "node_x": lambda: sim.node_x,
             "node_mass": lambda: sim.node_mass, "point_stress()": lambda: sim.point_stress(),
             "load_state()": lambda: sim.load_state({})}
    for name, call in calls.items():
        with pytest.raises(RuntimeError, match=rf"Simulation\.{re.escape(name)} before initialise\(\): call initialise\(\) first"):
            call()
    sim.initialise()
    assert sim.point_x.shape == (sim.n_points, 3) and sim.energies()["kinetic_energy"] > 0
