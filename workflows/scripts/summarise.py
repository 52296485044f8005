"""Rule summarise: summary.csv (parameters + summary_row per run) and sweep.nc."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821 (snakemake is injected by the script directive)

import studylib  # noqa: E402
from _rule_io import echo, logged, opened, run_table  # noqa: E402

with logged(snakemake.log[0]):  # noqa: F821
    from otmfrac.analysis.summary import summary_row

    study = snakemake.params.study  # noqa: F821
    table = run_table(snakemake.params.table)  # noqa: F821
    with opened(list(snakemake.input)) as datasets:  # noqa: F821
        summary = studylib.summary_table(datasets, table, summary_row, patterns=list(snakemake.params.runs))  # noqa: F821
        summary.to_csv(snakemake.output.summary, index=False)  # noqa: F821
        echo(f"summary: {len(summary)} rows, {len(summary.columns)} columns")
        sweep = studylib.stack_sweep(datasets, table, study)
        sweep.load()
    sweep.to_netcdf(snakemake.output.sweep, engine="netcdf4")  # noqa: F821
    echo(f"sweep: dims {dict(sweep.sizes)}")
