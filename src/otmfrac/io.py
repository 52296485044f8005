"""Result files: netCDF4, CF-style, written atomically and read back with clear errors.

The global attributes and the per-variable units/long names follow ../shared/SPEC.md; the
names, units and long names come from variables.py, the single registry.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import socket
import subprocess
import tempfile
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


def source_attribute() -> str:
    from . import __version__
    return f"otmfrac {__version__} (git {git_commit()})"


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
        "history": extra.get("history", f"{now}: otmfrac run of scene {name}"),
        "scene": json.dumps(resolved, sort_keys=False),
        "host": extra.get("host", socket.gethostname()),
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
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    try:
        encoding = {}
        for name, var in ds.variables.items():
            if var.dtype.kind in "fc":
                encoding[name] = {"zlib": True, "complevel": 1}
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)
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
