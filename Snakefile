# otmfrac parameter studies (see docs/workflow.md).
#
#   snakemake -j2                                               # experiments/studies/default.yaml
#   snakemake -j2 --configfile experiments/studies/tiny.yaml    # another study
#   snakemake -j2 --configfile experiments/studies/convergence.yaml  # several cases + convergence analysis
#   snakemake -j2 --config results_dir=/scratch/me              # redirect the outputs
#   snakemake --report results/default/report.html              # after a run
import re
import sys
from pathlib import Path

from snakemake.utils import min_version

min_version("8.0")

sys.path.insert(0, str(Path(workflow.basedir) / "workflows" / "scripts"))
import studylib  # noqa: E402


# A plain `configfile:` directive would be merged key by key with a study given by
# --configfile, so the other study's `sweep` would inherit the default's swept keys.
# Load the default study only when no study was given on the command line.
if "name" not in config:

    configfile: "experiments/studies/default.yaml"


# snakemake's `validate` against workflows/schemas/study.schema.yaml (fills the defaults),
# reported as one line naming the key, then the checks the schema cannot express.
studylib.validate_study(config, source="study " + str(config.get("name", "?")))

STUDY = dict(config)
OUT = f"{STUDY['results_dir']}/{STUDY['name']}"
# Every run of every case: run path (relative to runs/) -> case and parameters. A one-scene study
# is one case named "" whose runs keep their paths runs/<parameters>/.
CASES = studylib.study_cases(STUDY)
RUN_INFO = studylib.case_runs(STUDY)
MULTI_CASE = "cases" in STUDY


def result_files(case=None):
    return [f"{OUT}/runs/{run}/result.nc" for run, info in RUN_INFO.items() if case in (None, info["case"])]


# A run path is one of the study's runs, nothing else (so no other output can be taken for one).
workflow.global_wildcard_constraints(run="|".join(re.escape(r) for r in RUN_INFO))

if not MULTI_CASE:
    PARAMS = studylib.param_space(STUDY)
    COLUMNS = list(PARAMS.dataframe.columns)
    RUN = PARAMS.wildcard_pattern  # e.g. "h~{h}/impact_speed~{impact_speed}"
    RUNS = list(PARAMS.instance_patterns)  # e.g. "h~0.012/impact_speed~0.881"
    # One path level per parameter: a value may not swallow a "/" or the next parameter's name.
    workflow.global_wildcard_constraints(**{c: r"[^/~]+" for c in COLUMNS}, column="|".join(COLUMNS))
else:
    workflow.global_wildcard_constraints(case="|".join(re.escape(c) for c in CASES))


def figure_targets():
    targets = [f"{OUT}/figures/runs/{run}" for run in RUNS]
    targets += [f"{OUT}/figures/by_{c}" for c in COLUMNS]
    if STUDY["banthia"]:
        targets += [f"{OUT}/banthia.csv", f"{OUT}/figures/banthia_question.png"]
    return targets


def all_targets():
    if MULTI_CASE:
        targets = [f"{OUT}/cases/{case}/summary.csv" for case in CASES]
        if any(case.get("convergence") for case in CASES.values()):
            targets += [f"{OUT}/summary.csv", f"{OUT}/runs.csv", f"{OUT}/figures/convergence"]
        return targets
    return [f"{OUT}/summary.csv", f"{OUT}/sweep.nc", *figure_targets()]


report: "workflows/report/workflow.rst"


localrules:
    all,
    vtk,


rule all:
    default_target: True
    input:
        all_targets(),


rule vtk:
    """ParaView files of every run (not part of `all`)."""
    input:
        [f"{OUT}/vtk/{run}" for run in RUN_INFO],


include: "workflows/simulate.smk"


if MULTI_CASE:

    include: "workflows/convergence.smk"

else:

    include: "workflows/summarise.smk"
