# Studies with several cases: a summary per case, and the convergence analysis over the cases
# that declare a `convergence` block (otmfrac.analysis.convergence).

_CONVERGENCE_CASES = [name for name, case in CASES.items() if case.get("convergence")]


def _case_patterns(case):
    return [info["pattern"] for info in RUN_INFO.values() if info["case"] == case]


def _case_table(case):
    return [info["params"] for info in RUN_INFO.values() if info["case"] == case]


def _postprocessing_mem_mb(wildcards, input, attempt):
    # Every run's time series is held at once (a few MB each); snapshots stay on disk.
    return int((1000 + 100 * len(input)) * attempt)


rule summarise_case:
    """summary.csv (a row per run, summary_row) and sweep.nc of one case."""
    input:
        lambda wildcards: result_files(wildcards.case),
    output:
        summary=report(
            f"{OUT}/cases/{{case}}/summary.csv",
            caption="report/summary.rst",
            category="Cases",
            subcategory="{case}",
        ),
        sweep=f"{OUT}/cases/{{case}}/sweep.nc",
    params:
        # Only this case's definition and runs: editing another case does not rerun this rule.
        study=lambda wildcards: CASES[wildcards.case],
        table=lambda wildcards: _case_table(wildcards.case),
        runs=lambda wildcards: _case_patterns(wildcards.case),
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=15,
    log:
        f"{OUT}/logs/summarise_case/{{case}}.log",
    benchmark:
        f"{OUT}/benchmarks/summarise_case/{{case}}.tsv"
    script:
        "scripts/summarise.py"


rule convergence:
    """Error against h (observed order, Richardson) and against wall time, per case and quantity."""
    input:
        [f for case in _CONVERGENCE_CASES for f in result_files(case)],
    output:
        summary=report(
            f"{OUT}/summary.csv",
            caption="report/convergence_summary.rst",
            category="Convergence",
        ),
        runs=report(
            f"{OUT}/runs.csv",
            caption="report/convergence_runs.rst",
            category="Convergence",
        ),
        figures=report(
            directory(f"{OUT}/figures/convergence"),
            patterns=["{case}/{figure}.png"],
            caption="report/convergence.rst",
            category="Convergence",
            subcategory="{case}",
        ),
    params:
        cases={name: {"case": CASES[name], "table": _case_table(name), "runs": _case_patterns(name)}
               for name in _CONVERGENCE_CASES},
    threads: 1
    resources:
        mem_mb=_postprocessing_mem_mb,
        runtime=15,
    log:
        f"{OUT}/logs/convergence.log",
    benchmark:
        f"{OUT}/benchmarks/convergence.tsv"
    script:
        "scripts/convergence.py"
