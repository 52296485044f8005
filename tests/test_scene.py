"""Scene defaults, round trip, overrides, the generated reference, geometry checks and size estimates."""
from __future__ import annotations

import json
import math
import typing

import numpy as np
import pytest
from pydantic import BaseModel

from conftest import DROP_WEIGHT, REPO
from otmfrac import scene as sc
from otmfrac.discretise import discretise
from otmfrac.scene import Scene, estimate_sizes, load_scene, scene_from_mapping

MINIMAL = {
    "name": "minimal",
    "end_time": 1.0e-4,
    "materials": {"m": {"density": 1000.0, "youngs_modulus": 1.0e9, "poisson_ratio": 0.25}},
    "bodies": {"b": {"material": "m", "geometry": {"type": "box", "min": [0, 0, 0], "max": [0.1, 0.05, 0.02]},
                     "mesh": {"h": 0.01}}},
}


def test_defaults_resolved():
    r = scene_from_mapping(MINIMAL).resolved()
    # each default as documented in the brief/SPEC reference
    assert r["cfl"] == 0.3 and r["gravity"] is False and r["description"] == ""
    assert r["lme"] == {"gamma": 3.0, "support_tolerance": 1e-4, "resolve_strain": 1e-4}
    assert r["contact"] == {"penalty": 0.3, "damping_ratio": 0.0}
    assert r["output"] == {"interval": 1.0e-4 / 200, "snapshots": 0, "fields": []}
    body = r["bodies"]["b"]
    assert body["mesh"] == {"h": 0.01, "h_far": 0.01, "refine_halfwidth": 0.0, "spacing": "edge"}
    assert body["velocity"] == [0.0, 0.0, 0.0] and body["fixed"] == []
    assert r["rigid"] == {} and r["gauges"] == []
    assert r["materials"]["m"]["fracture"] is None


def test_fracture_defaults_and_epsilon():
    s = scene_from_mapping(DROP_WEIGHT)
    frac = s.materials["hsc"].fracture
    assert frac.epsilon is None and frac.epsilon_over_h == 2.0 and frac.constant == sc.DEFAULT_EROSION_CONSTANT and frac.region is None
    assert frac.epsilon_for(0.004) == pytest.approx(0.008)
    s2 = scene_from_mapping(DROP_WEIGHT, ["materials.hsc.fracture.epsilon=0.005"])
    assert s2.materials["hsc"].fracture.epsilon_for(0.004) == 0.005


def test_defaults_are_not_shared_between_scenes():
    # the output default is filled per scene (interval depends on end_time); a shared default object
    # would leak one scene's interval into the next
    a = scene_from_mapping(MINIMAL)
    b = scene_from_mapping({**MINIMAL, "end_time": 2.0e-4})
    assert a.output.interval == pytest.approx(5e-7) and b.output.interval == pytest.approx(1e-6)


@pytest.mark.parametrize("data", [MINIMAL, DROP_WEIGHT], ids=["minimal", "drop-weight"])
def test_round_trip(data):
    s = scene_from_mapping(data)
    text = json.dumps(s.resolved())
    again = Scene.model_validate(json.loads(text))
    assert again == s
    assert again.resolved() == s.resolved()
    # the resolved scene is itself a valid scene file (all checks pass again)
    assert scene_from_mapping(json.loads(text)) == s


def _differences(a, b, prefix=""):
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in set(a) | set(b):
            out += _differences(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if a == b else [prefix]


def test_overrides_change_only_their_key(drop_weight_file):
    base = load_scene(drop_weight_file).resolved()
    changed = load_scene(drop_weight_file, ["bodies.beam.mesh.h=0.01", "rigid.hammer.velocity=[0,0,-3.83]",
                                            "gravity=false"]).resolved()
    assert sorted(_differences(base, changed)) == ["bodies.beam.mesh.h", "gravity", "rigid.hammer.velocity"]
    assert changed["bodies"]["beam"]["mesh"]["h"] == 0.01
    assert changed["rigid"]["hammer"]["velocity"] == [0.0, 0.0, -3.83]


def test_override_adds_allowed_key_and_value_with_equals(drop_weight_file):
    s = load_scene(drop_weight_file, ["rigid.support_left.mass=5", "description=a=b"])
    assert s.rigid["support_left"].mass == 5.0
    assert s.description == "a=b"            # only the first '=' separates key and value
    s = load_scene(drop_weight_file, ["materials.hsc.fracture="])   # empty value is YAML null
    assert s.materials["hsc"].fracture is None


def _all_models():
    seen, todo = [], [Scene]
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.append(model)
        for field in model.model_fields.values():
            stack = [field.annotation]
            while stack:
                a = stack.pop()
                if isinstance(a, type) and issubclass(a, BaseModel):
                    todo.append(a)
                stack += list(typing.get_args(a))
    return seen


def test_reference_doc_lists_every_key_and_is_current():
    doc = (REPO / "docs" / "scene-reference.md").read_text()
    # generated, so regenerate-and-compare catches both missing keys and stale text
    assert doc == sc.reference_markdown(), "regenerate: python -m otmfrac.scene > docs/scene-reference.md"
    documented = {m for _, m in sc._walk_models()}
    for model in _all_models():
        assert model in documented, f"{model.__name__} is reachable from Scene but not documented"
        for key in model.model_fields:
            assert f"| `{key}` |" in doc


# --- analytic geometry ---------------------------------------------------------------------
def test_body_distance_notched_beam():
    geo = sc.NotchedBeam(type="notched_beam", length=0.42, depth=0.1, width=0.1, notch_depth=0.05, notch_width=0.002)
    # a point in the middle of the slot is 1 mm (half the slot width) outside the solid
    assert sc.body_distance(geo, [0.0, 0.0, 0.02]) == pytest.approx(0.001)
    assert sc.body_distance(geo, [0.1, 0.0, 0.05]) < 0                     # inside the solid
    assert sc.body_distance(geo, [0.0, 0.0, 0.11]) == pytest.approx(0.01)  # 1 cm above the top
    assert sc.body_distance(geo, [0.0, 0.0, 0.06]) < 0                     # ligament above the tip


def _sampled_depth(cyl, lo, hi, n=41):
    g = [np.linspace(lo[i], hi[i], n) for i in range(3)]
    x = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 3)
    u = np.asarray(cyl.axis, float) / np.linalg.norm(cyl.axis)
    d = x - np.asarray(cyl.center)
    a = d @ u
    rho = np.linalg.norm(d - np.outer(a, u), axis=1)
    return float(np.max(np.minimum(cyl.radius - rho, cyl.length / 2 - np.abs(a))))


def test_cylinder_penetration_matches_sampling():
    # random cylinders against a box: the analytic depth is a maximum over the box, so it is at least
    # the best sampled depth, and exceeds it by no more than the sampling gap (diagonal of a grid cell)
    rng = np.random.default_rng(1)
    lo, hi = np.array([-0.1, -0.05, 0.0]), np.array([0.1, 0.05, 0.1])
    cell = np.linalg.norm((hi - lo) / 40)
    for _ in range(25):
        cyl = sc.Cylinder(type="cylinder", center=list(rng.uniform(-0.15, 0.15, 3)), axis=list(rng.normal(size=3)),
                          radius=float(rng.uniform(0.005, 0.05)), length=float(rng.uniform(0.01, 0.2)))
        analytic = sc._cylinder_penetration(cyl, lo, hi)
        sampled = _sampled_depth(cyl, lo, hi)
        if sampled > 0:
            assert analytic >= sampled - 1e-9
            assert analytic <= sampled + cell
        else:
            assert analytic <= cell


def test_touching_is_allowed_overlap_is_not():
    ok = scene_from_mapping(DROP_WEIGHT)          # hammer and supports touch the beam exactly
    assert set(ok.rigid) == {"hammer", "support_left", "support_right"}
    for z, allowed in [(0.125 + 1e-6, True), (0.125 - 1e-10, True), (0.125 - 1e-6, False)]:
        data = json.loads(json.dumps(DROP_WEIGHT))
        data["rigid"]["hammer"]["shape"]["center"] = [0, 0, z]
        if allowed:
            scene_from_mapping(data)
        else:
            with pytest.raises(sc.SceneError, match="rigid.hammer: overlaps body 'beam'"):
                scene_from_mapping(data)


def test_plane_overlap():
    data = {**MINIMAL, "rigid": {"floor": {"shape": {"type": "plane", "point": [0, 0, 0], "normal": [0, 0, 1]}}}}
    scene_from_mapping(data)                        # the box rests on the plane
    data["rigid"]["floor"]["shape"]["point"] = [0, 0, 0.001]
    with pytest.raises(sc.SceneError, match=r"rigid.floor: overlaps body 'b' by 0.001 m"):
        scene_from_mapping(data)
    data["rigid"]["floor"]["shape"]["normal"] = [0, 0, -1]   # solid above z = 0.001: the box is inside it
    with pytest.raises(sc.SceneError, match="overlaps"):
        scene_from_mapping(data)


# --- size estimates ------------------------------------------------------------------------
def test_estimate_sizes_box_is_exact():
    s = scene_from_mapping(MINIMAL)
    sizes = estimate_sizes(s)
    d = discretise(s.bodies["b"])
    # lattice counts are exact, not estimates
    assert sizes["n_nodes"] == d.n_nodes and sizes["n_points"] == d.n_points
    c = math.sqrt(1.0e9 * 0.75 / (1000.0 * 1.25 * 0.5))   # P-wave speed for nu = 0.25
    assert sizes["time_step"] == pytest.approx(0.3 * 0.01 / c, rel=1e-12)
    assert sizes["n_steps"] == math.ceil(1e-4 / sizes["time_step"])
    assert sizes["runtime_s"] == pytest.approx(d.n_points * sizes["n_steps"] * sc.SECONDS_PER_POINT_STEP)
    assert sizes["memory_bytes"] > d.n_points * 40 * 36


def test_estimate_sizes_beam_scales_with_h():
    coarse = estimate_sizes(scene_from_mapping(DROP_WEIGHT, ["bodies.beam.mesh.h_far=0.012"]))
    fine = estimate_sizes(scene_from_mapping(DROP_WEIGHT, ["bodies.beam.mesh.h=0.006", "bodies.beam.mesh.h_far=0.006"]))
    # uniform spacing halved: the volume term grows 8x, the surface term 4x, so between 4x and 8x
    assert 4.0 < fine["n_nodes"] / coarse["n_nodes"] < 8.0
    assert 4.0 < fine["n_points"] / coarse["n_points"] < 8.0
    assert fine["time_step"] == pytest.approx(coarse["time_step"] / 2)


@pytest.mark.parametrize("h, h_far, refine, nodes, points", [(0.002, 0.016, 0.003, 16301, 77656),
                                                             (0.008, 0.020, 0.020, 2202, 8889)])
def test_estimate_sizes_beam_near_mesher_counts(h, h_far, refine, nodes, points):
    # counts of real gmsh meshes from docs/mesh.md; the fit reproduces its five meshes within 4 %,
    # so 10 % catches a broken integral (a wrong power of h is off by a factor of ten or more)
    s = scene_from_mapping(DROP_WEIGHT, [f"bodies.beam.mesh.h={h}", f"bodies.beam.mesh.h_far={h_far}",
                                         f"bodies.beam.mesh.refine_halfwidth={refine}"])
    sizes = estimate_sizes(s)
    assert sizes["n_nodes"] == pytest.approx(nodes, rel=0.10)
    assert sizes["n_points"] == pytest.approx(points, rel=0.10)


def test_every_scene_file_in_experiments_loads():
    paths = sorted((REPO / "experiments" / "scenes").glob("*.yaml"))
    assert any(p.name == "bar_impact.yaml" for p in paths)
    for path in paths:
        s = load_scene(path)
        assert estimate_sizes(s)["n_points"] > 0
