"""Study helpers shared by the Snakefile, the rule scripts and the tests.

A study (experiments/studies/*.yaml, schema in workflows/schemas/study.schema.yaml) names a
scene, fixed overrides and swept parameters. This module turns it into the run table (a
snakemake Paramspace over the full factorial), the `--set` overrides of each run, and, after
the runs, the summary table and the stacked time series (sweep.nc).

Only numpy, pandas, pyyaml and (for the post-processing) xarray are needed here, so that
`snakemake -n` works before the kernel or the analysis package exist.
"""
from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

SCHEMA_PATH = Path(__file__).resolve().parent.parent / "schemas" / "study.schema.yaml"

# Separator between a parameter's name and its value in run paths (snakemake's default).
PARAM_SEP = "~"

# Numeric global attributes of a result file that differ between runs; sweep.nc keeps them
# as variables on the swept dimensions instead of dropping them as conflicting attributes.
RUN_ATTRS = ("n_nodes", "n_points", "n_steps", "time_step_min", "time_step_max", "wall_time", "threads")


class StudyError(ValueError):
    """A study file that passes the schema but is inconsistent (names the key and the problem)."""


# --------------------------------------------------------------------------------------------
# Reading and checking a study
# --------------------------------------------------------------------------------------------

def load_study(path: str | Path) -> dict:
    """Read a study file, validate it against the schema (filling defaults) and check it."""
    path = Path(path)
    try:
        with path.open() as fh:
            study = yaml.safe_load(fh)
    except FileNotFoundError:
        raise StudyError(f"study file {str(path)!r} does not exist") from None
    except yaml.YAMLError as exc:
        raise StudyError(f"study file {str(path)!r} is not valid YAML: {exc}") from None
    if not isinstance(study, dict):
        raise StudyError(f"study file {str(path)!r} must hold a mapping, got {type(study).__name__}")
    validate_study(study, source=str(path))
    return study


def validate_study(study: dict, source: str = "study") -> None:
    """Schema validation through snakemake's `validate` (as the Snakefile does), then `check_study`.

    Fills the schema's defaults into `study` in place. Raises StudyError with one readable line
    (where, what is wrong, what was expected) instead of jsonschema's dump of the schema.
    """
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

    try:
        validate(study, str(SCHEMA_PATH))
    except WorkflowError as exc:
        # snakemake re-raises jsonschema's ValidationError as the context of a WorkflowError.
        error = exc.__context__
        if not (hasattr(error, "validator") and hasattr(error, "absolute_path")):
            raise
        raise StudyError(f"{source}: {_schema_message(error)}") from None
    try:
        check_study(study)
    except StudyError as exc:
        raise StudyError(f"{source}: {exc}") from None


_EXPECTED = {
    "minItems": "a non-empty list of values",
    "minProperties": "at least one entry",
    "uniqueItems": "distinct values",
}


def _schema_message(error) -> str:
    where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in error.absolute_path)
    where = where.lstrip(".") or "(top level)"
    message = f"{where}: {error.message}"
    schema = error.schema if isinstance(error.schema, dict) else {}
    if error.validator == "additionalProperties" and isinstance(schema.get("properties"), dict):
        message += f"; allowed keys: {', '.join(schema['properties'])}"
    elif error.validator in _EXPECTED:
        message += f" (expected {_EXPECTED[error.validator]})"
    elif error.validator != "required" and schema.get("description"):
        message += f" (expected: {' '.join(schema['description'].split())})"
    return message


def check_study(study: Mapping) -> None:
    """Consistency checks beyond the schema; raises StudyError naming the offending key.

    A study has either one scene (`scene` and `sweep` at the top level) or several `cases`,
    each with its own scene and sweep; each case is checked as a one-scene study, with errors
    prefixed by `cases.NAME.`.
    """
    if "cases" in study:
        single = [k for k in ("scene", "set", "sweep", "derived") if study.get(k)]
        if single:
            raise StudyError(f"{single[0]}: a study with `cases` takes scene, set, sweep and derived inside "
                             "each case, not at the top level")
        for name, case in study["cases"].items():
            try:
                _check_scene_study(case)
                _check_convergence(case)
            except StudyError as exc:
                raise StudyError(f"cases.{name}.{exc}") from None
        return
    missing = [k for k in ("scene", "sweep") if k not in study]
    if missing:
        raise StudyError(f"(top level): {missing[0]!r} is a required property (or give `cases`, each with its "
                         "own scene and sweep)")
    if "convergence" in study:
        raise StudyError("convergence: only a case of a study with `cases` takes a convergence block")
    _check_scene_study(study)


def _check_scene_study(study: Mapping) -> None:
    sweep = study["sweep"]
    derived = study.get("derived", {}) or {}
    fixed = study.get("set", {}) or {}
    for name in derived:
        if name not in sweep:
            raise StudyError(
                f"derived.{name}: the derived parameter is not swept; add it to `sweep` or remove it")
        if "." in name:
            raise StudyError(f"derived.{name}: a derived parameter's name may not contain dots")
    targets: dict[str, str] = {}
    for name in sweep:
        key = derived[name]["key"] if name in derived else name
        if key in targets:
            raise StudyError(
                f"sweep.{name}: sets scene key {key!r}, which sweep.{targets[key]} already sets")
        targets[key] = name
        if key in fixed:
            raise StudyError(
                f"sweep.{name}: sets scene key {key!r}, which is also fixed in `set`; keep only one")
        if "." not in key and name not in derived and key not in _TOP_LEVEL_SCALARS:
            # A bare word that is not a derived name is almost always a forgotten `derived` entry.
            raise StudyError(
                f"sweep.{name}: not a dotted scene key and not a derived parameter; "
                f"define derived.{name} or use the full key (e.g. bodies.beam.mesh.h)")
        values = sweep[name]
        kinds = {_kind(v) for v in values}
        if len(kinds) > 1:
            raise StudyError(f"sweep.{name}: values {values!r} mix types {sorted(kinds)}; use one type")


def _check_convergence(case: Mapping) -> None:
    conv = case.get("convergence")
    if not conv:
        return
    parameter = conv.get("parameter")
    if parameter is None:
        if len(case["sweep"]) != 1:
            raise StudyError(f"convergence.parameter: required when more than one key is swept "
                             f"(swept: {', '.join(case['sweep'])})")
    elif parameter not in case["sweep"]:
        raise StudyError(f"convergence.parameter: {parameter!r} is not swept; expected one of "
                         f"{', '.join(case['sweep'])}")
    key = parameter or next(iter(case["sweep"]))
    if conv["reference"] == "richardson" and not conv.get("order", _is_spacing(case, key)):
        raise StudyError(f"convergence.reference: 'richardson' extrapolates in a nodal spacing, and {key} is "
                         "not one (a key ending in .mesh.h); use analytic or finest, or set order: true")
    if conv.get("order", _is_spacing(case, key)):
        values = case["sweep"][key]
        if not all(_kind(v) == "number" and v > 0 for v in values):
            raise StudyError(f"convergence.parameter: {key} = {values!r}; an order in h needs positive spacings")


def _is_spacing(case: Mapping, key: str) -> bool:
    """Whether swept key `key` of a case is a nodal spacing (orders in h make sense for it)."""
    derived = case.get("derived", {}) or {}
    target = derived[key]["key"] if key in derived else key
    return target.endswith(".mesh.h")


# The scene's top-level keys that take a scalar (SPEC "Scene files"): the only bare words
# that can be swept without a `derived` entry.
_TOP_LEVEL_SCALARS = ("name", "description", "end_time", "cfl", "gravity")


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    return "string"


# --------------------------------------------------------------------------------------------
# Run table
# --------------------------------------------------------------------------------------------

def column_names(study: Mapping) -> dict[str, str]:
    """Swept key -> run-table column (and wildcard, and sweep.nc dimension) name.

    Derived parameters keep their name. A dotted scene key becomes its shortest trailing part
    (joined with "_") that no other column uses: bodies.beam.mesh.h -> "h", and with
    bodies.bar.mesh.h swept too, "beam_mesh_h" and "bar_mesh_h". Wildcards must be Python
    identifiers, which dotted keys are not.
    """
    keys = list(study["sweep"])
    derived = study.get("derived", {}) or {}
    parts = {k: k.split(".") for k in keys}
    depth = {k: 1 for k in keys}
    fixed_names = {k: k for k in keys if k in derived}

    def name(k: str) -> str:
        return fixed_names.get(k) or "_".join(parts[k][-depth[k]:])

    while True:
        names = {k: name(k) for k in keys}
        clashes = {k for k in keys for j in keys if j != k and names[j] == names[k]}
        growable = {k for k in clashes if k not in fixed_names and depth[k] < len(parts[k])}
        if not clashes:
            break
        if not growable:
            raise StudyError(f"sweep: parameters {sorted(clashes)} map to the same name; rename a derived one")
        for k in growable:
            depth[k] += 1
    for k, n in names.items():
        if not n.isidentifier():
            raise StudyError(f"sweep.{k}: column name {n!r} is not an identifier")
    return names


def run_table(study: Mapping) -> pd.DataFrame:
    """The full factorial of the swept values, one row per run, columns from `column_names`."""
    names = column_names(study)
    keys = list(study["sweep"])
    rows = list(itertools.product(*(study["sweep"][k] for k in keys)))
    table = pd.DataFrame(rows, columns=[names[k] for k in keys])
    return table


def param_space(study: Mapping):
    """The snakemake Paramspace of the run table: pattern "h~{h}/impact_speed~{impact_speed}"."""
    from snakemake.utils import Paramspace

    return Paramspace(run_table(study), param_sep=PARAM_SEP)


# Keys a case inherits from its study when it does not set them itself.
_INHERITED = ("threads", "results_dir")


def study_cases(study: Mapping) -> dict[str, dict]:
    """Case name -> a one-scene study (name, scene, set, sweep, derived, banthia, threads, ...).

    A one-scene study is its own single case, named "" (its runs keep their paths
    runs/<parameters>/); with `cases`, each case's runs live under runs/<case>/<parameters>/.
    """
    if "cases" not in study:
        return {"": dict(study)}
    cases = {}
    for name, case in study["cases"].items():
        entry = {"name": name, "set": {}, "derived": {}, "banthia": False}
        entry.update({k: study[k] for k in _INHERITED if k in study})
        entry.update(case)
        cases[name] = entry
    return cases


def case_runs(study: Mapping) -> dict[str, dict]:
    """Run path (relative to runs/) -> {"case", "params" (column -> value), "pattern"} for every run.

    The pattern is the run's path within its case ("h~0.01"); the run path prefixes the case
    name for a study with `cases` ("bar/h~0.01").
    """
    runs = {}
    for name, case in study_cases(study).items():
        space = param_space(case)
        records = space.dataframe.to_dict("records")
        for pattern, params in zip(space.instance_patterns, records):
            path = f"{name}/{pattern}" if name else pattern
            runs[path] = {"case": name, "params": {k: _plain(v) for k, v in params.items()}, "pattern": pattern}
    return runs


def convergence_parameter(case: Mapping) -> tuple[str, str, bool]:
    """(swept key, run-table column, whether it is a nodal spacing) of a case's convergence block."""
    conv = case.get("convergence") or {}
    key = conv.get("parameter") or next(iter(case["sweep"]))
    return key, column_names(case)[key], bool(conv.get("order", _is_spacing(case, key)))


def _plain(value: Any) -> Any:
    """numpy/pandas scalars -> Python scalars (for JSON and templates)."""
    return value.item() if hasattr(value, "item") else value


def _fill_template(template: Any, value: Any) -> Any:
    if isinstance(template, str):
        if "{value}" not in template:
            return template
        text = template.replace("{value}", json.dumps(value) if isinstance(value, str) else str(value))
        return yaml.safe_load(text)
    if isinstance(template, list):
        return [_fill_template(t, value) for t in template]
    if isinstance(template, dict):
        return {k: _fill_template(t, value) for k, t in template.items()}
    return template


def run_settings(study: Mapping, params: Mapping[str, Any]) -> dict[str, Any]:
    """Scene key -> value for one run: the fixed `set` entries, then the swept ones.

    `params` maps run-table column names to this run's values (a Paramspace instance).
    """
    names = column_names(study)
    derived = study.get("derived", {}) or {}
    settings = dict(study.get("set", {}) or {})
    for key, column in names.items():
        if column not in params:
            raise StudyError(f"run parameters {dict(params)!r} lack column {column!r} (sweep.{key})")
        value = _plain(params[column])
        if key in derived:
            entry = derived[key]
            settings[entry["key"]] = _fill_template(entry.get("template", "{value}"), value)
        else:
            settings[key] = value
    return settings


def run_overrides(study: Mapping, params: Mapping[str, Any]) -> list[str]:
    """The run's overrides as "KEY=VALUE" strings (VALUE is JSON, which the CLI reads as YAML)."""
    return [f"{key}={json.dumps(_plain(value))}" for key, value in run_settings(study, params).items()]


def cli_set_args(study: Mapping, params: Mapping[str, Any]) -> str:
    """The overrides as a shell-quoted `--set K=V ...` argument string."""
    import shlex

    return " ".join(f"--set {shlex.quote(o)}" for o in run_overrides(study, params))


def run_label(study: Mapping, params: Mapping[str, Any], columns: Sequence[str] | None = None) -> str:
    """A legend label such as "h = 0.012, impact_speed = 0.881 m/s"."""
    derived = study.get("derived", {}) or {}
    units = {column_names(study)[k]: derived[k].get("units") for k in derived}
    params = dict(params.items())  # a mapping or a table row (pandas Series)
    columns = list(columns) if columns is not None else list(params)
    bits = []
    for c in columns:
        u = units.get(c)
        bits.append(f"{c} = {_plain(params[c])}" + (f" {u}" if u else ""))
    return ", ".join(bits)


# --------------------------------------------------------------------------------------------
# Resources
# --------------------------------------------------------------------------------------------

# Fallbacks when the sizes cannot be estimated (otmfrac.scene not importable yet).
DEFAULT_MEM_MB = 2000
DEFAULT_RUNTIME_MIN = 60
# Python, numpy and the mesher sit on top of the kernel's arrays.
BASE_MEM_MB = 400
# estimate_sizes' runtime is a rough per-point-step model; a scheduler kills jobs that overrun
# their limit, so ask for generously more.
RUNTIME_SAFETY = 3.0


def resources_from_sizes(sizes: Mapping[str, Any] | None, threads: int, attempt: int = 1) -> dict[str, int]:
    """mem_mb and runtime (minutes) for a run from `estimate_sizes`, growing with the attempt."""
    if not sizes:
        return {"mem_mb": DEFAULT_MEM_MB * attempt, "runtime": DEFAULT_RUNTIME_MIN * attempt}
    mem = BASE_MEM_MB + 1.5 * float(sizes["memory_bytes"]) / 1e6
    # The per-point-step cost is for one thread; assume a parallel efficiency of 70 %.
    seconds = RUNTIME_SAFETY * float(sizes["runtime_s"]) / max(1.0, 0.7 * threads)
    return {"mem_mb": int(math.ceil(mem * attempt)),
            "runtime": int(math.ceil((5.0 + seconds / 60.0) * attempt))}


def estimate_run_sizes(scene_path: str | Path, overrides: Sequence[str]) -> dict | None:
    """`otmfrac.scene.estimate_sizes` of the run's resolved scene; None while that API is missing."""
    try:
        from otmfrac.scene import estimate_sizes, load_scene
    except ImportError:
        return None
    scene = load_scene(str(scene_path), list(overrides))
    return dict(estimate_sizes(scene))


# --------------------------------------------------------------------------------------------
# Post-processing
# --------------------------------------------------------------------------------------------

def common_time_grid(datasets: Sequence) -> np.ndarray:
    """The grid all runs are compared on.

    Step: the finest sampling interval of any run (median spacing of the distinct sample times,
    so that a short last interval ending exactly at end_time, or a sample repeated when the
    output interval is below the time step, does not count). Span: from the latest first sample to
    the earliest last sample, so that no run is extrapolated.
    """
    if not datasets:
        raise ValueError("common_time_grid: no datasets")
    starts, ends, steps = [], [], []
    for i, ds in enumerate(datasets):
        if "time" not in ds.coords:
            raise ValueError(f"common_time_grid: dataset {i} has no 'time' coordinate")
        t = np.unique(np.asarray(ds["time"].values, dtype=float))
        if t.size < 2:
            raise ValueError(f"common_time_grid: dataset {i} has {t.size} time sample(s), need 2")
        starts.append(t[0])
        ends.append(t[-1])
        steps.append(float(np.median(np.diff(t))))
    t0, t1, dt = max(starts), min(ends), min(steps)
    if not dt > 0:
        raise ValueError(f"common_time_grid: non-increasing time samples (step {dt})")
    if t1 < t0:
        raise ValueError(f"common_time_grid: the runs' time spans do not overlap ({t0} > {t1})")
    # The tolerance keeps a last sample that lands on t1 up to rounding.
    n = int(math.floor((t1 - t0) / dt * (1.0 + 1e-9))) + 1
    return np.minimum(t0 + dt * np.arange(n), t1)


def _time_series(ds):
    """The variables on `time`, with repeated sample times dropped (interpolation needs them
    distinct; a repeat is the same state sampled twice, so keeping the last loses nothing)."""
    names = [v for v in ds.data_vars if "time" in ds[v].dims]
    return ds[names].drop_duplicates("time", keep="last").sortby("time")


def stack_sweep(datasets: Sequence, table: pd.DataFrame, study: Mapping | None = None):
    """Interpolate every run's time series onto the common grid and stack them on the swept dims.

    `table` holds one row per dataset (same order) with the swept columns. Returns an xarray
    Dataset with dims (*swept columns, time, ...); combinations absent from `table` are NaN.
    """
    import xarray as xr

    if len(datasets) != len(table):
        raise ValueError(f"stack_sweep: {len(datasets)} datasets but {len(table)} table rows")
    columns = list(table.columns)
    grid = common_time_grid(datasets)
    parts = []
    for i, ds in enumerate(datasets):
        series = _time_series(ds).interp(time=grid)
        for name in RUN_ATTRS:
            if name in ds.attrs:
                series[name] = xr.DataArray(float(ds.attrs[name]))
        parts.append(series.expand_dims(run=[i]))
    stacked = xr.concat(parts, dim="run", combine_attrs="drop_conflicts", join="outer")
    stacked = stacked.assign_coords({c: ("run", table[c].to_numpy()) for c in columns})
    if len(columns) == 1:
        stacked = stacked.swap_dims(run=columns[0]).drop_vars("run")
    else:
        stacked = stacked.set_index(run=columns).unstack("run")
    stacked = stacked.transpose(*columns, ...)
    for name in stacked.data_vars:
        if name in datasets[0].variables:
            stacked[name].attrs = dict(datasets[0][name].attrs)
    stacked["time"].attrs = {"units": "s", "long_name": "simulated time (common grid of the sweep)"}
    if study is not None:
        names = column_names(study)
        derived = study.get("derived", {}) or {}
        for key, column in names.items():
            attrs = {"long_name": f"swept parameter {column}"}
            if key in derived:
                attrs["scene_key"] = derived[key]["key"]
                if derived[key].get("units"):
                    attrs["units"] = derived[key]["units"]
            else:
                attrs["scene_key"] = key
            stacked[column].attrs = attrs
        stacked.attrs["study"] = json.dumps(study, default=str)
        stacked.attrs["title"] = f"otmfrac sweep {study.get('name', '')}".strip()
    for name in RUN_ATTRS:
        if name in stacked.data_vars:
            stacked[name].attrs = {"long_name": f"result file attribute {name}"}
    # netCDF attributes cannot be booleans or None.
    stacked.attrs = {k: (int(v) if isinstance(v, bool) else v)
                     for k, v in stacked.attrs.items() if v is not None}
    return stacked


def summary_table(datasets: Sequence, table: pd.DataFrame, summary_row: Callable,
                  patterns: Sequence[str] | None = None) -> pd.DataFrame:
    """One row per run: its parameters, its run path (when given), then `summary_row(ds)`."""
    if len(datasets) != len(table):
        raise ValueError(f"summary_table: {len(datasets)} datasets but {len(table)} table rows")
    rows = []
    for i, ds in enumerate(datasets):
        row = {c: _plain(table.iloc[i][c]) for c in table.columns}
        if patterns is not None:
            row["run"] = patterns[i]
        scalars = dict(summary_row(ds))
        clash = set(scalars) & set(row)
        if clash:
            raise ValueError(f"summary_table: summary_row keys {sorted(clash)} clash with run parameters")
        row.update(scalars)
        rows.append(row)
    return pd.DataFrame(rows)


def overlay_groups(table: pd.DataFrame, column: str) -> list[tuple[dict, list[int]]]:
    """Groups of runs that differ only in `column`: [(fixed values of the others, row indices)]."""
    others = [c for c in table.columns if c != column]
    if not others:
        return [({}, list(range(len(table))))]
    groups = []
    for key, frame in table.groupby(others, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        groups.append(({c: _plain(v) for c, v in zip(others, key)}, list(frame.index)))
    return groups


def group_dir_name(fixed: Mapping[str, Any]) -> str:
    """Directory name of an overlay group: "h~0.012" or "all" when nothing else is swept."""
    if not fixed:
        return "all"
    return "_".join(f"{c}{PARAM_SEP}{v}" for c, v in fixed.items())
