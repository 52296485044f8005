"""Shared fixtures: a valid drop-weight scene as a dict and in a file, and a kernel check."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "experiments" / "scenes"

# The SPEC example scene, coarsened: a notched HSC beam, hammer and two supports, one gauge.
DROP_WEIGHT = {
    "name": "drop-weight-test",
    "end_time": 1.0e-3,
    "gravity": True,
    "materials": {"hsc": {"density": 2368, "youngs_modulus": 31.0e9, "poisson_ratio": 0.2,
                          "fracture": {"model": "eigenerosion", "energy": 141, "epsilon": None}}},
    "bodies": {"beam": {
        "material": "hsc",
        "geometry": {"type": "notched_beam", "length": 0.42, "depth": 0.10, "width": 0.10,
                     "notch_depth": 0.05, "notch_width": 0.002},
        "mesh": {"h": 0.012, "h_far": 0.024, "refine_halfwidth": 0.03}}},
    "rigid": {
        "hammer": {"shape": {"type": "cylinder", "center": [0, 0, 0.125], "axis": [0, 1, 0],
                             "radius": 0.025, "length": 0.12},
                   "mass": 120.6, "velocity": [0, 0, -2.64]},
        "support_left": {"shape": {"type": "cylinder", "center": [-0.15, 0, -0.01], "axis": [0, 1, 0],
                                   "radius": 0.01, "length": 0.12}},
        "support_right": {"shape": {"type": "cylinder", "center": [0.15, 0, -0.01], "axis": [0, 1, 0],
                                    "radius": 0.01, "length": 0.12}},
    },
    "gauges": [{"name": "g1", "position": [0.010, -0.05, 0.060], "direction": [1, 0, 0]}],
    "output": {"interval": 2.0e-6, "snapshots": 20, "fields": ["displacement", "velocity", "failed"]},
}


@pytest.fixture
def drop_weight_dict() -> dict:
    return copy.deepcopy(DROP_WEIGHT)


@pytest.fixture
def write_scene(tmp_path):
    """write_scene(data, name="scene.yaml") -> path of a YAML file holding data."""
    def _write(data, name: str = "scene.yaml") -> Path:
        path = tmp_path / name
        path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
        return path
    return _write


@pytest.fixture
def drop_weight_file(write_scene, drop_weight_dict) -> Path:
    return write_scene(drop_weight_dict)


def kernel_ready() -> bool:
    try:
        import otmfrac._core as core
    except ImportError:
        return False
    return hasattr(core, "Simulation")


def default_beam_run(t_end: float, monkeypatch=None, **simulation_settings):
    """The scene's default (10 mm) drop-weight beam run on one thread to t_end: its Simulation.
    simulation_settings (a kernel reference switch, e.g. principal_strains_where_read=False) go to the
    Simulation the runner builds, through monkeypatch, so that a test can compare the run with it."""
    import otmfrac
    import otmfrac._core as core
    from otmfrac import runner
    if simulation_settings:
        class Switched(core.Simulation):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, **simulation_settings, **kwargs)

        monkeypatch.setattr(core, "Simulation", Switched)
    core.set_num_threads(1)
    sim = runner.build_model(otmfrac.load_scene(SCENES / "drop_weight_hsc.yaml", [f"end_time={t_end}"])).sim
    sim.initialise()
    sim.advance(t_end)
    return sim


def stop_after_checkpoints(monkeypatch, n: int) -> list:
    """Makes the n-th restart-file write stop the run as Ctrl-C at the next callback would (after
    writing it). Returns the list that collects each written checkpoint's next_sample; undo with
    monkeypatch.undo() or by setting checkpoint.write_checkpoint back."""
    from otmfrac import checkpoint as ck
    original = ck.write_checkpoint
    written: list = []

    def stop(path, state):
        original(path, state)
        written.append(state.next_sample)
        if len(written) == n:
            raise KeyboardInterrupt
    monkeypatch.setattr(ck, "write_checkpoint", stop)
    return written


requires_kernel = pytest.mark.skipif(not kernel_ready(), reason="otmfrac._core.Simulation not built yet")
