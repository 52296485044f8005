"""The gmsh discretisation of the notched beam: volumes, the slot, sizes, scaling and the cache."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("gmsh")

from otmfrac.discretise.base import Discretisation  # noqa: E402
from otmfrac.discretise.box import discretise_box  # noqa: E402
from otmfrac.discretise.notched_beam import (ContactLine, ContactLineError, check_contact_lines,  # noqa: E402
                                             mesh_notched_beam, nodal_spacing, target_size,
                                             transition_distance)

# A short, stubby beam with a deep, wide-ish notch keeps every mesh here to a few thousand
# tetrahedra while still exercising the slot, the grading and the notch tip.
GEOMETRY = SimpleNamespace(length=0.24, depth=0.06, width=0.04, notch_depth=0.03, notch_width=0.004)
GRADED = SimpleNamespace(h=0.008, h_far=0.016, refine_halfwidth=0.02)


@pytest.fixture(scope="module")
def graded(tmp_path_factory) -> Discretisation:
    return mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path_factory.mktemp("mesh_cache"))


def test_volumes_sum_to_box_minus_slot(graded):
    # Compares the summed tetrahedron volumes with L B D - w a B. Every face of the solid is
    # planar, so the tetrahedra tile it exactly and only round-off (~1e-16 per tet, a few
    # thousand tets) separates the two: 1e-9 relative is far above that, far below any lost tet.
    g = GEOMETRY
    exact = g.length * g.width * g.depth - g.notch_width * g.notch_depth * g.width
    assert np.all(graded.point_volume > 0.0)
    assert graded.point_volume.sum() == pytest.approx(exact, rel=1e-9)
    assert graded.info["volume"] == pytest.approx(exact, rel=1e-9)


def test_centroids_inside_beam_and_outside_slot(graded):
    # A centroid of a tetrahedron of the solid lies strictly inside the solid, so none may be in
    # the slot or outside the outer box; no tolerance needed beyond strictness.
    g = GEOMETRY
    x, y, z = graded.point_x.T
    assert np.all(np.abs(x) < g.length / 2)
    assert np.all(np.abs(y) < g.width / 2)
    assert np.all((z > 0.0) & (z < g.depth))
    in_slot = (np.abs(x) < g.notch_width / 2) & (z < g.notch_depth)
    assert not np.any(in_slot)


def test_array_shapes_and_info(graded):
    # The record must be self-consistent: counts in info match the arrays, cells index nodes,
    # every node is used by some tetrahedron (N counts only mesh vertices of the tets).
    d = graded
    assert d.info["n_nodes"] == d.n_nodes and d.info["n_points"] == d.n_points
    assert d.cells.shape == (d.n_points, 4)
    assert np.array_equal(np.unique(d.cells), np.arange(d.n_nodes))
    # positive orientation: the signed volume from the stored vertex order equals the volume
    c = d.node_x[d.cells]
    signed = np.einsum("ij,ij->i", np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), c[:, 3] - c[:, 0]) / 6
    assert np.allclose(signed, d.point_volume, rtol=1e-12, atol=0)
    # point_h is the mean of node_h over the four vertices, by definition
    assert np.allclose(d.point_h, d.node_h[d.cells].mean(axis=1), rtol=1e-14)
    # no sliver: a minSICN near zero would mean a flat tetrahedron; 0.1 is a common acceptance floor
    assert d.info["quality_min"] > 0.1
    assert 0.5 < d.info["quality_median"] <= 1.0


def test_blocker_is_the_notch_rectangle(graded):
    # The single blocker is the notch mid-plane rectangle, over the full width plus h each side.
    g, h = GEOMETRY, GRADED.h
    expected = [0, 0, g.notch_depth / 2, 0, g.width / 2 + h, 0, 0, 0, g.notch_depth / 2]
    assert graded.blockers.shape == (1, 9)
    assert np.allclose(graded.blockers[0], expected, rtol=0, atol=1e-15)


def test_node_spacing_follows_the_size_field(graded):
    # Compares the mean edge length at nodes near x = 0 with h and near the ends with h_far.
    # Loose (30 %) because gmsh's target size is only a target: Delaunay edges scatter +-20 % about
    # it, the optimiser shifts them, and the near-plane set is pulled down by the 4 mm slot,
    # which forces short edges around the notch; what matters is that the grading is there.
    g, m = GEOMETRY, GRADED
    x = graded.node_x[:, 0]
    far_from_slot = np.abs(x) > g.notch_width / 2 + m.h
    near = (np.abs(x) < m.refine_halfwidth) & far_from_slot
    ends = np.abs(x) > g.length / 2 - m.h_far
    assert near.sum() > 50 and ends.sum() > 20
    assert np.mean(graded.node_h[near]) == pytest.approx(m.h, rel=0.3)
    assert np.mean(graded.node_h[ends]) == pytest.approx(m.h_far, rel=0.3)


def test_volume_spacing_is_the_lattice_spacing_on_the_kuhn_lattice():
    # Independent check of the "volume" measure: on box.py's Kuhn lattice (six tetrahedra of a^3 / 6
    # per cube) (6 V)^(1/3) of the mean incident volume is the lattice spacing a at every node, the
    # boundary ones included (a mean, not a sum). The mean edge length is longer (edges a, a sqrt 2,
    # a sqrt 3), which is why the two measures differ; the tolerance is rounding only.
    a = 0.01
    box = discretise_box(SimpleNamespace(min=[0, 0, 0], max=[0.04, 0.03, 0.05]), SimpleNamespace(h=a))
    volume = nodal_spacing(box.node_x, box.cells, box.point_volume, "volume")
    assert np.allclose(volume, a, rtol=1e-12, atol=0)
    edge = nodal_spacing(box.node_x, box.cells, box.point_volume, "edge")
    assert np.all(edge > 1.1 * a)
    with pytest.raises(ValueError, match="'cube'"):
        nodal_spacing(box.node_x, box.cells, box.point_volume, "cube")


def test_volume_spacing_changes_only_node_h_and_the_cache_key(graded, tmp_path):
    # mesh.spacing = volume meshes the same beam (gmsh is deterministic on one thread: same nodes and
    # cells) and changes node_h / point_h only; it is cached under its own key. The gmsh mesh's mean
    # edge is 1.13-1.22 times the volume spacing (5th-95th percentile on the paper mesh,
    # docs/performance.md); on this small graded mesh the median must fall in 1.1-1.3.
    mesh = SimpleNamespace(**vars(GRADED), spacing="volume")
    vol = mesh_notched_beam(GEOMETRY, mesh, cache_dir=tmp_path)
    assert vol.info["spacing"] == "volume" and graded.info["spacing"] == "edge"
    assert np.array_equal(vol.node_x, graded.node_x) and np.array_equal(vol.cells, graded.cells)
    assert np.allclose(vol.node_h, nodal_spacing(vol.node_x, vol.cells, vol.point_volume, "volume"), rtol=1e-14)
    assert np.allclose(vol.point_h, vol.node_h[vol.cells].mean(axis=1), rtol=1e-14)
    assert 1.1 < np.median(graded.node_h / vol.node_h) < 1.3
    again = mesh_notched_beam(GEOMETRY, SimpleNamespace(**vars(mesh)), cache_dir=tmp_path)
    assert again.info["cache_hit"] is True and np.array_equal(again.node_h, vol.node_h)
    edge = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    assert edge.info["cache_hit"] is False and np.array_equal(edge.node_h, graded.node_h)
    assert len(list(tmp_path.glob("*.npz"))) == 2


def test_no_tetrahedron_bridges_the_slot(graded):
    # The notch is a gap: no tetrahedron edge may cross the plane x = 0 below the notch tip.
    # For every edge whose ends lie on opposite sides of x = 0, interpolate z where it crosses;
    # that z must not be below the tip (1e-12 m allows for round-off at the tip's own vertices).
    a = GEOMETRY.notch_depth
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    c = graded.node_x[graded.cells]
    for i, j in pairs:
        p, q = c[:, i], c[:, j]
        crosses = p[:, 0] * q[:, 0] < 0.0
        s = p[crosses, 0] / (p[crosses, 0] - q[crosses, 0])
        z_cross = p[crosses, 2] + s * (q[crosses, 2] - p[crosses, 2])
        assert np.all(z_cross >= a - 1e-12), f"edge ({i},{j}) crosses the slot at z = {z_cross.min()}"


def test_counts_scale_like_h_cubed(tmp_path):
    # Uniform meshes (h_far = h) at h and h/2: in 3D the number of nodes and of tetrahedra per
    # unit volume grows like h^-3. Counted over the whole body the exponent comes out near 2.3-2.7
    # at these coarse sizes, because surface vertices (a share that grows like h^-2) are a large
    # part of the total; so the counts are taken in an interior block at least 2 coarse spacings
    # from every face, where only the volume term is left. The band 2.5..3.5 is rough because the
    # coarse block holds only ~100 nodes (counting noise ~10 %, i.e. +-0.15 on the exponent).
    geometry = SimpleNamespace(length=0.1, depth=0.08, width=0.08, notch_depth=0.02, notch_width=0.01)
    h_coarse = 0.008
    margin = 2 * h_coarse

    def interior(x):
        return ((np.abs(x[:, 0]) < geometry.length / 2 - margin) & (np.abs(x[:, 1]) < geometry.width / 2 - margin)
                & (x[:, 2] > geometry.notch_depth + margin) & (x[:, 2] < geometry.depth - margin))

    counts = []
    for h in (h_coarse, h_coarse / 2):
        d = mesh_notched_beam(geometry, SimpleNamespace(h=h, h_far=h, refine_halfwidth=0.0), cache_dir=tmp_path)
        counts.append((interior(d.node_x).sum(), interior(d.point_x).sum()))
        assert d.n_points > 3 * d.n_nodes  # tetrahedral meshes carry ~4-5.5 tets per vertex
    for what, coarse, fine in zip(("nodes", "points"), *counts):
        exponent = np.log(fine / coarse) / np.log(2.0)
        assert 2.5 < exponent < 3.5, (what, coarse, fine, exponent)


def test_cache_hit_returns_identical_arrays(tmp_path):
    # A second call with equal parameters must come from the cache (flag set, gmsh not needed)
    # and give bit-identical arrays; a different parameter must miss.
    first = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    second = mesh_notched_beam(GEOMETRY, SimpleNamespace(**vars(GRADED)), cache_dir=tmp_path)
    assert first.info["cache_hit"] is False and second.info["cache_hit"] is True
    for name in ("node_x", "node_h", "point_x", "point_volume", "point_h", "cells", "blockers"):
        assert np.array_equal(getattr(first, name), getattr(second, name)), name
    assert len(list(tmp_path.glob("*.npz"))) == 1
    assert not list(tmp_path.glob("*.tmp*"))  # the atomic write left no temporary behind

    other = mesh_notched_beam(GEOMETRY, SimpleNamespace(h=0.008, h_far=0.016, refine_halfwidth=0.03),
                              cache_dir=tmp_path)
    assert other.info["cache_hit"] is False


def test_corrupt_cache_is_regenerated(tmp_path):
    # A truncated cache file must not be trusted: the mesher regenerates it and overwrites it.
    first = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    (path,) = tmp_path.glob("*.npz")
    path.write_bytes(path.read_bytes()[:1000])
    again = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    assert again.info["cache_hit"] is False
    assert np.array_equal(first.cells, again.cells)
    assert mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path).info["cache_hit"] is True


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    # Without cache_dir the mesher uses $OTMFRAC_CACHE.
    monkeypatch.setenv("OTMFRAC_CACHE", str(tmp_path / "env_cache"))
    d = mesh_notched_beam(GEOMETRY, GRADED)
    assert d.info["cache_file"].startswith(str(tmp_path / "env_cache"))
    assert len(list((tmp_path / "env_cache").glob("*.npz"))) == 1


@pytest.mark.parametrize("group, key, value, expected", [
    ("geometry", "notch_depth", 0.06, "notch_depth"),
    ("geometry", "notch_depth", 0.07, "notch_depth"),
    ("geometry", "notch_width", 0.0, "notch_width"),
    ("geometry", "notch_width", -0.001, "notch_width"),
    ("geometry", "notch_width", 0.24, "notch_width"),
    ("geometry", "length", float("nan"), "length"),
    ("mesh", "h", 0.0, "mesh.h"),
    ("mesh", "h", -0.01, "mesh.h"),
    ("mesh", "h_far", 0.004, "mesh.h_far"),
    ("mesh", "refine_halfwidth", -0.01, "refine_halfwidth"),
    ("mesh", "h", "fine", "mesh.h"),
    ("mesh", "spacing", "vol", "mesh.spacing"),
])
def test_invalid_parameters_name_key_and_value(tmp_path, group, key, value, expected):
    # Each bad value must be refused before gmsh runs, naming the parameter and echoing the value.
    geometry = SimpleNamespace(**vars(GEOMETRY))
    mesh = SimpleNamespace(**vars(GRADED))
    setattr(geometry if group == "geometry" else mesh, key, value)
    with pytest.raises(ValueError) as err:
        mesh_notched_beam(geometry, mesh, cache_dir=tmp_path)
    assert expected in str(err.value) and repr(value) in str(err.value)
    assert not list(tmp_path.iterdir())


def test_missing_attribute_is_named(tmp_path):
    geometry = SimpleNamespace(length=0.24, depth=0.06, width=0.04, notch_depth=0.03)
    with pytest.raises(ValueError, match="notch_width"):
        mesh_notched_beam(geometry, GRADED, cache_dir=tmp_path)


def test_pydantic_models_work(tmp_path):
    # Any attribute-bearing object is accepted; pydantic models are what scene.py hands over.
    pydantic = pytest.importorskip("pydantic")

    class Geometry(pydantic.BaseModel):
        length: float
        depth: float
        width: float
        notch_depth: float
        notch_width: float

    class Mesh(pydantic.BaseModel):
        h: float
        h_far: float
        refine_halfwidth: float

    d = mesh_notched_beam(Geometry(**vars(GEOMETRY)), Mesh(**vars(GRADED)), cache_dir=tmp_path)
    assert d.n_points > 0 and d.info["cache_hit"] is False


def test_callers_gmsh_session_is_left_alone(tmp_path):
    # When the caller already has gmsh open, the mesher must neither finalize it nor leave its
    # own model behind or current: the caller's model is current again afterwards.
    import gmsh

    if gmsh.isInitialized():
        pytest.skip("another gmsh session is open in this process")
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("callers_model")
        d = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
        assert d.info["cache_hit"] is False and d.n_points > 0
        assert gmsh.isInitialized()
        assert gmsh.model.getCurrent() == "callers_model"
        assert "otmfrac_notched_beam" not in gmsh.model.list()
    finally:
        gmsh.finalize()


# ---------------------------------------------------------------------------------------------
# Contact lines: rows of nodes where rigid cylinders across the width touch the bottom or top face
# ---------------------------------------------------------------------------------------------
# Two rollers under the bottom face, the tup over mid-span and one line off every symmetry of the
# mesh (x = 0.05 on top), where nothing but the line could put a row of vertices.
LINES = [ContactLine(-0.09, "bottom", "rigid.left"), ContactLine(0.09, "bottom", "rigid.right"),
         ContactLine(0.0, "top", "rigid.tup"), ContactLine(0.05, "top", "rigid.extra")]


@pytest.mark.parametrize("half", [False, True], ids=["full", "half"])
def test_nodes_lie_on_every_contact_line(tmp_path, half):
    # On each line (x = x_line, z = 0 or depth) there must be vertices to 1e-9 m spanning the
    # modelled width, end to end, spaced like the size field there: gmsh meshes the line as a
    # curve of the model at the field's size, so consecutive vertices are within +-50 % of the
    # local target (it rounds the width to a whole number of equal segments). 1e-9 m: gmsh puts a
    # curve's vertices on the segment to rounding (~1e-17 m) and the next vertices off the line lie
    # millimetres away, so the band tells "on the line" from "near it" unambiguously.
    g = GEOMETRY
    d = mesh_notched_beam(g, GRADED, cache_dir=tmp_path, half=half, contact_lines=LINES)
    params = {**vars(g), **vars(GRADED), "transition": transition_distance(GRADED.h, GRADED.h_far)}
    y_hi = 0.0 if half else g.width / 2
    for line, record in zip(sorted(LINES, key=lambda ln: (ln.face, ln.x)), d.info["contact_lines"]):
        z = 0.0 if line.face == "bottom" else g.depth
        on = (np.abs(d.node_x[:, 0] - line.x) <= 1e-9) & (np.abs(d.node_x[:, 2] - z) <= 1e-9)
        y = np.sort(d.node_x[on, 1])
        assert record == {"face": line.face, "x": line.x, "nodes": int(on.sum())}
        assert y[0] == pytest.approx(-g.width / 2, abs=1e-9) and y[-1] == pytest.approx(y_hi, abs=1e-9)
        size = target_size(params, line.x)
        assert np.all(np.diff(y) > 0.5 * size) and np.all(np.diff(y) < 1.5 * size), (line, np.diff(y), size)
    # still the same solid, and no sliver next to the lines (the floor of test_array_shapes_and_info)
    exact = (g.length * g.width * g.depth - g.notch_width * g.notch_depth * g.width) * (0.5 if half else 1.0)
    assert d.point_volume.sum() == pytest.approx(exact, rel=1e-9)
    assert d.info["quality_min"] > 0.1


def test_contact_lines_enter_the_cache_key(tmp_path, monkeypatch):
    # A mesh without the lines (as every mesh cached before MESH_FORMAT_VERSION 2 is) must never be
    # taken for one with them: lines change the file; the same lines in another order, or given
    # twice, are the same mesh (a hit); moving one line changes the file again. And a mesh written
    # under version 1 with the same parameters is not found by the current version.
    from otmfrac.discretise import notched_beam

    monkeypatch.setattr(notched_beam, "MESH_FORMAT_VERSION", 1)
    old = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    monkeypatch.undo()
    plain = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path)
    lined = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path, contact_lines=LINES[:2])
    again = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path, contact_lines=LINES[1::-1] + LINES[:1])
    moved = mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path,
                              contact_lines=[ContactLine(-0.09, "bottom"), ContactLine(0.08, "bottom")])
    assert [d.info["cache_hit"] for d in (old, plain, lined, again, moved)] == [False, False, False, True, False]
    assert len({d.info["cache_file"] for d in (old, plain, lined, moved)}) == 4
    assert "contact_lines" not in plain.info and len(lined.info["contact_lines"]) == 2
    assert np.array_equal(lined.node_x, again.node_x)


@pytest.mark.parametrize("line, expected", [
    (ContactLine(0.13, "bottom", "rigid.past_the_end"), ["rigid.past_the_end", "x = 0.13", "bottom face",
                                                         "[0.002, 0.12]"]),
    (ContactLine(-0.121, "top", "rigid.tup"), ["rigid.tup", "x = -0.121", "top face", "[-0.12, 0.12]"]),
    (ContactLine(0.0, "bottom", "rigid.under_slot"), ["rigid.under_slot", "x = 0", "[-0.12, -0.002]"]),
    (ContactLine(0.118, "bottom", "rigid.near_end"), ["rigid.near_end", "x = 0.118", "2 mm from an edge",
                                                      "at least 8 mm"]),
    (ContactLine(float("nan"), "top", "rigid.nan"), ["rigid.nan", "x = nan", "top face"]),
    (ContactLine(0.05, "side", "rigid.side"), ["rigid.side", "'side'", "expected 'bottom' or 'top'"]),
])
def test_bad_contact_line_is_refused_before_meshing(tmp_path, line, expected):
    # A line off its face (past the beam's end, under the slot), crowding an edge (2 mm from the end
    # where the local size is 16 mm: a strip of slivers), not a number, or on no face: refused by
    # name, value and expectation, and nothing is meshed or cached.
    with pytest.raises(ContactLineError) as err:
        mesh_notched_beam(GEOMETRY, GRADED, cache_dir=tmp_path, contact_lines=[line])
    for text in expected:
        assert text in str(err.value), (text, str(err.value))
    assert err.value.source == line.source
    assert not list(tmp_path.iterdir())


def test_a_line_on_an_edge_of_its_face_is_not_cut():
    # The face's edges carry vertices already: a line exactly there is dropped (cutting the face on
    # its own boundary would be a degenerate fragment), as is a second line at the same x.
    params = {**vars(GEOMETRY), **vars(GRADED), "transition": transition_distance(GRADED.h, GRADED.h_far)}
    lines = [ContactLine(0.12, "top"), ContactLine(0.002, "bottom"), ContactLine(0.09, "bottom"),
             ContactLine(0.09, "bottom", "again")]
    assert check_contact_lines(params, lines) == [("bottom", 0.09)]
