"""Rule plot_overlays: for one swept parameter, overlay the runs that differ only in it.

One subdirectory per combination of the other swept parameters (e.g. figures/by_impact_speed/h~0.012/).
"""
import sys
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821

import studylib  # noqa: E402
from _rule_io import echo, logged, opened, run_table  # noqa: E402

with logged(snakemake.log[0]):  # noqa: F821
    from otmfrac.analysis.figures import plot_sweep

    study = snakemake.params.study  # noqa: F821
    column = snakemake.wildcards.column  # noqa: F821
    table = run_table(snakemake.params.table)  # noqa: F821
    out_root = Path(snakemake.output[0])  # noqa: F821
    with opened(list(snakemake.input)) as datasets:  # noqa: F821
        for fixed, rows in studylib.overlay_groups(table, column):
            out_dir = out_root / studylib.group_dir_name(fixed)
            out_dir.mkdir(parents=True, exist_ok=True)
            labels = [studylib.run_label(study, table.iloc[i], [column]) for i in rows]
            written = plot_sweep([datasets[i] for i in rows], labels, out_dir)
            echo(f"{out_dir}:", *written)
    if not any(out_root.glob("*/*.png")):
        raise RuntimeError(f"plot_sweep wrote no PNG under {out_root}")
