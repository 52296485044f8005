"""The Snakemake study workflow: study schema, run table, overrides, post-processing, dry runs.

Every snakemake invocation runs in a temporary copy of Snakefile, workflows/ and experiments/, so
the tests never write into the repository's results/ or .snakemake/.
"""
from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "workflows" / "scripts"
DROP_WEIGHT_SCENE = ROOT / "experiments" / "scenes" / "drop_weight_hsc.yaml"
BAR_SCENE = ROOT / "experiments" / "scenes" / "bar_impact.yaml"

pytest.importorskip("snakemake")


def _load_studylib():
    spec = importlib.util.spec_from_file_location("studylib", SCRIPTS / "studylib.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("studylib", module)
    spec.loader.exec_module(module)
    return module


studylib = _load_studylib()


def _kernel_ready() -> bool:
    try:
        import otmfrac._core as core
    except ImportError:
        return False
    return hasattr(core, "Simulation")


def _workflow_copy(tmp_path: Path) -> Path:
    """A copy of the workflow and the experiment files to run snakemake in."""
    work = tmp_path / "wf"
    work.mkdir()
    shutil.copy(ROOT / "Snakefile", work / "Snakefile")
    shutil.copytree(ROOT / "workflows", work / "workflows",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "experiments", work / "experiments",
                    ignore=shutil.ignore_patterns("__pycache__", "*.npz"))
    return work


def _snakemake(work: Path, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snakemake", "--directory", str(work),
                           "--snakefile", str(work / "Snakefile"), *args],
                          cwd=work, capture_output=True, text=True, timeout=timeout)


def _run_study(tmp_path: Path, study_file: str, timeout: float) -> tuple[Path, Path, Path]:
    """Run a shipped study end to end in a workflow copy with results under tmp_path/results;
    returns (workflow copy, results_dir, the study's output directory). Fails with the logs."""
    work = _workflow_copy(tmp_path)
    results = tmp_path / "results"
    name = yaml.safe_load((work / study_file).read_text())["name"]
    proc = _snakemake(work, "-j2", "--configfile", study_file, "--config", f"results_dir={results}",
                      timeout=timeout)
    out = results / name
    logs = "".join(p.read_text() for p in (out / "logs").rglob("*.log")) if (out / "logs").exists() else ""
    assert proc.returncode == 0, proc.stdout + proc.stderr + logs
    return work, results, out


def _job_count(output: str, rule: str) -> int:
    match = re.search(rf"^{rule}\s+(\d+)\s*$", output, flags=re.MULTILINE)
    return int(match.group(1)) if match else 0


def _study(**changes) -> dict:
    study = {"name": "t", "scene": "experiments/scenes/bar_impact.yaml",
             "sweep": {"bodies.bar.mesh.h": [0.005, 0.004]}}
    study.update(changes)
    return study


# ---------------------------------------------------------------------------------------------
# Schema and consistency checks
# ---------------------------------------------------------------------------------------------

def test_schema_rejects_unknown_key_and_names_it():
    # A misspelt top-level key ("sweeps") must be an error naming it, not silently ignored.
    with pytest.raises(studylib.StudyError, match=r"'sweeps' was unexpected"):
        studylib.validate_study(_study(sweeps={"x.y": [1]}))


def test_schema_rejects_empty_sweep_and_names_it():
    # An empty sweep (no runs at all) and an empty value list both name where they are.
    with pytest.raises(studylib.StudyError, match=r"^study: sweep: \{\} should be non-empty"):
        studylib.validate_study(_study(sweep={}))
    with pytest.raises(studylib.StudyError, match=r"sweep\.bodies\.bar\.mesh\.h: \[\] should be non-empty"):
        studylib.validate_study(_study(sweep={"bodies.bar.mesh.h": []}))


def test_schema_rejects_non_list_and_non_scalar_values():
    # A bare number instead of a list, and a list item that is itself a list (vectors go through `derived`).
    with pytest.raises(studylib.StudyError, match=r"sweep\.bodies\.bar\.mesh\.h: 0\.01 is not of type 'array'"):
        studylib.validate_study(_study(sweep={"bodies.bar.mesh.h": 0.01}))
    with pytest.raises(studylib.StudyError, match=r"sweep\.bodies\.bar\.velocity\[0\]"):
        studylib.validate_study(_study(sweep={"bodies.bar.velocity": [[0, 0, -1]]}))


def test_schema_fills_defaults():
    # Keys left out take the schema's defaults (what the Snakefile then relies on).
    study = _study()
    studylib.validate_study(study)
    assert (study["threads"], study["set"], study["derived"], study["results_dir"], study["banthia"]) == \
        (1, {}, {}, "results", True)


def test_consistency_checks_name_the_key():
    # Things the schema cannot express: a derived parameter that is not swept, a bare word that
    # is neither a scene key nor derived, and a key both fixed and swept.
    with pytest.raises(studylib.StudyError, match=r"derived\.speed: the derived parameter is not swept"):
        studylib.validate_study(_study(derived={"speed": {"key": "bodies.bar.velocity"}}))
    with pytest.raises(studylib.StudyError, match=r"sweep\.speed: not a dotted scene key"):
        studylib.validate_study(_study(sweep={"speed": [1.0]}))
    with pytest.raises(studylib.StudyError, match=r"also fixed in `set`"):
        studylib.validate_study(_study(set={"bodies.bar.mesh.h": 0.003}))


def test_checked_in_studies_are_valid():
    # The shipped studies pass the schema and the checks.
    for name in ("default", "tiny", "convergence", "convergence_tiny"):
        study = studylib.load_study(ROOT / "experiments" / "studies" / f"{name}.yaml")
        assert study["name"] == name


# ---------------------------------------------------------------------------------------------
# Run table and overrides
# ---------------------------------------------------------------------------------------------

def test_default_paramspace_has_the_nine_combinations():
    # 3 spacings x 3 drop-weight speeds, full factorial, each pattern naming its parameters.
    study = studylib.load_study(ROOT / "experiments" / "studies" / "default.yaml")
    space = studylib.param_space(study)
    table = space.dataframe
    assert list(table.columns) == ["h", "impact_speed"]
    combos = set(map(tuple, table.to_numpy().tolist()))
    h_values = study["sweep"]["bodies.beam.mesh.h"]
    assert combos == {(h, v) for h in h_values for v in (0.881, 1.76, 2.64)}
    patterns = list(space.instance_patterns)
    assert len(set(patterns)) == 9
    assert f"h~{h_values[0]}/impact_speed~0.881" in patterns
    assert space.wildcard_pattern == "h~{h}/impact_speed~{impact_speed}"


def test_overrides_from_wildcards_apply_the_derived_template():
    # A run's wildcards (strings, as snakemake passes them) become typed values, and the derived
    # impact speed becomes the hammer velocity vector [0, 0, -v]; `set` entries come first.
    study = studylib.load_study(ROOT / "experiments" / "studies" / "default.yaml")
    space = studylib.param_space(study)
    params = space.instance({"h": "0.009", "impact_speed": "1.76"})
    overrides = studylib.run_overrides(study, params)
    assert overrides == ["bodies.beam.mesh.h_far=0.015", "end_time=0.001", "bodies.beam.mesh.h=0.009",
                         "rigid.hammer.velocity=[0, 0, -1.76]"]
    assert studylib.cli_set_args(study, params).count("--set ") == 4


def test_column_names_grow_until_unique():
    # Two swept keys ending in "h" keep just enough of their paths to differ.
    study = _study(sweep={"bodies.bar.mesh.h": [1], "bodies.beam.mesh.h": [2], "end_time": [1e-4]})
    assert studylib.column_names(study) == {"bodies.bar.mesh.h": "bar_mesh_h",
                                            "bodies.beam.mesh.h": "beam_mesh_h", "end_time": "end_time"}


def test_resources_scale_with_estimated_sizes():
    # 1 GB of estimated state at attempt 2 asks for twice the memory of attempt 1; missing sizes
    # fall back to the documented defaults.
    sizes = {"memory_bytes": 1e9, "runtime_s": 600.0}
    one = studylib.resources_from_sizes(sizes, threads=1, attempt=1)
    two = studylib.resources_from_sizes(sizes, threads=1, attempt=2)
    assert one["mem_mb"] == studylib.BASE_MEM_MB + 1500
    assert two["mem_mb"] == 2 * one["mem_mb"]
    assert one["runtime"] == 5 + 30  # 3 x 600 s on 1 thread (efficiency floor at 1) + 5 min
    assert studylib.resources_from_sizes(None, 1)["mem_mb"] == studylib.DEFAULT_MEM_MB


# ---------------------------------------------------------------------------------------------
# Post-processing on synthetic datasets
# ---------------------------------------------------------------------------------------------

def _series(t, slope, gauge=("g1",)):
    t = np.asarray(t, dtype=float)
    return xr.Dataset(
        {"impact_force": ("time", slope * t, {"units": "N", "long_name": "impact"}),
         "gauge_strain": (("time", "gauge"), np.outer(slope * t, [1.0])),
         "failed": (("snapshot_time", "point"), np.zeros((2, 3), dtype="i1"))},
        coords={"time": t, "gauge": list(gauge), "snapshot_time": [0.0, t[-1]]},
        attrs={"n_steps": 100, "wall_time": float(slope), "scene": json.dumps({"slope": slope})})


def test_common_time_grid_finest_step_within_shortest_span():
    # Runs sampled every 2 us to 100 us and every 1 us to 80 us: the grid has the finer step
    # and ends at the shorter end, 81 samples.
    a = _series(np.arange(51) * 2e-6, 1.0)
    b = _series(np.arange(81) * 1e-6, 2.0)
    grid = studylib.common_time_grid([a, b])
    assert grid.size == 81
    assert grid[0] == 0.0 and grid[-1] == pytest.approx(80e-6, rel=1e-12)
    assert np.allclose(np.diff(grid), 1e-6, rtol=1e-9)


def test_repeated_sample_times_are_tolerated():
    # A run whose output interval is below its time step samples some times twice (seen with
    # the bar scene): the grid uses the distinct times and interpolation still reproduces the
    # linear series exactly (to round-off, 1e-9).
    t = np.arange(21) * 1e-6
    repeated = _series(np.sort(np.concatenate([t, t[5:8]])), 3.0)
    grid = studylib.common_time_grid([repeated])
    assert grid.size == 21
    table = pd.DataFrame({"h": [0.01]})
    stacked = studylib.stack_sweep([repeated], table)
    assert np.allclose(stacked["impact_force"].sel(h=0.01).values, 3.0 * grid, rtol=1e-9, atol=1e-15)


def test_stack_sweep_puts_runs_on_the_swept_dims():
    # Four linear series on a 2 x 2 sweep: linear interpolation is exact for them (to round-off,
    # hence 1e-9), each lands at its (h, speed) cell, snapshots are dropped, and the differing
    # wall_time attribute becomes a variable on the swept dims.
    table = pd.DataFrame({"h": [0.01, 0.01, 0.02, 0.02], "impact_speed": [1.0, 2.0, 1.0, 2.0]})
    slopes = [1.0, 2.0, 3.0, 4.0]
    datasets = [_series(np.arange(51) * 2e-6, s) if i % 2 else _series(np.arange(101) * 1e-6, s)
                for i, s in enumerate(slopes)]
    study = _study(sweep={"bodies.bar.mesh.h": [0.01, 0.02], "impact_speed": [1.0, 2.0]},
                   derived={"impact_speed": {"key": "bodies.bar.velocity", "units": "m/s"}})
    stacked = studylib.stack_sweep(datasets, table, study)
    assert stacked["impact_force"].dims == ("h", "impact_speed", "time")
    assert stacked.sizes["time"] == 101  # both spans end at 100 us; the finer step is 1 us
    assert "failed" not in stacked
    t = stacked["time"].values
    for s, (h, v) in zip(slopes, table.itertuples(index=False)):
        got = stacked["impact_force"].sel(h=h, impact_speed=v).values
        assert np.allclose(got, s * t, rtol=1e-9, atol=1e-12)
        assert float(stacked["wall_time"].sel(h=h, impact_speed=v)) == s
    assert stacked["impact_speed"].attrs == {"long_name": "swept parameter impact_speed",
                                             "scene_key": "bodies.bar.velocity", "units": "m/s"}
    assert stacked["h"].attrs["scene_key"] == "bodies.bar.mesh.h"


def test_summary_table_rows_lead_with_parameters():
    # One row per run: parameters, the run path, then whatever summary_row returns.
    table = pd.DataFrame({"h": [0.01, 0.02]})
    datasets = [_series(np.arange(5) * 1e-6, s) for s in (1.0, 2.0)]
    out = studylib.summary_table(datasets, table, lambda ds: {"wall_time": ds.attrs["wall_time"]},
                                 patterns=["h~0.01", "h~0.02"])
    assert list(out.columns) == ["h", "run", "wall_time"]
    assert out["wall_time"].tolist() == [1.0, 2.0]


def test_overlay_groups_fix_the_other_parameters():
    # Overlays by speed: one group per h, each with that h's runs in table order.
    table = pd.DataFrame({"h": [0.01, 0.01, 0.02, 0.02], "impact_speed": [1.0, 2.0, 1.0, 2.0]})
    groups = studylib.overlay_groups(table, "impact_speed")
    assert groups == [({"h": 0.01}, [0, 1]), ({"h": 0.02}, [2, 3])]
    assert studylib.group_dir_name(groups[0][0]) == "h~0.01"


# ---------------------------------------------------------------------------------------------
# Snakemake itself
# ---------------------------------------------------------------------------------------------

@pytest.mark.skipif(not DROP_WEIGHT_SCENE.exists(), reason="experiments/scenes/drop_weight_hsc.yaml not written yet")
def test_dry_run_of_the_default_study_lists_nine_simulations(tmp_path):
    # `snakemake -n` with no --configfile picks the default study: 9 simulate jobs, 1 summarise.
    work = _workflow_copy(tmp_path)
    proc = _snakemake(work, "-n", "--quiet", "rules")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout + proc.stderr
    assert _job_count(out, "simulate") == 9
    assert _job_count(out, "summarise") == 1
    assert _job_count(out, "export_vtk") == 0  # not part of the default target
    assert not (work / "results").exists()  # a dry run writes no results


def test_dry_run_of_another_study_does_not_inherit_the_default_sweep(tmp_path):
    # --configfile tiny.yaml replaces the default study wholesale: 2 x 2 = 4 runs (a key-by-key
    # merge would have added the default's swept keys and made more).
    work = _workflow_copy(tmp_path)
    proc = _snakemake(work, "-n", "--quiet", "rules", "--configfile", "experiments/studies/tiny.yaml")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _job_count(proc.stdout + proc.stderr, "simulate") == 4


def test_invalid_study_stops_snakemake_with_the_key(tmp_path):
    # Snakemake exits non-zero and the message names the offending key.
    work = _workflow_copy(tmp_path)
    (work / "bad.yaml").write_text(yaml.safe_dump(_study(name="bad", sweep={"bodies.bar.mesh.h": []})))
    proc = _snakemake(work, "-n", "--configfile", "bad.yaml")
    assert proc.returncode != 0
    assert "sweep.bodies.bar.mesh.h: [] should be non-empty" in proc.stdout + proc.stderr


def _synthetic_study(tmp_path: Path) -> Path:
    """A workflow copy whose 2 x 2 study already has synthetic result files (fx.make_result)."""
    try:
        import analysis_fixtures as fx
    except ImportError:
        from tests import analysis_fixtures as fx
    work = _workflow_copy(tmp_path)
    shutil.copy(work / "experiments" / "scenes" / "bar_impact.yaml", work / "scene.yaml")
    study = {"name": "synthetic", "scene": "scene.yaml",
             "sweep": {"bodies.beam.mesh.h": [0.01, 0.02], "impact_speed": [0.881, 2.64]},
             "derived": {"impact_speed": {"key": "rigid.hammer.velocity", "template": [0, 0, "-{value}"],
                                          "units": "m/s"}}}
    (work / "study.yaml").write_text(yaml.safe_dump(study))
    space = studylib.param_space(studylib.load_study(work / "study.yaml"))
    for pattern, row in zip(space.instance_patterns, space.dataframe.itertuples(index=False)):
        path = work / "results" / "synthetic" / "runs" / pattern / "result.nc"
        path.parent.mkdir(parents=True)
        fx.make_result(impact_speed=row.impact_speed).to_netcdf(path, engine="netcdf4")
    return work


def _run_targets(work: Path, targets: list[str]) -> subprocess.CompletedProcess:
    out = work / "results" / "synthetic"
    # Targets first: --configfile takes every following word as a file.
    proc = _snakemake(work, "-j2", *targets, "--configfile", "study.yaml")
    logs = "".join(p.read_text() for p in (out / "logs").rglob("*.log")) if (out / "logs").exists() else ""
    assert proc.returncode == 0, proc.stdout + proc.stderr + logs
    assert _job_count(proc.stdout + proc.stderr, "simulate") == 0  # the results were already there
    return proc


def test_summarise_rule_on_synthetic_results(tmp_path):
    # The summarise rule runs through snakemake on synthetic result files, so its script is
    # exercised without the kernel: summary.csv gets a row per run with the swept columns first,
    # sweep.nc the swept dims.
    pytest.importorskip("otmfrac.analysis.summary")
    work = _synthetic_study(tmp_path)
    out = work / "results" / "synthetic"
    _run_targets(work, ["results/synthetic/summary.csv", "results/synthetic/sweep.nc"])
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 4
    assert list(summary.columns[:3]) == ["h", "impact_speed", "run"]
    assert sorted(summary["impact_speed"].unique().tolist()) == [0.881, 2.64]
    with xr.open_dataset(out / "sweep.nc", engine="netcdf4") as sweep:
        assert sweep["impact_force"].dims[:2] == ("h", "impact_speed")
        assert sweep.sizes["h"] == 2 and sweep.sizes["impact_speed"] == 2
        # The synthetic impact pulse scales with the speed: the stacked peaks keep that ratio
        # (same grid as the inputs, so no interpolation error; 1e-9 is round-off).
        peaks = sweep["impact_force"].max("time")
        ratio = float(peaks.sel(h=0.01, impact_speed=2.64) / peaks.sel(h=0.01, impact_speed=0.881))
        assert ratio == pytest.approx(2.64 / 0.881, rel=1e-9)


@pytest.mark.slow
def test_figure_and_banthia_rules_on_synthetic_results(tmp_path):
    # The plotting and Banthia rules on synthetic results (a smoke test of the scripts' wiring:
    # the files exist and banthia.csv has a row per run with the parameters first).
    pytest.importorskip("otmfrac.analysis.figures")
    work = _synthetic_study(tmp_path)
    out = work / "results" / "synthetic"
    _run_targets(work, ["results/synthetic/banthia.csv", "results/synthetic/figures/by_h",
                        "results/synthetic/figures/runs/h~0.01/impact_speed~0.881"])
    banthia = pd.read_csv(out / "banthia.csv")
    assert len(banthia) == 4 and list(banthia.columns[:2]) == ["h", "impact_speed"]
    assert (out / "figures" / "banthia_question.png").stat().st_size > 0
    # by_h: one group per impact speed, each with the overlay figures
    groups = sorted(p.name for p in (out / "figures" / "by_h").iterdir() if p.is_dir())
    assert groups == ["impact_speed~0.881", "impact_speed~2.64"]
    assert list((out / "figures" / "by_h" / "impact_speed~0.881").glob("*.png"))
    assert list((out / "figures" / "runs" / "h~0.01" / "impact_speed~0.881").glob("*.png"))


@pytest.mark.slow
@pytest.mark.skipif(not _kernel_ready(), reason="otmfrac._core has no Simulation yet")
@pytest.mark.skipif(not BAR_SCENE.exists(), reason="experiments/scenes/bar_impact.yaml missing")
def test_tiny_study_end_to_end(tmp_path):
    # The real chain on the bar scene: 4 simulations, then summary, sweep and figures, written
    # under a temporary results_dir.
    _, _, out = _run_study(tmp_path, "experiments/studies/tiny.yaml", timeout=900)
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 4
    assert {"h", "impact_speed", "run"} <= set(summary.columns)
    with xr.open_dataset(out / "sweep.nc", engine="netcdf4") as sweep:
        assert {"h", "impact_speed"} <= set(sweep.dims)
        assert sweep.sizes["h"] == 2 and sweep.sizes["impact_speed"] == 2
    assert list((out / "figures" / "runs").rglob("*.png"))
    assert list((out / "figures" / "by_impact_speed").rglob("*.png"))
    assert list((out / "figures" / "by_h").rglob("*.png"))
    assert len(list((out / "runs").rglob("result.nc"))) == 4
    assert not (out / "banthia.csv").exists()  # tiny sets banthia: false
