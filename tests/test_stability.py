"""The time step against the stability limit, and the instability errors (exit status 3) beyond it.

The kernel refuses a first step past 2 / omega_max (omega_max by power iteration, from below: a
refusal is never a false alarm) and stops a run whose energy residual passes the tolerance. Numbers
from docs/stability.md (bisections on the bar, h = 10 mm, gamma 3).
"""
from __future__ import annotations

import re

import pytest

from conftest import SCENES, requires_kernel
from otmfrac import cli

BAR = str(SCENES / "bar_impact.yaml")
BEAM = str(SCENES / "drop_weight_hsc.yaml")
BAR_ARGS = ["--set", "bodies.bar.mesh.h=0.01", "--threads", "1", "--quiet"]
COARSE_BEAM = ["--set", "bodies.beam.mesh.h=0.015", "--set", "bodies.beam.mesh.h_far=0.02", "--set", "end_time=3e-4",
               "--threads", "1", "--quiet"]


@requires_kernel
def test_cfl_past_the_limit_is_refused_at_the_first_step(tmp_path, capsys):
    # Bisection of the bar's runs put the limit between cfl 1.02 (stable, residual 2.9e-3) and 1.03
    # (the energy residual passed 0.2 at step 45); power iteration gives 1.0249. The message must
    # name step 0, t = 0, the cause and a critical cfl inside the bisected bracket; nothing written.
    out = tmp_path / "bar.nc"
    status = cli.main(["run", BAR, "-o", str(out), "--set", "cfl=1.03"] + BAR_ARGS)
    err = capsys.readouterr().err
    assert status == 3 and not out.exists()
    assert "step 0" in err and "t = 0" in err and "stability limit" in err and "cfl 1.03" in err
    critical = float(re.search(r"above the critical ([0-9.]+)", err).group(1))
    assert 1.02 < critical < 1.03


@requires_kernel
def test_cfl_just_below_the_limit_runs_with_a_small_residual(tmp_path, capsys):
    # The check must not refuse a stable step: cfl 1.02 runs the whole impact (contact and rebound,
    # 50 steps) with the residual of the default cfl's order (1.8e-3 at 0.3; 2.9e-3 measured here).
    import xarray as xr
    out = tmp_path / "bar.nc"
    assert cli.main(["run", BAR, "-o", str(out), "--set", "cfl=1.02"] + BAR_ARGS) == 0
    with xr.open_dataset(out) as ds:
        assert float(ds.energy_error.max()) < 5e-3


@requires_kernel
def test_fracture_cannot_hide_a_step_past_the_limit(tmp_path, capsys):
    # Before the check, the coarse beam at cfl 1.05 ended "stable" (residual 2.8 %) with its first
    # failure at 68 us instead of ~150 us: the growing mode failed points as if by fracture and the
    # smaller post-crack step then stopped the growth. Its limit is cfl 0.997 (power iteration;
    # runs without fracture: 0.975 stable, 1.0 stopped at step 85): refused now.
    status = cli.main(["run", BEAM, "-o", str(tmp_path / "beam.nc"), "--set", "cfl=1.05"] + COARSE_BEAM)
    err = capsys.readouterr().err
    assert status == 3 and "stability limit" in err
    assert 0.97 < float(re.search(r"above the critical ([0-9.]+)", err).group(1)) < 1.0


@requires_kernel
def test_too_stiff_contact_is_stopped_by_the_energy_residual(tmp_path, capsys):
    # A contact spring kappa m / dt^2 gives omega dt = sqrt(kappa) at a node on the wall: kappa = 5 is
    # past 2, which the elastic check at t = 0 does not see; the energy residual stops the run
    # within a few steps of the impact (measured: step 2; kappa 2 runs with residual 2.5e-2).
    status = cli.main(["run", BAR, "-o", str(tmp_path / "bar.nc"), "--set", "contact.penalty=5"] + BAR_ARGS)
    err = capsys.readouterr().err
    assert status == 3 and "energy balance residual" in err
    step = int(re.search(r"step (\d+)", err).group(1))
    assert 0 < step < 20
