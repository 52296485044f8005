"""Studies with several cases (the convergence study): schema, run paths, dry run, tiny end to end.

As in test_workflow.py, every snakemake call runs in a temporary copy of the workflow.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import xarray as xr
import yaml

from test_workflow import ROOT, _job_count, _kernel_ready, _run_study, _snakemake, _workflow_copy, studylib

STUDIES = ROOT / "experiments" / "studies"


def _cases_study(**case_changes) -> dict:
    case = {"scene": "experiments/scenes/bar_impact.yaml", "sweep": {"bodies.bar.mesh.h": [0.01, 0.008]},
            "convergence": {"quantities": ["bar_wave_speed"], "reference": "analytic"}}
    case.update(case_changes)
    return {"name": "c", "cases": {"bar": case,
                                   "cfl": {"scene": "experiments/scenes/bar_impact.yaml", "sweep": {"cfl": [0.2, 0.3]}}}}


def test_cases_study_validates_and_fills_case_defaults():
    # A study with cases needs no top-level scene or sweep; each case inherits threads and
    # results_dir and gets empty set/derived.
    study = _cases_study()
    studylib.validate_study(study)
    cases = studylib.study_cases(study)
    assert list(cases) == ["bar", "cfl"]
    assert (cases["bar"]["threads"], cases["bar"]["set"], cases["bar"]["derived"]) == (1, {}, {})
    assert cases["cfl"]["name"] == "cfl"


def test_cases_study_errors_name_the_case_and_key():
    # Top-level scene next to cases, a swept-key error inside a case, a convergence parameter
    # that is not swept, and Richardson on a non-spacing parameter each name where they are.
    study = _cases_study()
    study["scene"] = "experiments/scenes/bar_impact.yaml"
    with pytest.raises(studylib.StudyError, match=r"scene: a study with `cases` takes scene"):
        studylib.validate_study(study)
    with pytest.raises(studylib.StudyError, match=r"cases\.bar\.sweep\.speed: not a dotted scene key"):
        studylib.validate_study(_cases_study(sweep={"speed": [1.0]}))
    with pytest.raises(studylib.StudyError, match=r"cases\.bar\.convergence\.parameter: 'cfl' is not swept"):
        studylib.validate_study(_cases_study(convergence={"parameter": "cfl", "quantities": ["bar_wave_speed"],
                                                          "reference": "analytic"}))
    with pytest.raises(studylib.StudyError, match=r"cases\.bar\.convergence\.reference: 'richardson'"):
        studylib.validate_study(_cases_study(sweep={"cfl": [0.2, 0.3]},
                                             convergence={"quantities": ["bar_wave_speed"], "reference": "richardson"}))
    with pytest.raises(studylib.StudyError, match=r"cases\.bar\.convergence: 'reference' is a required property"):
        studylib.validate_study(_cases_study(convergence={"quantities": ["bar_wave_speed"]}))
    with pytest.raises(studylib.StudyError, match=r"'scene' is a required property \(or give `cases`"):
        studylib.validate_study({"name": "x", "sweep": {"cfl": [0.1]}})


def test_case_runs_prefix_the_case_and_one_scene_studies_keep_their_paths():
    # With cases every run lives under runs/<case>/; a one-scene study's paths are unchanged
    # (existing results stay valid).
    study = _cases_study()
    studylib.validate_study(study)
    runs = studylib.case_runs(study)
    assert list(runs) == ["bar/h~0.01", "bar/h~0.008", "cfl/cfl~0.2", "cfl/cfl~0.3"]
    assert runs["bar/h~0.008"] == {"case": "bar", "params": {"h": 0.008}, "pattern": "h~0.008"}
    assert studylib.convergence_parameter(studylib.study_cases(study)["bar"]) == ("bodies.bar.mesh.h", "h", True)
    tiny = studylib.load_study(STUDIES / "tiny.yaml")
    assert list(studylib.case_runs(tiny)) == list(studylib.param_space(tiny).instance_patterns)


def test_dry_run_of_the_convergence_study(tmp_path):
    # 5 bar + 5 gamma + 5 cfl + 4 Griffith + 4 drop-weight runs, a summary per case, one
    # convergence job; no single-scene post-processing rules.
    work = _workflow_copy(tmp_path)
    proc = _snakemake(work, "-n", "--quiet", "rules", "--configfile", "experiments/studies/convergence.yaml")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert _job_count(out, "simulate") == 23
    assert _job_count(out, "summarise_case") == 5
    assert _job_count(out, "convergence") == 1
    assert _job_count(out, "plot_run") == 0


@pytest.mark.slow
@pytest.mark.skipif(not _kernel_ready(), reason="otmfrac._core has no Simulation yet")
def test_convergence_tiny_end_to_end(tmp_path):
    # The whole chain on experiments/studies/convergence_tiny.yaml (about half a minute on 2
    # cores): 9 runs, a summary per case, summary.csv with a row per case, quantity and level,
    # and the two figures per case; then the reruns after editing one case.
    work, results, out = _run_study(tmp_path, "experiments/studies/convergence_tiny.yaml", timeout=300)
    summary = pd.read_csv(out / "summary.csv")
    # rows: bar 3 levels x 3 quantities, cfl 2 x 3, Griffith 2 x 1, drop weight 2 x 5
    assert len(summary) == 9 + 6 + 2 + 10
    assert set(summary["case"]) == {"bar", "bar_cfl", "griffith", "drop_weight"}
    bar = summary[summary["case"] == "bar"]
    assert set(bar["reference_kind"]) == {"analytic"}
    # The bar's analytic c = sqrt(E / rho) and the coarse runs within 10 % of it (at h = 10 mm
    # the measured speed is ~5 % low, see docs/workflow.md): the chain measured the right thing.
    speed = bar[bar["quantity"] == "bar_wave_speed"]
    assert np.allclose(speed["reference"], np.sqrt(200e9 / 7850.0), rtol=1e-12)
    assert (speed["relative_error"].abs() < 0.10).all()
    assert (summary["wall_time"] > 0).all()
    # two drop-weight levels: too few for Richardson, so the finest is the reference, and says so
    assert set(summary[summary["case"] == "drop_weight"]["reference_kind"]) == {"finest"}
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 9
    for case in ("bar", "bar_cfl", "griffith", "drop_weight"):
        assert (out / "figures" / "convergence" / case / "error_vs_wall_time.png").stat().st_size > 0
        with xr.open_dataset(out / "cases" / case / "sweep.nc", engine="netcdf4") as sweep:
            assert "time" in sweep.dims
    assert (out / "figures" / "convergence" / "bar" / "error_vs_h.png").exists()
    assert (out / "figures" / "convergence" / "bar_cfl" / "error_vs_cfl.png").exists()

    # Editing one case's `set` (a param of its runs) reruns exactly that case's runs, its case
    # summary and the convergence analysis; nothing of the other cases.
    study = work / "experiments" / "studies" / "convergence_tiny.yaml"
    data = yaml.safe_load(study.read_text())
    data["cases"]["griffith"]["set"]["end_time"] = 2.0e-4
    # sort_keys=False: the order of `set` is the order of the --set overrides, part of the params
    study.write_text(yaml.safe_dump(data, sort_keys=False))
    proc = _snakemake(work, "-n", "--quiet", "rules", "--configfile", "experiments/studies/convergence_tiny.yaml",
                      "--config", f"results_dir={results}")
    dry = proc.stdout + proc.stderr
    assert proc.returncode == 0, dry
    assert _job_count(dry, "simulate") == 2  # the two Griffith levels
    assert _job_count(dry, "summarise_case") == 1
    assert _job_count(dry, "convergence") == 1
