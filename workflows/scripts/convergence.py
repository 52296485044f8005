"""Rule convergence: runs.csv (quantities per run), summary.csv (errors, orders), figures per case.

The input files are in case order, each case's runs in its run-table order (see convergence.smk).
"""
import sys
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821

import pandas as pd  # noqa: E402

import studylib  # noqa: E402
from _rule_io import echo, logged, opened, run_table  # noqa: E402

with logged(snakemake.log[0]):  # noqa: F821
    from otmfrac.analysis import convergence

    cases = snakemake.params.cases  # noqa: F821
    paths = list(snakemake.input)  # noqa: F821
    figures = Path(snakemake.output.figures)  # noqa: F821
    all_runs, all_summaries, start = [], [], 0
    for name, entry in cases.items():
        case, table = entry["case"], run_table(entry["table"])
        conv = case["convergence"]
        key, column, spacing = studylib.convergence_parameter(case)
        case_paths = paths[start:start + len(table)]
        start += len(table)
        with opened(case_paths) as datasets:
            values = convergence.case_values(datasets, conv["quantities"])
        values = pd.concat([table.reset_index(drop=True), values], axis=1)
        values.insert(0, "run", entry["runs"])
        values.insert(0, "case", name)
        all_runs.append(values)
        case_rows = []
        for fixed, rows in studylib.overlay_groups(table, column):
            part = convergence.case_summary(values.iloc[rows], column, conv["quantities"], conv["reference"],
                                            order=spacing)
            part.insert(0, "group", studylib.group_dir_name(fixed) if fixed else "")
            part.insert(0, "case", name)
            case_rows.append(part)
        summary = pd.concat(case_rows, ignore_index=True)
        summary["scene_key"] = key
        all_summaries.append(summary)
        written = convergence.plot_case(summary, figures / name, title=name, spacing=spacing)
        echo(f"{name}: {len(table)} runs,", ", ".join(f"{q}: order {o:.2f}" for q, o in
                                                      summary.groupby("quantity", sort=False)["order_h"].first().items()),
             *written)
    if start != len(paths):
        raise RuntimeError(f"convergence: {len(paths)} input files but the cases hold {start} runs")
    pd.concat(all_runs, ignore_index=True).to_csv(snakemake.output.runs, index=False)  # noqa: F821
    pd.concat(all_summaries, ignore_index=True).to_csv(snakemake.output.summary, index=False)  # noqa: F821
