"""Checkpoint/restart and interruption: restart files, a stopped and restarted run against an
uninterrupted one, SIGTERM/SIGINT to a running `otmfrac run`."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import SCENES, requires_kernel, stop_after_checkpoints
from otmfrac import checkpoint as ck
from otmfrac import cli, io

BAR = str(SCENES / "bar_impact.yaml")
# The small bar: h = 10 mm (2 x 2 x 20 cells), 20 us, sampled every microsecond: ~34 steps, < 1 s.
BAR_ARGS = ["--set", "bodies.bar.mesh.h=0.01", "--set", "end_time=2e-5", "--set", "output.interval=1e-6",
            "--threads", "1", "--quiet"]


# --- where checkpoints fall ----------------------------------------------------------------
def test_checkpoint_samples_first_sample_at_or_past_each_multiple():
    t = np.arange(11) * 1e-6                     # samples 0 .. 10 us
    # 3 us: multiples 3, 6, 9 fall on samples; the last sample (10) is never a checkpoint
    assert ck.checkpoint_samples(t, 3e-6) == {3, 6, 9}
    # 2.5 us: 2.5 -> sample 3, 5 -> 5, 7.5 -> 8, 10 -> the last sample, left out
    assert ck.checkpoint_samples(t, 2.5e-6) == {3, 5, 8}
    # shorter than the interval: every sample but the first and the last, each once
    assert ck.checkpoint_samples(t, 0.4e-6) == set(range(1, 10))
    assert ck.checkpoint_samples(t, 20e-6) == set() and ck.checkpoint_samples(t, None) == set()
    with pytest.raises(ValueError, match="checkpoint_every"):
        ck.checkpoint_samples(t, -1.0)


def _checkpoint(**kw):
    base = dict(state={"node_x": np.arange(6.0), "scalars": np.array([0.1, 2.0])},
                rows={"time": [0.0, 1e-6], "contact_force": [np.zeros((1, 3)), np.ones((1, 3))], "midspan_z": []},
                snap_times=[0.0], snap={"failed": [np.array([0, 1], np.int8)]}, x0=np.eye(2, 3),
                scene_json=json.dumps({"name": "s", "end_time": 1.0}), version="0.1.0", commit="abc",
                next_sample=2, next_snapshot=1, last_time=1e-6 / 3, checkpoint_every=1e-6, wall_time=1.5,
                threads=2, restarts=0)
    base.update(kw)
    return ck.Checkpoint(**base)


def test_restart_file_round_trip_is_exact(tmp_path):
    path = tmp_path / "r.nc.restart.npz"
    ck.write_checkpoint(path, _checkpoint())
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]     # no temporary file left
    back = ck.read_checkpoint(path)
    # bit-exact: last_time travels as a hex float, arrays as float64/int8 without conversion
    assert back.last_time == 1e-6 / 3
    np.testing.assert_array_equal(back.state["node_x"], np.arange(6.0))
    assert back.rows["time"] == [0.0, 1e-6] and back.rows["midspan_z"] == []
    np.testing.assert_array_equal(back.rows["contact_force"][1], np.ones((1, 3)))
    assert back.snap["failed"][0].dtype == np.int8 and list(back.snap["failed"][0]) == [0, 1]
    assert (back.next_sample, back.next_snapshot, back.threads, back.checkpoint_every) == (2, 1, 2, 1e-6)


def test_bad_restart_files_are_refused_by_name(tmp_path):
    good = ck.write_checkpoint(tmp_path / "g.npz", _checkpoint())
    truncated = tmp_path / "t.npz"
    truncated.write_bytes(good.read_bytes()[:200])
    text = tmp_path / "x.npz"
    text.write_text("not an archive")
    for path in (truncated, text, tmp_path / "missing.npz"):
        with pytest.raises(ck.RestartError) as info:
            ck.read_checkpoint(path)
        assert str(path) in str(info.value)
    ckpt = ck.read_checkpoint(good)
    with pytest.raises(ck.RestartError, match="otmfrac 0.1.0 .git abc.*this is otmfrac 0.2.0"):
        ck.check_compatible(ckpt, good, ckpt.scene_json, "0.2.0", "abc")
    with pytest.raises(ck.RestartError, match=r"different scene \(keys that differ: end_time\)"):
        ck.check_compatible(ckpt, good, json.dumps({"name": "s", "end_time": 2.0}), "0.1.0", "abc")
    ck.check_compatible(ckpt, good, json.dumps({"end_time": 1.0, "name": "s"}), "0.1.0", "abc")  # key order is irrelevant


def test_sigterm_handler_is_restored(fake_runner_ok, drop_weight_file, tmp_path):
    before = signal.getsignal(signal.SIGTERM)
    assert cli.main(["run", str(drop_weight_file), "-o", str(tmp_path / "r.nc")]) == 0
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.fixture
def fake_runner_ok(monkeypatch):
    import types
    import otmfrac
    from test_cli import _fake_result
    module = types.ModuleType("otmfrac.runner")
    module.run = lambda scene, progress=None, threads=None: _fake_result(scene)
    monkeypatch.setitem(sys.modules, "otmfrac.runner", module)
    monkeypatch.setattr(otmfrac, "runner", module, raising=False)
    return module


# --- a stopped and restarted run is the uninterrupted one ---------------------------------
@requires_kernel
def test_stopped_and_restarted_run_gives_the_same_file(tmp_path, monkeypatch, capsys):
    # the commit is pinned: another developer committing between the stop and the restart would
    # otherwise (rightly) make the restart refuse the file
    monkeypatch.setattr(io, "git_commit", lambda: "0" * 40)
    every = ["--checkpoint-every", "5e-6"]
    ref = tmp_path / "ref.nc"
    assert cli.main(["run", BAR, "-o", str(ref)] + BAR_ARGS + every) == 0
    assert not ck.restart_path(ref).exists()            # removed on completion

    out = tmp_path / "stopped.nc"
    original = ck.write_checkpoint
    written = stop_after_checkpoints(monkeypatch, 2)
    assert cli.main(["run", BAR, "-o", str(out)] + BAR_ARGS + every) == 130
    assert not out.exists() and ck.restart_path(out).is_file()
    saved = ck.read_checkpoint(ck.restart_path(out))
    # checkpoints at 5 us and 10 us: the samples 5 and 10 (1 us interval), so the run resumes at 11;
    # a sample is taken at the first step at or past its time, and a step here is ~0.6 us
    assert written == [6, 11] and saved.next_sample == 11 and 1e-5 <= saved.rows["time"][-1] < 1.1e-5
    monkeypatch.setattr(ck, "write_checkpoint", original)

    # --restart without --checkpoint-every continues with the interval stored in the file
    assert cli.main(["run", BAR, "-o", str(out), "--restart"] + BAR_ARGS) == 0
    assert not ck.restart_path(out).exists()
    a, b = io.read_result(ref), io.read_result(out)
    assert b.attrs["restarts"] == 1 and "restarts" not in a.attrs
    # exact equality of every variable (floats bit-for-bit, NaN at the same places): the contract
    rows = io.compare_results(a, b)
    assert {r["name"] for r in rows} >= {"kinetic_energy", "contact_force", "gauge_strain", "displacement", "time"}
    assert [r for r in rows if r["status"] != "identical"] == []
    assert a.attrs["n_steps"] == b.attrs["n_steps"]


@requires_kernel
def test_restart_refuses_another_scene(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(io, "git_commit", lambda: "0" * 40)
    out = tmp_path / "r.nc"
    original = ck.write_checkpoint

    def stop(path, state):
        original(path, state)
        raise KeyboardInterrupt
    monkeypatch.setattr(ck, "write_checkpoint", stop)
    assert cli.main(["run", BAR, "-o", str(out), "--checkpoint-every", "5e-6"] + BAR_ARGS) == 130
    capsys.readouterr()
    monkeypatch.setattr(ck, "write_checkpoint", original)
    status = cli.main(["run", BAR, "-o", str(out), "--restart", "--set", "cfl=0.2"] + BAR_ARGS)
    err = capsys.readouterr().err
    assert status == 2 and str(ck.restart_path(out)) in err and "cfl" in err and "different scene" in err
    monkeypatch.setattr(io, "git_commit", lambda: "1" * 40)
    status = cli.main(["run", BAR, "-o", str(out), "--restart"] + BAR_ARGS)
    err = capsys.readouterr().err
    assert status == 2 and str(ck.restart_path(out)) in err and "git " + "1" * 40 in err
    assert not out.exists()


# --- signals ---------------------------------------------------------------------------------
@requires_kernel
@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=["TERM", "INT"])
def test_signal_stops_a_running_subprocess(signum, status, tmp_path):
    # h = 5 mm, 1 ms: some 3,400 steps, about 45 s on one thread, so the signal lands mid-run; the
    # restart file (checkpoints every 2 us) tells that the step loop has started
    out = tmp_path / "long.nc"
    # SIGINT at its default in the child: a test runner started in the background of a shell without
    # job control inherits SIGINT ignored, and Python then never turns it into KeyboardInterrupt.
    proc = subprocess.Popen([sys.executable, "-m", "otmfrac", "run", BAR, "-o", str(out), "--threads", "1",
                             "--quiet", "--set", "end_time=1e-3", "--set", "output.interval=2e-6",
                             "--set", "output.snapshots=0", "--set", "output.fields=[]", "--checkpoint-every", "2e-6"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 120
        while not ck.restart_path(out).exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no checkpoint within 120 s"
            time.sleep(0.05)
        sent = time.monotonic()
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=30)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == status, err
    # the callback every 20 steps (~0.3 s here) is where the signal is noticed; 10 s is the brief's bound
    assert elapsed < 10, elapsed
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [ck.restart_path(out).name]  # no temporary files left
    assert "no result written" in err and "--restart" in err


@requires_kernel
@pytest.mark.slow
def test_restart_with_erosion_is_identical(tmp_path, monkeypatch, capsys):
    # the drop-weight beam at h = 15 mm hit at 8 m/s, to 0.16 ms: points have failed by the second checkpoint
    # (0.1 ms), so the restored state carries failed points and the supports they cut; ~30 s
    monkeypatch.setattr(io, "git_commit", lambda: "0" * 40)
    scene = str(SCENES / "drop_weight_hsc.yaml")
    args = ["--set", "bodies.beam.mesh.h=0.015", "--set", "bodies.beam.mesh.h_far=0.015", "--set", "end_time=1.6e-4",
            "--set", "rigid.hammer.velocity=[0, 0, -8]",
            "--set", "output.interval=2e-6", "--threads", "2", "--quiet", "--checkpoint-every", "5e-5"]
    ref, out = tmp_path / "ref.nc", tmp_path / "out.nc"
    assert cli.main(["run", scene, "-o", str(ref)] + args) == 0
    original = ck.write_checkpoint
    stop_after_checkpoints(monkeypatch, 2)
    assert cli.main(["run", scene, "-o", str(out)] + args) == 130
    saved = ck.read_checkpoint(ck.restart_path(out))
    assert saved.rows["n_failed"][-1] > 0
    monkeypatch.setattr(ck, "write_checkpoint", original)
    assert cli.main(["run", scene, "-o", str(out), "--restart"] + args) == 0
    a, b = io.read_result(ref), io.read_result(out)
    assert int(a["n_failed"].values[-1]) > int(saved.rows["n_failed"][-1])   # erosion went on after the restart
    assert [r for r in io.compare_results(a, b) if r["status"] != "identical"] == []
