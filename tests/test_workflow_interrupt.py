"""A Snakemake study interrupted in the middle of a simulation and started again reruns cleanly."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from test_workflow import BAR_SCENE, _kernel_ready, _snakemake, _workflow_copy


@pytest.mark.slow
@pytest.mark.skipif(not _kernel_ready(), reason="otmfrac._core has no Simulation yet")
@pytest.mark.skipif(not BAR_SCENE.exists(), reason="experiments/scenes/bar_impact.yaml missing")
def test_interrupted_study_leaves_no_result_and_reruns_cleanly(tmp_path):
    # Ctrl-C (SIGINT to snakemake's process group) while the simulation runs: the run's result file must not exist afterwards
    # (otmfrac writes it only when complete, the rule removes it on failure), and a second snakemake
    # call must finish the study with exit status 0.
    work = _workflow_copy(tmp_path)
    results = tmp_path / "results"
    # one bar run of about 20 s (a long end time: 0.01 s of it took 1.9 s on the 2026-12 machines), so
    # that the signal 3 s after the run's start surely lands inside it
    study = work / "experiments" / "studies" / "interrupt.yaml"
    study.write_text("name: tiny\nscene: experiments/scenes/bar_impact.yaml\n"
                     "set: {end_time: 1.0e-1, output.interval: 1.0e-3}\n"
                     "sweep: {bodies.bar.mesh.h: [0.01], impact_speed: [5.0]}\n"
                     "derived: {impact_speed: {key: bodies.bar.velocity, template: [0, 0, '-{value}']}}\n"
                     "threads: 1\nbanthia: false\n")
    cmd = [sys.executable, "-m", "snakemake", "--directory", str(work), "--snakefile", str(work / "Snakefile"),
           "-j1", "--configfile", str(study), "--config", f"results_dir={results}"]
    # its own process group, which receives the signal as a terminal's Ctrl-C would send it; SIGINT at
    # its default there (a test runner started in the background of a shell without job control
    # inherits it ignored, and then nothing in the group would see the Ctrl-C)
    proc = subprocess.Popen(cmd, cwd=work, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    logs = results / "tiny" / "logs" / "simulate"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (logs.exists() and list(logs.rglob("*.log"))):
        time.sleep(0.1)
    assert proc.poll() is None, "snakemake ended before a simulation started"
    time.sleep(3.0)
    started = sorted(logs.rglob("*.log"))
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0, out
    assert len(started) == 1
    run = started[0].relative_to(logs).with_suffix("")
    assert not (results / "tiny" / "runs" / run / "result.nc").exists(), out[-2000:]
    again = _snakemake(work, "-j2", "--configfile", str(study), "--config", f"results_dir={results}", timeout=900)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert (results / "tiny" / "runs" / run / "result.nc").exists()
    assert (results / "tiny" / "summary.csv").exists()
