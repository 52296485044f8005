"""Malformed scenes and arguments: exit status 2, and a message naming the key and the value.

Each case goes through the command line (cli.main, in-process, so stderr is captured), through
`check` and, for a subset, through `run`: validation must stop a run before anything is computed.
"""
from __future__ import annotations

import copy
import subprocess
import sys

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import DROP_WEIGHT
from otmfrac import cli
from otmfrac.errors import SceneError
from otmfrac.scene import apply_override, scene_from_mapping


def _without(key):
    data = copy.deepcopy(DROP_WEIGHT)
    del data[key]
    return data


# (case id, scene dict or None for the valid one, --set overrides, substrings the message must hold)
CASES = [
    ("unknown top-level key", None, ["colour=red"], ["colour", "unknown key"]),
    ("unknown nested key", None, ["bodies.beam.mesh.size=0.01"], ["bodies.beam.mesh.size", "unknown key"]),
    ("unknown mesh spacing", None, ["bodies.beam.mesh.spacing=vol"], ["bodies.beam.mesh.spacing", "'vol'", "'volume'"]),
    ("missing name", _without("name"), [], ["name", "required"]),
    ("missing end_time", _without("end_time"), [], ["end_time", "required"]),
    ("zero E", None, ["materials.hsc.youngs_modulus=0"], ["materials.hsc.youngs_modulus", "got 0", "greater than 0"]),
    ("negative E", None, ["materials.hsc.youngs_modulus=-31e9"], ["materials.hsc.youngs_modulus", "-31e9"]),
    ("zero density", None, ["materials.hsc.density=0"], ["materials.hsc.density", "got 0"]),
    ("negative density", None, ["materials.hsc.density=-2368"], ["materials.hsc.density", "-2368"]),
    ("zero h", None, ["bodies.beam.mesh.h=0"], ["bodies.beam.mesh.h", "got 0"]),
    ("negative h", None, ["bodies.beam.mesh.h=-0.004"], ["bodies.beam.mesh.h", "-0.004"]),
    ("zero end_time", None, ["end_time=0"], ["end_time", "got 0"]),
    ("negative end_time", None, ["end_time=-1.0e-3"], ["end_time", "-0.001"]),
    ("nu = 0.5", None, ["materials.hsc.poisson_ratio=0.5"], ["materials.hsc.poisson_ratio", "0.5"]),
    ("nu = -1", None, ["materials.hsc.poisson_ratio=-1"], ["materials.hsc.poisson_ratio", "-1", "greater than -1"]),
    ("h larger than the body", None, ["bodies.beam.mesh.h=0.2", "bodies.beam.mesh.h_far=0.2"],
     ["bodies.beam.mesh.h", "0.2", "at most"]),
    ("hammer overlapping the beam", None, ["rigid.hammer.shape.center=[0, 0, 0.12]"],
     ["rigid.hammer", "'beam'", "overlaps"]),
    ("support overlapping the beam", None, ["rigid.support_left.shape.center=[-0.15, 0, -0.005]"],
     ["rigid.support_left", "'beam'", "overlaps"]),
    ("--set without =", None, ["bodies.beam.mesh.h"], ["bodies.beam.mesh.h", "KEY=VALUE"]),
    ("--set with bad YAML", None, ["rigid.hammer.velocity=[0, 0"], ["rigid.hammer.velocity", "[0, 0", "YAML"]),
    ("--set through a scalar", None, ["end_time.value=1"], ["end_time.value", "not a mapping"]),
    ("--set with empty key", None, ["=1"], ["'=1'", "empty key"]),
    ("unknown snapshot field", None, ["output.fields=[displacement, temperature]"],
     ["output.fields[1]", "temperature"]),
    ("gauge outside the body", None, ["gauges=[{name: g1, position: [0.0, -0.2, 0.06], direction: [1, 0, 0]}]"],
     ["gauges[0].position", "-0.2", "inside or on the surface"]),
    ("zero gauge direction", None, ["gauges=[{name: g1, position: [0.01, -0.05, 0.06], direction: [0, 0, 0]}]"],
     ["gauges[0].direction", "[0.0, 0.0, 0.0]"]),
    ("interval > end_time", None, ["output.interval=0.01"], ["output.interval", "0.01", "at most end_time"]),
    ("notch deeper than the beam", None, ["bodies.beam.geometry.notch_depth=0.12"],
     ["bodies.beam.geometry.notch_depth", "0.12", "less than depth"]),
    ("notch wider than the beam", None, ["bodies.beam.geometry.notch_width=0.5"],
     ["bodies.beam.geometry.notch_width", "0.5"]),
    ("unknown geometry type", None, ["bodies.beam.geometry.type=sphere"], ["bodies.beam.geometry.type", "sphere"]),
    ("missing material", None, ["bodies.beam.material=steel"], ["bodies.beam.material", "steel", "hsc"]),
    ("boolean for a number", None, ["cfl=true"], ["cfl", "True", "not a boolean"]),
    ("cfl above the cap 2", None, ["cfl=2.5"], ["cfl", "2.5"]),
    ("zero cylinder axis", None, ["rigid.hammer.shape.axis=[0, 0, 0]"], ["rigid.hammer.shape.axis", "[0.0, 0.0, 0.0]"]),
    ("negative hammer mass", None, ["rigid.hammer.mass=-1"], ["rigid.hammer.mass", "-1"]),
    ("fixed component w", None, ["bodies.beam.fixed=[{min: [0, 0, 0], max: [0.1, 0.1, 0.1], components: [w]}]"],
     ["bodies.beam.fixed[0].components[0]", "'w'"]),
    ("zero support tolerance", None, ["lme.support_tolerance=0"], ["lme.support_tolerance", "got 0"]),
    ("negative re-solve strain", None, ["lme.resolve_strain=-1e-4"], ["lme.resolve_strain", "-1e-4", "greater than or equal to 0"]),
    ("h_far below h", None, ["bodies.beam.mesh.h_far=0.001"], ["bodies.beam.mesh.h_far", "0.001"]),
    ("NaN value", None, ["end_time=.nan"], ["end_time", "nan"]),
]


@pytest.mark.parametrize("case, data, overrides, expected", CASES, ids=[c[0] for c in CASES])
def test_check_rejects(case, data, overrides, expected, write_scene, capsys):
    path = write_scene(data if data is not None else DROP_WEIGHT)
    args = ["check", str(path)] + [a for o in overrides for a in ("--set", o)]
    status = cli.main(args)
    err = capsys.readouterr().err
    assert status == 2, f"{case}: exit {status}, stderr: {err}"
    for text in expected:
        assert text in err, f"{case}: {text!r} not in message:\n{err}"
    assert "Traceback" not in err and "pydantic" not in err.lower()


RUN_CASES = [c for c in CASES if c[0] in {"zero E", "nu = 0.5", "hammer overlapping the beam", "--set without =",
                                          "missing name", "gauge outside the body"}]


@pytest.mark.parametrize("case, data, overrides, expected", RUN_CASES, ids=[c[0] for c in RUN_CASES])
def test_run_rejects_before_computing(case, data, overrides, expected, write_scene, tmp_path, capsys, monkeypatch):
    # a runner that fails the test if reached: invalid input must stop before any computation
    import types
    import otmfrac
    fake = types.ModuleType("otmfrac.runner")

    def run(*a, **k):
        raise AssertionError("the runner was called for an invalid scene")
    fake.run = run
    monkeypatch.setitem(sys.modules, "otmfrac.runner", fake)
    monkeypatch.setattr(otmfrac, "runner", fake, raising=False)
    path = write_scene(data if data is not None else DROP_WEIGHT)
    out = tmp_path / "out.nc"
    status = cli.main(["run", str(path), "-o", str(out)] + [a for o in overrides for a in ("--set", o)])
    err = capsys.readouterr().err
    assert status == 2, err
    for text in expected:
        assert text in err
    assert not out.exists()


def test_file_problems(tmp_path, write_scene, capsys):
    # missing file, YAML syntax error, top level not a mapping, repeated key: each names the file
    missing = tmp_path / "nope.yaml"
    broken = write_scene("name: x\nend_time: [1.0\n", "broken.yaml")
    scalar = write_scene("just a string\n", "scalar.yaml")
    repeated = write_scene(yaml.safe_dump(DROP_WEIGHT, sort_keys=False) + "end_time: 2.0e-3\n", "repeated.yaml")
    for path, what in [(missing, "does not exist"), (broken, "not valid YAML"), (scalar, "mapping"),
                       (repeated, "duplicate key 'end_time'")]:
        for command in ("check", "run"):
            status = cli.main([command, str(path)])
            err = capsys.readouterr().err
            assert status == 2, err
            assert str(path) in err and what in err, err


def test_argument_errors(drop_weight_file, capsys):
    # argparse failures map to exit 2 as well: unknown command, missing argument, bad --threads
    assert cli.main(["explode"]) == 2
    assert cli.main(["run"]) == 2
    assert cli.main(["run", str(drop_weight_file), "--threads", "0"]) == 2
    assert cli.main(["run", str(drop_weight_file), "--threads", "many"]) == 2
    assert cli.main([]) == 2
    err = capsys.readouterr().err
    assert "--threads" in err and "many" in err


def test_subprocess_exit_status(drop_weight_file):
    # the installed entry point (python -m otmfrac) returns the same status to the shell
    proc = subprocess.run([sys.executable, "-m", "otmfrac", "check", str(drop_weight_file),
                           "--set", "materials.hsc.density=-1"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "materials.hsc.density" in proc.stderr and "-1" in proc.stderr


# --- property-based: whatever the mapping, the loader raises SceneError or returns a Scene ----
_leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                  st.text(max_size=8), st.sampled_from(["box", "notched_beam", "cylinder", "plane",
                                                        "eigenerosion", "displacement", "x", "hsc"]))
_keys = st.one_of(st.text(max_size=6), st.sampled_from(
    ["name", "end_time", "materials", "bodies", "rigid", "gauges", "output", "geometry", "mesh", "h", "type",
     "shape", "min", "max", "fields", "interval", "mass", "velocity", "fixed", "components", "position"]))
_values = st.recursive(_leaf, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                      st.dictionaries(_keys, inner, max_size=5)), max_leaves=20)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(_keys, _values, max_size=8))
def test_random_mappings_only_raise_scene_error(data):
    try:
        scene_from_mapping(data)
    except SceneError:
        pass


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


_ALL_PATHS = [p for p in _paths(DROP_WEIGHT) if p]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(_ALL_PATHS), _values), min_size=1, max_size=3))
def test_mutated_valid_scene_only_raises_scene_error(mutations):
    # random values at random places of a valid scene reach the cross-checks, not just pydantic
    data = copy.deepcopy(DROP_WEIGHT)
    for path, value in mutations:
        node = data
        try:
            for part in path[:-1]:
                node = node[part]
            node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    try:
        scene_from_mapping(data)
    except SceneError:
        pass


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=30))
def test_random_overrides_only_raise_scene_error(text):
    try:
        scene_from_mapping(copy.deepcopy(DROP_WEIGHT), [text])
    except SceneError:
        pass


def test_override_keeps_caller_data():
    data = copy.deepcopy(DROP_WEIGHT)
    scene_from_mapping(data, ["bodies.beam.mesh.h=0.01"])
    assert data == DROP_WEIGHT          # the caller's mapping is not modified by overrides
    with pytest.raises(SceneError):
        apply_override({}, "no-equals-sign")
