"""Rule banthia: the Banthia table (banthia.csv) and the question figure."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821

import studylib  # noqa: E402
from _rule_io import echo, logged, opened, run_table  # noqa: E402

with logged(snakemake.log[0]):  # noqa: F821
    from otmfrac.analysis.banthia import banthia_table
    from otmfrac.analysis.figures import plot_banthia_question

    study = snakemake.params.study  # noqa: F821
    table = run_table(snakemake.params.table)  # noqa: F821
    labels = [studylib.run_label(study, table.iloc[i]) for i in range(len(table))]
    with opened(list(snakemake.input)) as datasets:  # noqa: F821
        raw = banthia_table(datasets, labels)
    # The written table leads with the run's parameters, so it joins with summary.csv on them.
    banthia = raw.reset_index(drop=True)
    for position, column in enumerate(table.columns):
        if column not in banthia.columns:
            banthia.insert(position, column, table[column].to_numpy())
    plot_banthia_question(banthia, snakemake.output.figure)  # noqa: F821
    if "run" not in banthia.columns:
        banthia.insert(len(table.columns), "run", list(snakemake.params.runs))  # noqa: F821
    banthia.to_csv(snakemake.output.table, index=False)  # noqa: F821
    echo(f"banthia: {len(banthia)} rows; figure {snakemake.output.figure}")  # noqa: F821
