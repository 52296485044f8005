# otmfrac parameter studies (see docs/workflow.md).
#
#   snakemake -j2                                               # experiments/studies/default.yaml
#   snakemake -j2 --configfile experiments/studies/tiny.yaml    # another study
#   snakemake -j2 --config results_dir=/scratch/me              # redirect the outputs
#   snakemake --report results/default/report.html              # after a run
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
PARAMS = studylib.param_space(STUDY)
COLUMNS = list(PARAMS.dataframe.columns)
RUN = PARAMS.wildcard_pattern  # e.g. "h~{h}/impact_speed~{impact_speed}"
RUNS = list(PARAMS.instance_patterns)  # e.g. "h~0.012/impact_speed~0.881"
OUT = f"{STUDY['results_dir']}/{STUDY['name']}"
SCENE = STUDY["scene"]

# One path level per parameter: a value may not swallow a "/" or the next parameter's name.
workflow.global_wildcard_constraints(**{c: r"[^/~]+" for c in COLUMNS}, column="|".join(COLUMNS))


def result_files():
    return [f"{OUT}/runs/{run}/result.nc" for run in RUNS]


def figure_targets():
    targets = [f"{OUT}/figures/runs/{run}" for run in RUNS]
    targets += [f"{OUT}/figures/by_{c}" for c in COLUMNS]
    if STUDY["banthia"]:
        targets += [f"{OUT}/banthia.csv", f"{OUT}/figures/banthia_question.png"]
    return targets


report: "workflows/report/workflow.rst"


localrules:
    all,
    vtk,


rule all:
    default_target: True
    input:
        f"{OUT}/summary.csv",
        f"{OUT}/sweep.nc",
        figure_targets(),


rule vtk:
    """ParaView files of every run (not part of `all`)."""
    input:
        [f"{OUT}/vtk/{run}" for run in RUNS],


include: "workflows/simulate.smk"
include: "workflows/summarise.smk"
