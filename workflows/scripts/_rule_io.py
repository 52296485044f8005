"""Small helpers for the rule scripts: logging to the rule's log, opening the run results."""
from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Sequence

import pandas as pd


@contextlib.contextmanager
def logged(log_path: str) -> Iterator[None]:
    """Send stdout and stderr (and so tracebacks of uncaught errors) to the rule's log file."""
    with open(log_path, "w") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        try:
            yield
        except BaseException:
            import traceback

            traceback.print_exc(file=log)
            raise


@contextlib.contextmanager
def opened(paths: Sequence[str]) -> Iterator[list]:
    """Open the result files lazily (snapshots stay on disk) and close them afterwards."""
    import xarray as xr

    datasets = []
    try:
        for path in paths:
            datasets.append(xr.open_dataset(path, engine="netcdf4"))
        yield datasets
    finally:
        for ds in datasets:
            ds.close()


def run_table(records: Sequence[dict]) -> pd.DataFrame:
    """The run table passed to the rule as params (records in run order)."""
    return pd.DataFrame(list(records))


def echo(*args) -> None:
    print(*args, file=sys.stdout, flush=True)
