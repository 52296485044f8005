"""The notch is a gap, not a seam: its faces carry no traction and its mouth opens under bending."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

SCENE = Path(__file__).resolve().parents[1] / "experiments" / "scenes" / "drop_weight_hsc.yaml"


@pytest.mark.slow
def test_notch_faces_are_traction_free_and_the_mouth_opens():
    # The drop-weight beam without fracture, h = 12 mm, hit at 2.64 m/s, at 0.3 ms (the beam bends, the
    # bottom fibres in tension). Compared: (1) the mean normal stress sigma_xx of the points within
    # 4 mm of the notch faces (below the notch tip region) against the mean over the points 16-30 mm
    # from the faces at the same heights, where the bending stress flows around the notch: a seam
    # would carry the bending tension through, a traction-free face has sigma_xx -> 0 at the face.
    # Measured 0.05 against 0.96 MPa; the points scatter by +-3 MPa (stress waves), so the test takes
    # band means and allows a fifth. (2) The notch mouth opening: the bottom points on the two sides
    # of the notch move apart by more than 1 micrometre.
    scene = otmfrac.load_scene(SCENE, ["bodies.beam.mesh.h=0.012", "bodies.beam.mesh.h_far=0.02",
                                       "materials.hsc.fracture=null", "end_time=3e-4"])
    model = runner.build_model(scene)
    sim = model.sim
    sim.initialise()
    sim.advance(3.0e-4)
    X0 = model.disc.point_x
    x = sim.point_x
    half = 0.5 * scene.bodies["beam"].geometry.notch_width
    a0 = scene.bodies["beam"].geometry.notch_depth
    h = 0.012
    sxx = sim.point_stress().reshape(-1, 3, 3)[:, 0, 0]
    lower = X0[:, 2] < a0 - 0.01
    gap = np.abs(X0[:, 0]) - half
    face = lower & (gap < 0.004)
    around = lower & (gap > 0.016) & (gap < 0.030)
    assert face.sum() > 50 and around.sum() > 50
    reference = sxx[around].mean()
    assert reference > 2e5  # the bottom really is in bending tension (Pa)
    assert abs(sxx[face].mean()) < 0.2 * reference
    bottom = X0[:, 2] < 0.5 * h
    left = bottom & (X0[:, 0] < -half) & (X0[:, 0] > -half - h)
    right = bottom & (X0[:, 0] > half) & (X0[:, 0] < half + h)
    opening = (x[right, 0] - X0[right, 0]).mean() - (x[left, 0] - X0[left, 0]).mean()
    assert opening > 1e-6
