"""Rule plot_run: all single-run figures of one result file."""
import sys
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821

from _rule_io import echo, logged, opened  # noqa: E402

with logged(snakemake.log[0]):  # noqa: F821
    from otmfrac.analysis.figures import plot_run

    out_dir = Path(snakemake.output[0])  # noqa: F821
    out_dir.mkdir(parents=True, exist_ok=True)
    with opened([snakemake.input[0]]) as (ds,):  # noqa: F821
        written = plot_run(ds, out_dir)
    echo("wrote", *written)
    if not any(out_dir.glob("*.png")):
        raise RuntimeError(f"plot_run wrote no PNG into {out_dir}")
