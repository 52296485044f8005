"""Restart files: the kernel state and the recorder's progress at a sample time, in one .npz.

A restart file sits next to the result it will become (`<output>.restart.npz`), is written
atomically (temporary file in the same folder, then os.replace) and is not a Snakemake output.
It holds, under prefixed keys of one numpy archive (no pickles, so reading it runs no code):

- `state/<key>`: every array `Simulation.save_state()` returned (flat float64);
- `rows/<name>`: the recorder's time series so far, one entry per sample taken;
- `snap/<field>`: the snapshot fields taken so far, stacked; `snap_times`;
- `x0`: the reference point positions (displacements and the crack band are measured from them);
- `meta`: a JSON string: scene (resolved, JSON), version, commit, next_sample, next_snapshot,
  last_time, checkpoint_every, wall_time, threads, restarts.

Why the restart continues bit-for-bit: the kernel rebuilds its support lists, shape functions and
masses inside save_state, so the uninterrupted run (which also checkpoints at the same times) and
the restarted one leave the checkpoint from the same state. See docs/reliability.md.
"""
from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ResultFileError
from .io import atomic_write

#: Appended to the result path to name its restart file.
RESTART_SUFFIX = ".restart.npz"
#: Format of the archive; bumped when the layout changes so old files are refused by name.
FORMAT_VERSION = 9  # 4: the lambda predictor's history (lambda_previous, lambda_previous_dt); 5: contact_mass_ratio in scalars; 6: contact_mass too; 7: contact_mass only (the ratio derived from it); 8: the shape-function solve count (16th scalar); 9: debris_velocity (points a crack cut off from every node)


class RestartError(ResultFileError):
    """A restart file that is missing, unreadable, or does not belong to this scene or version."""


@dataclass
class Checkpoint:
    """What a run needs to continue from a sample time."""

    state: dict[str, np.ndarray]
    rows: dict[str, list]
    snap_times: list[float]
    snap: dict[str, list]
    x0: np.ndarray
    scene_json: str
    version: str
    commit: str
    next_sample: int
    next_snapshot: int
    last_time: float
    checkpoint_every: float | None
    wall_time: float = 0.0
    threads: int = 0
    restarts: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def restart_path(output: str | os.PathLike) -> Path:
    """The restart file of the result `output`: `<output>.restart.npz`."""
    return Path(str(output) + RESTART_SUFFIX)


def checkpoint_samples(sample_times: np.ndarray, every: float | None) -> set[int]:
    """Indices of the samples after which a checkpoint is taken.

    For each k = 1, 2, ..., the first sample time >= k * every; the last sample is left out (the
    run is complete there, nothing is left to continue). Checkpoints only at sample times keep the
    recorded time series identical to a run that was never stopped.
    """
    if every is None:
        return set()
    if not (isinstance(every, (int, float)) and math.isfinite(every) and every > 0):
        raise ValueError(f"checkpoint_every: got {every!r}; expected a positive number of seconds")
    times = np.asarray(sample_times, dtype=float)
    # multiples of `every` reached by each sample time; the relative slack makes t = 3 * 1e-6
    # count as reaching 3e-6 although the product rounds below it
    reached = np.floor(times / every * (1 + 1e-9))
    chosen = {i for i in range(1, len(times) - 1) if reached[i] > reached[i - 1]}
    return chosen


def _stack(values: list) -> np.ndarray:
    if not values:
        return np.zeros(0)
    return np.stack([np.asarray(v) for v in values])


def write_checkpoint(path: str | os.PathLike, ckpt: Checkpoint) -> Path:
    """Write ckpt to path atomically; on any failure path keeps its previous content (or stays absent)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    for key, value in ckpt.state.items():
        arrays[f"state/{key}"] = np.asarray(value)
    for key, values in ckpt.rows.items():
        arrays[f"rows/{key}"] = _stack(values)
    for key, values in ckpt.snap.items():
        arrays[f"snap/{key}"] = _stack(values)
    arrays["snap_times"] = np.asarray(ckpt.snap_times, dtype=float)
    arrays["x0"] = np.asarray(ckpt.x0, dtype=float)
    meta = dict(format=FORMAT_VERSION, scene=ckpt.scene_json, version=ckpt.version, commit=ckpt.commit,
                next_sample=int(ckpt.next_sample), next_snapshot=int(ckpt.next_snapshot),
                last_time=float(ckpt.last_time).hex(), checkpoint_every=ckpt.checkpoint_every,
                wall_time=float(ckpt.wall_time), threads=int(ckpt.threads), restarts=int(ckpt.restarts),
                rows=list(ckpt.rows), snap=list(ckpt.snap), extra=ckpt.extra)
    arrays["meta"] = np.array(json.dumps(meta))

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:  # a file object: np.savez would append .npz to a name
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())

    return atomic_write(path, write)


def read_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a restart file; RestartError naming the file when it is missing or not one."""
    path = Path(path)
    if not path.is_file():
        raise RestartError(f"restart file {str(path)!r} does not exist; expected one written by "
                           f"`otmfrac run --checkpoint-every T` for this output", path=str(path))
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {k: archive[k] for k in archive.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RestartError(f"restart file {str(path)!r} cannot be read (truncated or not a restart file): "
                           f"{exc}", path=str(path)) from None
    try:
        meta = json.loads(str(arrays.pop("meta")))
        if meta.get("format") != FORMAT_VERSION:
            raise RestartError(f"restart file {str(path)!r} has format {meta.get('format')!r}; this otmfrac "
                               f"reads format {FORMAT_VERSION}", path=str(path))
        state = {k[len("state/"):]: v for k, v in arrays.items() if k.startswith("state/")}
        rows = {k: list(arrays[f"rows/{k}"]) for k in meta["rows"]}
        snap = {k: list(arrays[f"snap/{k}"]) for k in meta["snap"]}
        return Checkpoint(state=state, rows=rows, snap_times=[float(t) for t in arrays["snap_times"]],
                          snap=snap, x0=arrays["x0"], scene_json=meta["scene"], version=meta["version"],
                          commit=meta["commit"], next_sample=int(meta["next_sample"]),
                          next_snapshot=int(meta["next_snapshot"]), last_time=float.fromhex(meta["last_time"]),
                          checkpoint_every=meta["checkpoint_every"], wall_time=float(meta["wall_time"]),
                          threads=int(meta["threads"]), restarts=int(meta["restarts"]),
                          extra=dict(meta.get("extra", {})))
    except RestartError:
        raise
    except (KeyError, TypeError, ValueError) as exc:
        raise RestartError(f"restart file {str(path)!r} is incomplete or not an otmfrac restart file "
                           f"(missing or malformed {exc})", path=str(path)) from None


def check_compatible(ckpt: Checkpoint, path: str | os.PathLike, scene_json: str, version: str,
                     commit: str) -> None:
    """Refuse (RestartError naming the file) a checkpoint of another scene or another otmfrac."""
    path = str(path)
    if ckpt.version != version or ckpt.commit != commit:
        raise RestartError(f"restart file {path!r} was written by otmfrac {ckpt.version} (git {ckpt.commit}); "
                           f"this is otmfrac {version} (git {commit}): a restart continues bit-for-bit only "
                           f"with the same version; delete the file to start again", path=path)
    if json.loads(ckpt.scene_json) != json.loads(scene_json):
        theirs, ours = json.loads(ckpt.scene_json), json.loads(scene_json)
        diff = sorted(_differing_keys(theirs, ours))
        raise RestartError(f"restart file {path!r} belongs to a different scene (keys that differ: "
                           f"{', '.join(diff[:8]) or '?'}); expected the resolved scene it was written "
                           f"for; delete the file to start again", path=path)


def _differing_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in a or k not in b:
                out.append(key)
            else:
                out.extend(_differing_keys(a[k], b[k], key))
        return out
    return [] if a == b else [prefix or "(top level)"]
