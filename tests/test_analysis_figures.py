"""Smoke tests of the figures: each file is written, is a PNG and is not empty. They check that
the plotting code runs on complete and on incomplete results, not what the figures look like."""
from pathlib import Path

import pytest

try:
    import analysis_fixtures as fx
except ImportError:  # tests/ imported as a package
    from tests import analysis_fixtures as fx

from otmfrac.analysis import banthia, figures

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _assert_pngs(paths, expected_names):
    assert sorted(p.name for p in paths) == sorted(expected_names)
    for p in paths:
        data = Path(p).read_bytes()
        # a PNG header plus more than a few kB of pixels: an empty canvas at 150 dpi compresses
        # to ~5 kB, a figure with axes, text and curves to tens of kB
        assert data[:8] == PNG_SIGNATURE, p
        assert len(data) > 10_000, (p, len(data))


def test_plot_run(tmp_path):
    written = figures.plot_run(fx.make_result(), tmp_path / "run", label="synthetic")
    _assert_pngs(written, ["forces.png", "crack.png", "banthia.png", "energy.png"])


def test_plot_run_on_incomplete_results(tmp_path):
    # no hammer and no crack: the figures still come out, with what there is
    ds = fx.make_result(with_hammer=False, with_crack=False)
    written = figures.plot_run(ds, tmp_path)
    _assert_pngs(written, ["forces.png", "crack.png", "banthia.png", "energy.png"])


def test_plot_sweep(tmp_path):
    runs = [fx.make_result(impact_speed=v) for v in (0.88, 1.76, 2.64)]
    labels = ["0.88 m/s", "1.76 m/s", "2.64 m/s"]
    written = figures.plot_sweep(runs, labels, tmp_path)
    _assert_pngs(written, ["sweep_forces.png", "sweep_crack.png", "sweep_banthia.png", "banthia_question.png"])
    # the question plot alone, from a table
    table = banthia.banthia_table(runs, labels)
    _assert_pngs(figures.plot_banthia_question(table, tmp_path / "q.png"), ["q.png"])
    with pytest.raises(ValueError, match="labels"):
        figures.plot_forces(runs, labels[:1], tmp_path / "bad.png")
