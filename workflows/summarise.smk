# Post-processing: the summary table, the stacked time series, the figures and the Banthia table.

_RUN_TABLE = PARAMS.dataframe.to_dict("records")
_LABEL = ", ".join(f"{c}={{{c}}}" for c in COLUMNS)  # report label, e.g. "h={h}, impact_speed={impact_speed}"


def _postprocessing_mem_mb(wildcards, attempt):
    # The scripts hold every run's time series at once (a few MB each); snapshots are read
    # lazily. Counting runs rather than input.size_mb keeps this known before the runs exist.
    return int((1000 + 100 * len(RUNS)) * attempt)


rule summarise:
    """summary.csv (a row per run) and sweep.nc (all time series on the swept dimensions)."""
    input:
        result_files(),
    output:
        summary=report(
            f"{OUT}/summary.csv",
            caption="report/summary.rst",
            category="Summary",
        ),
        sweep=f"{OUT}/sweep.nc",
    params:
        study=STUDY,
        table=_RUN_TABLE,
        runs=RUNS,
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=15,
    log:
        f"{OUT}/logs/summarise.log",
    benchmark:
        f"{OUT}/benchmarks/summarise.tsv"
    script:
        "scripts/summarise.py"


rule plot_run:
    """All single-run figures of one run (otmfrac.analysis.figures.plot_run)."""
    input:
        f"{OUT}/runs/{RUN}/result.nc",
    output:
        report(
            directory(f"{OUT}/figures/runs/{RUN}"),
            patterns=["{figure}.png"],
            caption="report/run.rst",
            category="Runs",
            subcategory=_LABEL,
        ),
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=10,
    log:
        f"{OUT}/logs/plot_run/{RUN}.log",
    benchmark:
        f"{OUT}/benchmarks/plot_run/{RUN}.tsv"
    script:
        "scripts/plot_run.py"


rule plot_overlays:
    """Overlays of runs that differ only in one swept parameter, one directory per group."""
    input:
        result_files(),
    output:
        report(
            directory(f"{OUT}/figures/by_{{column}}"),
            patterns=["{group}/{figure}.png"],
            caption="report/overlays.rst",
            category="Sweeps",
            subcategory="by {column}",
        ),
    params:
        study=STUDY,
        table=_RUN_TABLE,
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=15,
    log:
        f"{OUT}/logs/plot_overlays/{{column}}.log",
    benchmark:
        f"{OUT}/benchmarks/plot_overlays/{{column}}.tsv"
    script:
        "scripts/plot_overlays.py"


rule banthia:
    """Fracture energy by Banthia's scheme and by the UCLM reaction-force variant vs the input G_c."""
    input:
        result_files(),
    output:
        table=report(
            f"{OUT}/banthia.csv",
            caption="report/banthia_table.rst",
            category="Banthia",
        ),
        figure=report(
            f"{OUT}/figures/banthia_question.png",
            caption="report/banthia.rst",
            category="Banthia",
        ),
    params:
        study=STUDY,
        table=_RUN_TABLE,
        runs=RUNS,
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=15,
    log:
        f"{OUT}/logs/banthia.log",
    benchmark:
        f"{OUT}/benchmarks/banthia.tsv"
    script:
        "scripts/banthia.py"
