"""Result files: netCDF4, CF-style, written atomically and read back with clear errors.

The global attributes and the per-variable units/long names follow ../shared/SPEC.md; the
names, units and long names come from variables.py, the single registry.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shlex
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from . import variables
from .errors import ResultFileError

# label coordinates: not physical quantities, so they are not in the variable registry
_LABEL_COORDINATES = {
    "rigid": "rigid body name",
    "gauge": "strain gauge name",
    "body_pair": "pair of deformable bodies, first/second (body_contact_force is on the second by the first)",
    "xyz": "vector component",
    "xyz2": "second tensor index",
    "point": "material point index",
}


def git_commit() -> str:
    """The commit of the source tree otmfrac runs from, else $OTMFRAC_GIT_COMMIT, else 'unknown'."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                             timeout=5, check=False)
        commit = out.stdout.strip()
        if out.returncode == 0 and len(commit) == 40:
            return commit
    except (OSError, subprocess.SubprocessError):
        pass
    return os.environ.get("OTMFRAC_GIT_COMMIT", "").strip() or "unknown"


#: The command line recorded in `history`; the CLI sets it (set_command_line), else sys.argv is used.
_COMMAND_LINE: str | None = None


def set_command_line(argv) -> None:
    """Record the command that produced the results written from now on (the CLI calls this)."""
    global _COMMAND_LINE
    _COMMAND_LINE = None if argv is None else shlex.join(str(a) for a in argv)


def command_line() -> str:
    """The command that is running: what set_command_line recorded, else the interpreter's argv."""
    if _COMMAND_LINE is not None:
        return _COMMAND_LINE
    return shlex.join([os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] else "python"] + sys.argv[1:])


def source_attribute() -> str:
    from . import __version__
    return f"otmfrac {__version__} (git {git_commit()})"


def mirror_to_full(ds: xr.Dataset, axis: int) -> xr.Dataset:
    """The full (mirrored) model's results from a half model's: each data variable by its registered
    rule (variables.MIRROR_RULES): extensive scalars doubled, extensive vectors doubled in the plane
    and zero along its normal `axis` (the two halves' components cancel), the rest unchanged.
    This is the one place a half model's numbers are scaled; a variable without a rule is an error."""
    out = ds.copy()
    for name in ds.data_vars:
        rule = variables.lookup(str(name)).mirror
        if rule == variables.SUM:
            out[name] = ds[name] * 2
        elif rule == variables.SUM_VECTOR:
            factor = xr.DataArray(np.where(np.arange(3) == axis, 0.0, 2.0), dims=("xyz",))
            out[name] = ds[name] * factor
        elif rule != variables.SAME:
            raise KeyError(f"result variable {name!r} has no mirror rule in otmfrac/variables.py "
                           f"(got {rule!r}; expected one of {variables.MIRROR_RULES})")
        out[name].attrs = dict(ds[name].attrs)
    return out


def attach_metadata(ds: xr.Dataset, scene: Any, extra: dict) -> xr.Dataset:
    """Set SPEC's global attributes and units/long_name on every variable; returns ds (changed in place).

    extra supplies the run's numbers: n_nodes, n_points, n_steps, time_step_min, time_step_max,
    wall_time (s), threads, and optionally title and history. A data variable missing from the
    registry is an error (KeyError): the registry is where a new output is documented.
    """
    for name in ds.data_vars:
        try:
            ds[name].attrs.update(variables.attrs(str(name)))
        except KeyError:
            raise KeyError(f"result variable {name!r} is not registered in otmfrac/variables.py; "
                           f"register it with units and a long name") from None
    for name in ds.coords:
        name = str(name)
        if name in _LABEL_COORDINATES:
            ds[name].attrs["long_name"] = _LABEL_COORDINATES[name]
        else:
            try:
                ds[name].attrs.update(variables.attrs(name))
            except KeyError:
                raise KeyError(f"result coordinate {name!r} is not registered in otmfrac/variables.py") from None

    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    resolved = scene.resolved() if hasattr(scene, "resolved") else dict(scene)
    name = resolved.get("name", "scene")
    attrs = {
        "Conventions": "CF-1.10",
        "title": extra.get("title", f"otmfrac run of scene {name}"),
        "source": source_attribute(),
        "history": extra.get("history", f"{now}: {command_line()}"),
        "scene": json.dumps(resolved, sort_keys=False),
        "host": extra.get("host", socket.gethostname()),
        # the numerics depend on these beyond otmfrac itself (numpy's reductions in the recorder)
        "python": extra.get("python", platform.python_version()),
        "numpy": extra.get("numpy", np.__version__),
    }
    for key in ("n_nodes", "n_points", "n_steps", "threads"):
        if key in extra:
            attrs[key] = int(extra[key])
    for key in ("time_step_min", "time_step_max", "wall_time"):
        if key in extra:
            attrs[key] = float(extra[key])
    for key, value in extra.items():
        if key not in attrs:
            attrs[key] = _netcdf_attribute(key, value)
    ds.attrs.update(attrs)
    return ds


def _netcdf_attribute(key: str, value: Any) -> Any:
    """netCDF attributes hold strings, numbers and 1-D numeric arrays; anything else goes in as JSON."""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (str, int, float, np.integer, np.floating)):
        return value
    if isinstance(value, (list, tuple, np.ndarray)) and np.asarray(value).dtype.kind in "if":
        return np.asarray(value)
    return json.dumps(value, default=str)


def write_result(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write ds as netCDF4 at path, atomically: a temporary file in the same folder, then os.replace.

    On any failure the temporary file is removed and the error re-raised; path is never left
    holding a partial file (an existing file at path is untouched).
    """
    encoding = {name: {"zlib": True, "complevel": 1} for name, var in ds.variables.items() if var.dtype.kind in "fc"}
    return atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding))


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call write(tmp) for a temporary file beside path, then move it onto path (os.replace).

    On any failure (Ctrl-C included) the temporary file is removed and the error re-raised: path
    never holds a partial file, and an existing file there is left untouched.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    # The name is chosen before the file exists and the file is made inside the try: a Ctrl-C between
    # making it and entering the try (mkstemp's file, then os.close) had left it behind now and then.
    # The process id keeps two processes writing beside each other apart.
    tmp = str(folder / f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def read_result(path: str | os.PathLike) -> xr.Dataset:
    """Read an otmfrac result file fully into memory (the file is closed on return).

    Raises ResultFileError naming the file when it is missing, not netCDF, truncated, or not
    written by otmfrac (global attribute `source` starting with "otmfrac").
    """
    path = Path(path)
    if not path.is_file():
        raise ResultFileError(f"result file {str(path)!r} does not exist", path=str(path))
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            ds = ds.load()
    except Exception as exc:  # netCDF4 raises OSError, RuntimeError or ValueError for broken files
        raise ResultFileError(f"result file {str(path)!r} cannot be read as netCDF "
                              f"(not netCDF, or truncated): {exc}", path=str(path)) from None
    source = str(ds.attrs.get("source", ""))
    if not source.startswith("otmfrac"):
        raise ResultFileError(f"result file {str(path)!r} is netCDF but not an otmfrac result: its global "
                              f"attribute 'source' is {source!r}, expected one starting with 'otmfrac'",
                              path=str(path))
    return ds


def scene_of(ds: xr.Dataset) -> dict:
    """The resolved scene stored in a result file's `scene` attribute."""
    return json.loads(ds.attrs["scene"])


#: Global attributes that legitimately differ between two runs of the same scene: when and how
#: long (wall-clock timers), and the command line.
VOLATILE_ATTRIBUTES = ("history", "wall_time")
VOLATILE_ATTRIBUTE_PREFIXES = ("timer_",)


def compare_results(a: xr.Dataset, b: xr.Dataset) -> list[dict]:
    """Compare every variable (data and coordinates) of two results; one row per variable name.

    Row keys: name, status ("identical", "different", "only in first", "only in second"), dtype,
    max_abs and max_rel (floats: the largest |a - b| and that over the largest |a|, NaN for
    non-numeric ones), mismatches (number of differing values). Integers, strings and shapes
    are compared exactly; floats exactly too (NaN equal to NaN at the same place), with the size
    of the difference reported.
    """
    rows = []
    names = list(dict.fromkeys([str(n) for n in a.variables] + [str(n) for n in b.variables]))
    for name in names:
        row = dict(name=name, status="identical", dtype="", max_abs=0.0, max_rel=0.0, mismatches=0)
        if name not in a.variables or name not in b.variables:
            row.update(status="only in first" if name in a.variables else "only in second",
                       max_abs=float("nan"), max_rel=float("nan"))
            rows.append(row)
            continue
        va, vb = a[name], b[name]
        x, y = np.asarray(va.values), np.asarray(vb.values)
        row["dtype"] = str(x.dtype)
        if va.dims != vb.dims or x.shape != y.shape:
            row.update(status="different", max_abs=float("nan"), max_rel=float("nan"), mismatches=max(x.size, y.size),
                       dtype=f"{x.dtype} {va.dims}{x.shape} vs {y.dtype} {vb.dims}{y.shape}")
        elif x.dtype.kind == "f" or y.dtype.kind == "f":
            xf, yf = x.astype(np.float64), y.astype(np.float64)
            same = (xf == yf) | (np.isnan(xf) & np.isnan(yf))
            n_bad = int(np.count_nonzero(~same))
            with np.errstate(invalid="ignore"):
                diff = np.where(same, 0.0, np.abs(xf - yf))
            max_abs = float(np.nanmax(np.where(np.isnan(diff), np.inf, diff))) if diff.size else 0.0
            scale = float(np.nanmax(np.abs(xf))) if xf.size and not np.all(np.isnan(xf)) else 0.0
            row.update(max_abs=max_abs, max_rel=(max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else float("inf"))),
                       mismatches=n_bad, status="identical" if n_bad == 0 else "different")
        else:
            same = x == y
            n_bad = int(np.count_nonzero(~np.asarray(same, dtype=bool)))
            row.update(mismatches=n_bad, status="identical" if n_bad == 0 else "different",
                       max_abs=float("nan"), max_rel=float("nan"))
            if n_bad and x.dtype.kind in "iub" and y.dtype.kind in "iub":
                row["max_abs"] = float(np.max(np.abs(x.astype(np.int64) - y.astype(np.int64))))
        rows.append(row)
    return rows


def comparable_attributes(ds: xr.Dataset) -> dict:
    """The global attributes minus the volatile ones (see VOLATILE_ATTRIBUTES)."""
    return {k: v for k, v in ds.attrs.items()
            if k not in VOLATILE_ATTRIBUTES and not k.startswith(VOLATILE_ATTRIBUTE_PREFIXES)}
