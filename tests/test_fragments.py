"""Fragment count: the connected components of the intact material points through shared support nodes."""
from __future__ import annotations

import numpy as np
import pytest

import otmfrac
from otmfrac import runner

core = pytest.importorskip("otmfrac._core")
if not hasattr(core, "Simulation"):
    pytest.skip("kernel not built", allow_module_level=True)

H = 0.01


def _bar(initialise: bool = True):
    """A 0.3 m concrete bar along x (h = 10 mm) that does not fail by itself (G_c huge)."""
    scene = otmfrac.scene.scene_from_mapping({
        "name": "pieces", "end_time": 1e-5,
        "materials": {"c": {"density": 2368.0, "youngs_modulus": 31e9, "poisson_ratio": 0.2,
                            "fracture": {"model": "eigenerosion", "energy": 1e9}}},
        "bodies": {"bar": {"material": "c", "geometry": {"type": "box", "min": [-0.15, 0, 0], "max": [0.15, 0.04, 0.04]},
                           "mesh": {"h": H}}}})
    model = runner.build_model(scene)
    if initialise:
        model.sim.initialise()
    return model


def _cut(model, centres, halfwidth, z_max=np.inf):
    """Fails the points within halfwidth of each plane x = c (and below z_max)."""
    x = model.disc.point_x
    band = np.zeros(len(x), bool)
    for c in centres:
        band |= (np.abs(x[:, 0] - c) < halfwidth) & (x[:, 2] < z_max)
    model.sim.fail_points(np.flatnonzero(band).tolist())


def test_intact_bar_is_one_piece():
    assert _bar().sim.n_fragments() == 1


@pytest.mark.parametrize("cuts", [[0.0], [-0.05, 0.05], [-0.1, 0.0, 0.1]])
def test_bands_of_failed_points_cut_the_bar_into_pieces(cuts):
    # k full-section bands 2 h half-wide (which transmit no force, tests/test_fracture.py: leak 1e-13)
    # leave k + 1 pieces; the count could be wrong either way (a support leaking across a band joins
    # two pieces, a piece split by a missing link counts twice). The pieces are at least 3 h long: a
    # sliver 2 h thick between two such bands counts as several pieces (4 cuts 60 mm apart give 8),
    # because the bands' cuts leave its points few shared nodes.
    model = _bar()
    _cut(model, cuts, 2 * H)
    assert model.sim.n_fragments() == len(cuts) + 1


def test_a_notch_does_not_split_the_bar():
    # The same band through only the lower half of the section: the upper half holds the bar together.
    model = _bar()
    _cut(model, [0.0], 2 * H, z_max=0.02)
    assert model.sim.n_failed > 0
    assert model.sim.n_fragments() == 1


def test_all_failed_is_no_piece_and_before_initialise_is_an_error():
    model = _bar()
    model.sim.fail_points(list(range(model.sim.n_points)))
    assert model.sim.n_fragments() == 0
    with pytest.raises(RuntimeError, match="before initialise"):
        _bar(initialise=False).sim.n_fragments()


def test_runs_with_fracture_record_the_count():
    # The recorder stores it at every sample of a scene with fracture (registered, units 1).
    model = _bar(initialise=False)
    ds = otmfrac.run(model.scene, progress=False, threads=1)
    assert ds.n_fragments.attrs["units"] == "1"
    assert (ds.n_fragments.values == 1).all()


def test_labels_put_each_piece_on_its_own_side_of_the_cuts():
    # Two cuts at x = -+50 mm: the intact points left of, between and right of them carry one label
    # per region, three distinct labels 0..2; failed points carry -1.
    model = _bar()
    _cut(model, [-0.05, 0.05], 2 * H)
    labels = model.sim.fragment_labels()
    x = model.disc.point_x[:, 0]
    failed = model.sim.point_failed != 0
    assert (labels[failed] == -1).all() and (labels[~failed] >= 0).all()
    regions = [x < -0.07, np.abs(x) < 0.03, x > 0.07]
    per_region = [set(labels[r & ~failed].tolist()) for r in regions]
    assert all(len(s) == 1 for s in per_region)
    assert set().union(*per_region) == {0, 1, 2}
