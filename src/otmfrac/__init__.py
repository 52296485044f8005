"""otmfrac: Optimal Transportation Meshfree simulation of dynamic fracture in concrete.

Importing the package does not load the compiled kernel; `run` does, when called.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from .errors import InstabilityError, ResultFileError, SceneError
from .scene import Scene, estimate_sizes, load_scene

__version__ = "0.1.0"

__all__ = ["__version__", "load_scene", "run", "estimate_sizes", "Scene",
           "InstabilityError", "ResultFileError", "SceneError"]


def run(scene: Scene | str | Path, **kw: Any):
    """Run a scene (a Scene, or the path of a scene file) and return its result as an xarray.Dataset.

    Keyword arguments go to otmfrac.runner.run (e.g. progress, threads).
    """
    from .runner import run as _run   # deferred: needs the compiled kernel
    if isinstance(scene, (str, Path)):
        scene = load_scene(scene)
    return _run(scene, **kw)
