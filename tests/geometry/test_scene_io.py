"""Scene files (own JSON, MoveIt YAML incl. the 700 MotionBenchMaker UR5 problems) and point-cloud files."""

from __future__ import annotations

import copy
import json
import math
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from brrt.errors import BrrtInputError
from brrt.geometry import scene_io
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Sphere
from brrt.geometry.scene_io import (
    load_scene,
    moveit_scene_from_dict,
    read_moveit_request,
    read_moveit_scene,
    read_point_cloud,
    save_scene,
    write_moveit_scene,
    write_point_cloud,
)

REPO = Path(__file__).resolve().parents[2]
MBM_CANDIDATES = [
    Path(os.environ["BRRT_MBM_UR5"]) if os.environ.get("BRRT_MBM_UR5") else None,
    REPO / "shared" / "benchmarks" / "mbm_ur5" / "problems.tar.bz2",
    REPO.parent / "shared" / "benchmarks" / "mbm_ur5" / "problems.tar.bz2",
]
MBM_FAMILIES = [
    "bookshelf_small",
    "bookshelf_tall",
    "bookshelf_thin",
    "box",
    "cage",
    "table_pick",
    "table_under_pick",
]


# --------------------------------------------------------------------------------------------------------------
# fixtures


@pytest.fixture(scope="session")
def mbm_dir(tmp_path_factory) -> Path:
    """The MotionBenchMaker UR5 problems, extracted once per session."""
    tarball = next((p for p in MBM_CANDIDATES if p is not None and p.is_file()), None)
    if tarball is None:
        tried = ", ".join(str(p) for p in MBM_CANDIDATES if p is not None)
        env = "BRRT_MBM_UR5 is the first" if os.environ.get("BRRT_MBM_UR5") else "BRRT_MBM_UR5 is not set"
        pytest.skip(f"MBM UR5 problems missing: no file at {tried} ({env}; set it to the problems.tar.bz2)")
    out = tmp_path_factory.mktemp("mbm")
    with tarfile.open(tarball, "r:bz2") as tar:
        tar.extractall(out, filter="data")
    return out / "problems"


@pytest.fixture(scope="session")
def mbm_sample() -> Path:
    """Three of those problems, committed (tests/fixtures/mbm_ur5/NOTICE.md): the known-value tests run everywhere."""
    return REPO / "tests" / "fixtures" / "mbm_ur5"


def test_the_committed_sample_is_the_benchmarks_own(mbm_sample, mbm_dir):
    files = sorted(mbm_sample.glob("*_ur5/*.yaml"))
    assert len(files) == 3
    for f in files:
        assert f.read_bytes() == (mbm_dir / f.relative_to(mbm_sample)).read_bytes(), f


def _random_pose(rng: np.random.Generator) -> Pose:
    return Pose(tuple(rng.uniform(-1, 1, 3)), tuple(rng.normal(size=4)))


TETRA_V = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 0.1]]
TETRA_F = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]


@pytest.fixture
def every_shape_scene() -> Scene:
    rng = np.random.default_rng(7)
    return Scene(
        (
            Obstacle("box", Box((0.1, 0.2, 0.30000000000000004)), _random_pose(rng)),
            Obstacle("cyl", Cylinder(radius=0.05, height=0.4), _random_pose(rng)),
            Obstacle("ball", Sphere(radius=1 / 3), _random_pose(rng)),
            Obstacle("pill", Capsule(radius=0.07, height=0.2), _random_pose(rng)),
            Obstacle("tet", Mesh(TETRA_V, TETRA_F), _random_pose(rng)),
            Obstacle("plain", Box((1.0, 1.0, 1.0))),
        ),
        name="all-shapes",
        metadata={
            "family": "narrow_circular",
            "seed": np.int64(3),
            "passage": np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]),
            "width": np.float32(0.25),
            "tags": ("a", "b"),
            "nested": {"ok": True, "none": None},
        },
    )


# --------------------------------------------------------------------------------------------------------------
# own JSON format


def test_own_format_round_trip_every_shape(tmp_path, every_shape_scene):
    path = tmp_path / "s.json"
    save_scene(every_shape_scene, path)
    back = load_scene(path)
    assert back == every_shape_scene  # exact: names, shapes, poses bit for bit
    assert [o.shape.type for o in back.obstacles] == ["box", "cylinder", "sphere", "capsule", "mesh", "box"]
    assert back.name == "all-shapes"
    assert back.metadata["passage"] == [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]
    assert back.metadata["seed"] == 3 and isinstance(back.metadata["seed"], int)
    assert back.metadata["width"] == 0.25 and back.metadata["tags"] == ["a", "b"]
    assert back.metadata["nested"] == {"ok": True, "none": None}
    np.testing.assert_array_equal(back.obstacles[4].shape.faces, TETRA_F)


def test_own_format_is_byte_deterministic(tmp_path, every_shape_scene):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    save_scene(every_shape_scene, a)
    save_scene(load_scene(a), b)  # re-save of what was read
    data = a.read_bytes()
    assert data == b.read_bytes()
    assert data.endswith(b"}\n") and not data.endswith(b"\n\n")
    doc = json.loads(data)
    assert doc["format"] == "brrt-scene" and doc["version"] == 1
    assert data.decode() == json.dumps(doc, sort_keys=True, indent=2) + "\n"  # sorted keys, repr floats
    box = doc["obstacles"][0]
    assert box["size"] == [0.1, 0.2, 0.30000000000000004] and set(box) == {
        "name", "type", "size", "position", "orientation"}  # fmt: skip
    assert doc["obstacles"][1]["radius"] == 0.05 and doc["obstacles"][1]["height"] == 0.4
    assert doc["obstacles"][4]["vertices"] == TETRA_V and doc["obstacles"][4]["faces"] == TETRA_F


def test_save_is_atomic(tmp_path, every_shape_scene, monkeypatch):
    path = tmp_path / "s.json"
    save_scene(Scene(name="old"), path)
    old = path.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(scene_io.os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_scene(every_shape_scene, path)
    assert path.read_bytes() == old, "a failed write leaves the old file untouched"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"], "no temporary file left behind"
    monkeypatch.undo()
    save_scene(every_shape_scene, path)
    assert load_scene(path) == every_shape_scene
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_metadata_that_cannot_be_stored_is_rejected(tmp_path):
    with pytest.raises(BrrtInputError, match="non-finite"):
        save_scene(Scene(metadata={"x": float("nan")}), tmp_path / "s.json")
    with pytest.raises(BrrtInputError, match="metadata.obj"):
        save_scene(Scene(metadata={"obj": object()}), tmp_path / "s.json")
    assert not (tmp_path / "s.json").exists()


GOOD_BOX = {"name": "b", "type": "box", "size": [1, 2, 3], "position": [0, 0, 0], "orientation": [0, 0, 0, 1]}


def _own_doc(*obstacles):
    return {"format": "brrt-scene", "version": 1, "name": "t", "metadata": {}, "obstacles": list(obstacles)}


@pytest.mark.parametrize(
    "doc, needle",
    [
        (_own_doc({**GOOD_BOX, "type": "torus"}), "torus"),
        (_own_doc({k: v for k, v in GOOD_BOX.items() if k != "size"}), "'size'"),
        (_own_doc({k: v for k, v in GOOD_BOX.items() if k != "name"}), "'name'"),
        (_own_doc({**GOOD_BOX, "size": [1, -2, 3]}), "box size"),
        (_own_doc({**GOOD_BOX, "size": [1, 2]}), "size"),
        (_own_doc({**GOOD_BOX, "size": "big"}), "size"),
        (_own_doc({**GOOD_BOX, "position": [0, "x", 0]}), "position"),
        (_own_doc({**GOOD_BOX, "orientation": [0, 0, 0, 0]}), "zero quaternion"),
        (_own_doc({**GOOD_BOX, "raduis": 1}), "raduis"),
        (_own_doc({"name": "s", "type": "sphere", "radius": True}), "radius"),
        (_own_doc({"name": "m", "type": "mesh", "vertices": TETRA_V, "faces": [[0, 1, 9]]}), "out of range"),
        (_own_doc({"name": "m", "type": "mesh", "vertices": TETRA_V, "faces": [[0, 1.5, 2]]}), "integer"),
        (_own_doc(GOOD_BOX, GOOD_BOX), "duplicate"),
        ({**_own_doc(), "format": "other"}, "format"),
        ({**_own_doc(), "version": 2}, "version"),
        ({**_own_doc(), "extra": 1}, "extra"),
        ({**_own_doc(), "obstacles": {}}, "obstacles"),
        ([1, 2], "mapping"),
    ],
)
def test_malformed_own_format(tmp_path, doc, needle):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(BrrtInputError) as err:
        load_scene(path)
    msg = str(err.value)
    assert msg.startswith(str(path)) and needle in msg


def test_own_format_nan_and_syntax_errors(tmp_path):
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(_own_doc({**GOOD_BOX, "size": [1, float("nan"), 3]})))  # writes NaN
    with pytest.raises(BrrtInputError, match="non-finite") as err:
        load_scene(path)
    assert str(err.value) == f"{path}: obstacles[0].size[1]: non-finite number NaN is not allowed"
    path.write_text(json.dumps({**_own_doc(), "metadata": {"scale": [1.0, float("-inf")]}}))
    with pytest.raises(BrrtInputError, match=r": metadata.scale\[1\]: non-finite number -Infinity is not allowed$"):
        load_scene(path)
    path.write_text(json.dumps({**_own_doc(GOOD_BOX), "name": "NaN"}))  # a string, not the constant
    assert load_scene(path).name == "NaN"
    path = tmp_path / "broken.json"
    path.write_text('{"format": "brrt-scene", ')
    with pytest.raises(BrrtInputError, match="JSON syntax error") as err:
        load_scene(path)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize("name", ["missing.json", "missing.yaml", "missing.yml"])
def test_missing_scene_file(tmp_path, name):
    with pytest.raises(BrrtInputError, match="does not exist") as err:
        load_scene(tmp_path / name)
    assert str(err.value).startswith(str(tmp_path / name))


def test_unknown_scene_suffix(tmp_path):
    with pytest.raises(BrrtInputError, match=r"\.txt"):
        load_scene(tmp_path / "scene.txt")
    with pytest.raises(BrrtInputError, match=r"\.xml"):
        save_scene(Scene(), tmp_path / "scene.xml")


# --------------------------------------------------------------------------------------------------------------
# MoveIt YAML


def test_moveit_round_trip_is_exact(tmp_path, every_shape_scene):
    scene = Scene(tuple(o for o in every_shape_scene.obstacles if o.shape.type != "capsule"), name="rt")
    path = tmp_path / "s.yaml"
    write_moveit_scene(scene, path)
    back = read_moveit_scene(path)
    assert back == scene
    assert back.metadata["source_format"] == "moveit"
    first = path.read_bytes()
    write_moveit_scene(back, path)
    assert path.read_bytes() == first, "deterministic"
    doc = yaml.safe_load(first)
    objs = {o["id"]: o for o in doc["world"]["collision_objects"]}
    assert objs["cyl"]["primitives"] == [{"type": "cylinder", "dimensions": [0.4, 0.05]}]  # [height, radius]
    assert objs["tet"]["meshes"][0]["triangles"] == TETRA_F
    assert load_scene(path) == scene  # dispatch by suffix


def test_moveit_capsule_becomes_cylinder_and_two_spheres(tmp_path):
    pose = Pose((1.0, 2.0, 3.0), (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)))  # 90 deg about x
    scene = Scene((Obstacle("pill", Capsule(radius=0.1, height=0.6), pose),))
    path = tmp_path / "c.yml"
    save_scene(scene, path)
    back = load_scene(path)
    assert [o.name for o in back.obstacles] == ["pill", "pill/1", "pill/2"]
    assert back.obstacles[0].shape == Cylinder(radius=0.1, height=0.6)
    assert back.obstacles[1].shape == back.obstacles[2].shape == Sphere(0.1)
    # local z maps to -y under a +90 deg rotation about x, so the caps sit at y = 2 -/+ 0.3
    np.testing.assert_allclose(back.obstacles[0].center, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(back.obstacles[1].center, [1.0, 1.7, 3.0], atol=1e-12)
    np.testing.assert_allclose(back.obstacles[2].center, [1.0, 2.3, 3.0], atol=1e-12)


def test_moveit_variants_dict_poses_int_types_object_pose_and_multi_primitive(tmp_path):
    doc = {
        "name": "",
        "unknown_top_level_key": {"ignored": True},
        "world": {
            "collision_objects": [
                {
                    "id": "shelf",
                    "header": {"frame_id": "world"},
                    "pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.0},
                             "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(math.pi / 4),
                                             "w": math.cos(math.pi / 4)}},
                    "primitives": [{"type": 1, "dimensions": [0.1, 0.2, 0.3]},
                                   {"type": "SPHERE", "dimensions": ["0.05"]}],
                    "primitive_poses": [{"position": [0.5, 0.0, 0.0], "orientation": [0, 0, 0, 1]},
                                        {"position": [0.0, 0.0, 1.0], "orientation": [0, 0, 0, 1]}],
                    "meshes": [{"vertices": [{"x": v[0], "y": v[1], "z": v[2]} for v in TETRA_V],
                                "triangles": [{"vertex_indices": f} for f in TETRA_F]}],
                    "mesh_poses": [{"position": [0, 0, 0], "orientation": [0, 0, 0, 1]}],
                }
            ]
        },
    }  # fmt: skip
    path = tmp_path / "variant.yaml"
    path.write_text(yaml.safe_dump(doc))
    scene = read_moveit_scene(path)
    assert scene.name == "variant"  # empty name -> file stem
    assert [o.name for o in scene.obstacles] == ["shelf", "shelf/1", "shelf/2"]
    assert [o.shape.type for o in scene.obstacles] == ["box", "sphere", "mesh"]
    # object pose (x = 1, yaw 90 deg) composed with the primitive pose (0.5, 0, 0): box centre at (1, 0.5, 0)
    np.testing.assert_allclose(scene.obstacles[0].center, [1.0, 0.5, 0.0], atol=1e-12)
    q = doc["world"]["collision_objects"][0]["pose"]["orientation"]
    np.testing.assert_allclose(scene.obstacles[0].pose.orientation, [q["x"], q["y"], q["z"], q["w"]], atol=1e-12)
    np.testing.assert_allclose(scene.obstacles[1].center, [1.0, 0.0, 1.0], atol=1e-12)
    assert scene.obstacles[1].shape.radius == 0.05


def _moveit_text(prim: str, pose: str = "position: [0, 0, 0]\n          orientation: [0, 0, 0, 1]") -> str:
    return f"""world:
  collision_objects:
    - id: thing
      primitives:
        - {prim}
      primitive_poses:
        - {pose}
"""


def test_an_add_operation_in_any_spelling_or_none_reads(tmp_path):
    path = tmp_path / "ops.yaml"
    for op in ("", "0", "Add", "ADD", "null"):
        path.write_text(_moveit_text("{type: box, dimensions: [1, 1, 1]}") + (f"      operation: {op}\n" if op else ""))
        assert [o.name for o in load_scene(path).obstacles] == ["thing"], op


@pytest.mark.parametrize(
    "text, needle",
    [
        (_moveit_text("{type: torus, dimensions: [1]}"), "torus"),
        (_moveit_text("{type: cone, dimensions: [1, 0.5]}"), "cone"),
        (_moveit_text("{type: 7, dimensions: [1]}"), "unknown primitive type"),
        (_moveit_text("{type: box}"), "'dimensions'"),
        (_moveit_text("{type: box, dimensions: [1, 2]}"), "dimensions"),
        (_moveit_text("{type: box, dimensions: [1, .nan, 2]}"), "non-finite"),
        (_moveit_text("{type: sphere, dimensions: [.inf]}"), "non-finite"),
        (_moveit_text("{type: box, dimensions: [1, -2, 2]}"), "box size"),
        (_moveit_text("{type: cylinder, dimensions: [1, 0]}"), "cylinder radius"),
        (_moveit_text("{type: box, dimensions: [1, 2, abc]}"), "dimensions[2]"),
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}", "position: [0, 0, .nan]\n          orientation: [0, 0, 0, 1]"), "position"),  # noqa: E501
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}", "position: [0, 0, 0]"), "'orientation'"),
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}", "{}").replace("        - {}\n", ""), "primitive_poses"),
        ("world:\n  collision_objects:\n    - primitives: []\n", "'id'"),
        ("world:\n  collision_objects:\n    - id: empty\n", "no primitives"),
        ("world:\n  collision_objects:\n    - id: p\n      planes: [{coef: [0, 0, 1, 0]}]\n      plane_poses: []\n",
         "planes"),
        ("world:\n  collision_objects: {a: 1}\n", "collision_objects"),
        ("name: x\n", "'world'"),
        ("- just\n- a list\n", "mapping"),
        ("", "empty (expected a MoveIt planning scene with a 'world' mapping)"),
        ("# only a comment\n", "empty (expected a MoveIt planning scene"),
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}") + "      operation: 1\n",
         "object 'thing': operation 1 is not ADD (0): brrt reads whole scenes"),
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}") + "      operation: remove\n", "operation 'remove'"),
        (_moveit_text("{type: box, dimensions: [1, 1, 1]}") + "      operation: true\n", "operation True"),
        ("world: {collision_objects: [ {id: a, primitives: [}\n", "YAML syntax error"),
        ("world:\n  collision_objects:\n  - id: a\n\tprimitives: []\n", "YAML syntax error"),
    ],
)
def test_malformed_moveit_scene(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(BrrtInputError) as err:
        load_scene(path)
    msg = str(err.value)
    assert msg.startswith(str(path)), msg
    assert needle in msg, msg


def test_unknown_primitive_message_names_file_and_object(tmp_path):
    path = tmp_path / "scene0042.yaml"
    path.write_text(_moveit_text("{type: torus, dimensions: [1]}"))
    with pytest.raises(BrrtInputError, match=r"scene0042\.yaml: object 'thing'.*torus"):
        read_moveit_scene(path)


def test_random_corruptions_only_raise_brrt_input_error(mbm_sample):
    """Mutate a real MBM scene many ways: the reader either succeeds or raises BrrtInputError, nothing else."""
    base = {"world": yaml.safe_load((mbm_sample / "table_pick_ur5" / "scene0100.yaml").read_text())["world"]}
    rng = np.random.default_rng(0)
    junk = [None, "x", -1.0, float("nan"), [], {}, [1, 2], True, {"x": 1}]
    errors = 0
    for _ in range(300):
        doc = copy.deepcopy(base)
        obj = doc["world"]["collision_objects"][rng.integers(len(doc["world"]["collision_objects"]))]
        target = [obj, obj["primitives"][0], obj["primitive_poses"][0], obj["pose"]][rng.integers(4)]
        key = list(target)[rng.integers(len(target))]
        if rng.random() < 0.3:
            del target[key]
        else:
            target[key] = junk[rng.integers(len(junk))]
        try:
            moveit_scene_from_dict(doc, "mutant.yaml")
        except BrrtInputError as exc:
            assert str(exc).startswith("mutant.yaml")
            errors += 1
    assert errors > 200  # nearly every corruption is caught


# --------------------------------------------------------------------------------------------------------------
# the MotionBenchMaker UR5 problems


def test_read_all_mbm_scenes(mbm_dir):
    files = sorted(mbm_dir.glob("*_ur5/scene*.yaml"))
    assert len(files) == 700
    assert sorted({f.parent.name for f in files}) == [f"{fam}_ur5" for fam in MBM_FAMILIES]
    n_obstacles, kinds = 0, {}
    for f in files:
        scene = load_scene(f)
        assert len(scene) >= 1, f
        assert scene.name == f.stem
        for o in scene.obstacles:
            assert np.all(np.isfinite(o.pose.matrix)), (f, o.name)
            assert 0 < o.shape.bounding_radius() < 3.0, (f, o.name)
            assert np.linalg.norm(o.center) < 5.0, (f, o.name)
            kinds[o.shape.type] = kinds.get(o.shape.type, 0) + 1
        n_obstacles += len(scene)
    assert n_obstacles == 8200
    assert kinds == {"box": 5500, "cylinder": 2700}


def test_known_values_box_scene0001(mbm_sample):
    scene = read_moveit_scene(mbm_sample / "box_ur5" / "scene0001.yaml")
    assert [o.name for o in scene.obstacles] == [
        "Can1", "base", "side_back", "side_cap", "side_front", "side_left", "side_right"]  # fmt: skip
    can = scene.obstacles[0]
    assert can.shape == Cylinder(radius=0.03, height=0.14)  # dimensions [height, radius] = [0.14, 0.03]
    assert can.pose.position == (0.3486629474786682, 0.6295248625733805, 0.4546793402225405)
    assert can.pose.orientation == (0.0, 0.0, 0.4169084736582255, 0.908948471912445)
    side_cap = scene.obstacles[3]
    assert side_cap.shape == Box((0.7, 0.7, 0.04))
    assert side_cap.pose.orientation == (-0.1596388336960014, 0.3480463533701618, 0.3851338964363065,
                                         0.8396731867207035)  # fmt: skip
    assert scene.metadata["robot_model_name"] == "ur5_robotiq85"


def test_known_values_table_pick_object_pose_is_composed(mbm_sample):
    """table_top: pose (0.0902, -0.0253, 0.1307) yaw theta, primitive at (1.05, 0, 0.7) in the object frame."""
    scene = read_moveit_scene(mbm_sample / "table_pick_ur5" / "scene0100.yaml")
    top = {o.name: o for o in scene.obstacles}["table_top"]
    assert top.shape == Box((1.2, 2.0, 0.04))
    theta = 2 * math.atan2(0.7803848274440454, 0.6252995450942913)
    expected = [0.09017878317045158 + 1.05 * math.cos(theta), -0.02529051641404305 + 1.05 * math.sin(theta),
                0.1306894628537279 + 0.7]  # fmt: skip
    np.testing.assert_allclose(top.center, expected, atol=1e-12)
    np.testing.assert_allclose(top.pose.orientation, [0, 0, 0.7803848274440454, 0.6252995450942913], atol=1e-12)
    # the legs reach down to the object frame's origin height (0.35 - 0.7 / 2 above it)
    legs = [o for o in scene.obstacles if o.name.startswith("table_leg")]
    assert len(legs) == 4
    for leg in legs:
        assert leg.center[2] - 0.35 == pytest.approx(0.1306894628537279)


def test_mbm_scenes_round_trip_through_both_formats(mbm_dir, tmp_path):
    for fam in MBM_FAMILIES:
        for k in (1, 57):
            scene = read_moveit_scene(mbm_dir / f"{fam}_ur5" / f"scene{k:04d}.yaml")
            write_moveit_scene(scene, tmp_path / "x.yaml")
            assert read_moveit_scene(tmp_path / "x.yaml") == scene
            save_scene(scene, tmp_path / "x.json")
            assert load_scene(tmp_path / "x.json") == scene


def test_read_all_mbm_requests(mbm_dir):
    files = sorted(mbm_dir.glob("*_ur5/request*.yaml"))
    assert len(files) == 700
    names = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
             "wrist_3_joint"]  # fmt: skip
    for f in files:
        req = read_moveit_request(f)
        assert req["joint_names"] == names
        for key in ("start_joints", "goal_joints"):
            q = req[key]
            assert q.shape == (6,) and q.dtype == np.float64 and np.all(np.isfinite(q)), f
            assert np.all(np.abs(q) <= 2 * math.pi + 1e-9), f


def test_known_values_box_request0001(mbm_sample):
    req = read_moveit_request(mbm_sample / "box_ur5" / "request0001.yaml")
    np.testing.assert_array_equal(req["start_joints"], [1.57, -1.5707, 0, -1.5707, -1.57, 3.14])
    np.testing.assert_array_equal(
        req["goal_joints"],
        [-0.5967475061264721, -0.7665678720674942, 1.373208815745217, -2.184912337240673, -1.563569777871108,
         0.1145459363691259],
    )  # fmt: skip


@pytest.mark.parametrize(
    "text, needle",
    [
        ("goal_constraints: []\n", "'start_state'"),
        ("start_state:\n  joint_state:\n    name: [a, b]\n    position: [0, 0]\ngoal_constraints: []\n",
         "at least 6"),
        ("start_state:\n  joint_state:\n    name: [a, b, c, d, e, f]\n    position: [0, 0, 0]\n", "position"),
        ("start_state:\n  joint_state:\n    name: [a, b, c, d, e, f]\n    position: [0, 0, 0, 0, 0, 0]\n"
         "goal_constraints: []\n", "empty"),
        ("start_state:\n  joint_state:\n    name: [a, b, c, d, e, f]\n    position: [0, 0, 0, 0, 0, 0]\n"
         "goal_constraints:\n  - joint_constraints:\n      - {joint_name: a, position: 1}\n", "['b', 'c'"),
        ("start_state:\n  joint_state:\n    name: [a, b, c, d, e, f]\n    position: [0, 0, 0, 0, 0, .nan]\n"
         "goal_constraints: []\n", "non-finite"),
        ("start_state: [\n", "YAML syntax error"),
    ],
)
def test_malformed_request(tmp_path, text, needle):
    path = tmp_path / "request0001.yaml"
    path.write_text(text)
    with pytest.raises(BrrtInputError) as err:
        read_moveit_request(path)
    assert str(err.value).startswith(str(path)) and needle in str(err.value), str(err.value)
    with pytest.raises(BrrtInputError, match="does not exist"):
        read_moveit_request(tmp_path / "nope.yaml")


# --------------------------------------------------------------------------------------------------------------
# point clouds


@pytest.fixture
def cloud():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(500, 3)) * [1.0, 2.0, 0.5] + [0.3, 0.0, 1.0]
    colors = rng.integers(0, 256, size=(500, 3)) / 255.0
    return points, colors


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
@pytest.mark.parametrize("with_colors", [True, False])
def test_point_cloud_round_trip(tmp_path, cloud, suffix, with_colors):
    points, colors = cloud
    path = tmp_path / f"c{suffix}"
    write_point_cloud(path, points, colors if with_colors else None)
    p, c = read_point_cloud(path)
    assert p.dtype == np.float64 and p.shape == points.shape
    if suffix == ".ply":
        np.testing.assert_array_equal(p, points)  # float64 on disk
    else:
        np.testing.assert_array_equal(p, points.astype(np.float32))  # PCD stores float32
    if with_colors:
        assert c is not None and c.dtype == np.float64
        np.testing.assert_allclose(c, colors, atol=1e-12)
    else:
        assert c is None
    first = path.read_bytes()
    write_point_cloud(path, points, colors if with_colors else None)
    assert path.read_bytes() == first, "byte-deterministic"
    assert sorted(x.name for x in tmp_path.iterdir()) == [path.name]


def test_point_cloud_colors_are_quantised_to_8_bit(tmp_path):
    path = tmp_path / "q.ply"
    write_point_cloud(path, np.zeros((2, 3)), np.array([[0.1, 0.5, 0.9], [1.0, 0.0, 0.333]]))
    _, c = read_point_cloud(path)
    np.testing.assert_allclose(c * 255, [[26, 128, 230], [255, 0, 85]], atol=1e-9)


def test_reads_clouds_written_by_open3d(tmp_path, cloud):
    import open3d as o3d

    points, colors = cloud
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.colors = o3d.utility.Vector3dVector(colors)
    for name in ("o.ply", "o.pcd"):
        o3d.io.write_point_cloud(str(tmp_path / name), pc, write_ascii=name.endswith(".pcd"))
        p, c = read_point_cloud(tmp_path / name)
        np.testing.assert_allclose(p, points, atol=1e-5)
        np.testing.assert_allclose(c, colors, atol=1 / 255)


def test_reads_ascii_clouds_that_hold_what_their_header_declares(tmp_path):
    pts = np.array([[0.1, -0.2, 0.3], [1.5, 2.0, -0.25]])
    body = "".join(f"{x} {y} {z}\n" for x, y, z in pts)
    ply = tmp_path / "a.ply"
    ply.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                   "property float z\nend_header\n" + body)  # fmt: skip
    pcd = tmp_path / "a.pcd"
    pcd.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
                   "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n" + body)  # fmt: skip
    for path in (ply, pcd):
        np.testing.assert_allclose(read_point_cloud(path)[0], pts, atol=1e-6)


_ASCII_PLY = ("ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
              "end_header\n")
_PCD = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n")


def test_a_nan_outside_the_coordinates_reads_as_it_did(tmp_path):
    """PCL writes NaN normals and curvature: a cloud that holds them reads, its points as they are."""
    ply = tmp_path / "normals.ply"
    ply.write_text(_ASCII_PLY.format(n=2).replace("end_header", "property float nx\nproperty float ny\n"
                                                  "property float nz\nend_header")
                   + "0 0 0 nan nan nan\n1 1 1 0 0 1\n")  # fmt: skip
    pcd = tmp_path / "curvature.pcd"
    pcd.write_text(_PCD.format(n=2, kind="ascii").replace("FIELDS x y z", "FIELDS x y z curvature")
                   .replace("SIZE 4 4 4", "SIZE 4 4 4 4").replace("TYPE F F F", "TYPE F F F F")
                   .replace("COUNT 1 1 1", "COUNT 1 1 1 1") + "0 0 0 nan\n1 1 1 0.5\n")  # fmt: skip
    for path in (ply, pcd):
        np.testing.assert_allclose(read_point_cloud(path)[0], [[0, 0, 0], [1, 1, 1]], atol=1e-6)


@pytest.mark.parametrize("name,content,needle", [
    ("short.ply", _ASCII_PLY.format(n=4) + "0 0 0\n1 1 1\n", "declares 4 points, the file holds 2 rows"),
    ("junk.ply", _ASCII_PLY.format(n=2) + "0 0 0\n1 abc 1\n", "not a number"),
    ("ragged.ply", _ASCII_PLY.format(n=2) + "0 0 0\n1 1\n", "point 1 has 2 values, the header declares 3"),
    ("short.pcd", _PCD.format(n=5, kind="ascii") + "0 0 0\n1 1 1\n", "declares 5 points, the file holds 2 rows"),
    ("junk.pcd", _PCD.format(n=1, kind="ascii") + "0 x 0\n", "not a number"),
    # open3d keeps the first POINTS / element-count rows and drops the rest without a word
    ("long.pcd", _PCD.format(n=2, kind="ascii") + "0 0 0\n1 1 1\n2 2 2\n", "declares 2 points, the file holds 3"),
    ("long.ply", _ASCII_PLY.format(n=2) + "0 0 0\n1 1 1\n2 2 2\n3 3 3\n", "declares 2 points, the file holds 4"),
    # RPly stops at an inf and leaves the rest of the points zeros; a missing coordinate is uninitialised memory
    ("inf.ply", _ASCII_PLY.format(n=3) + "0 0 0\n1 inf 1\n2 2 2\n", "point 1 property 'y' is infinite"),
    ("infn.ply", _ASCII_PLY.format(n=3).replace("end_header", "property float nx\nend_header")
     + "0 0 0 1\n1 1 1 -inf\n2 2 2 0\n", "point 1 property 'nx' is infinite"),
    ("nan.ply", _ASCII_PLY.format(n=2) + "0 0 0\n1 1 nan\n", "non-finite point coordinates"),
    ("nan.pcd", _PCD.format(n=2, kind="ascii") + "0 0 0\n1 nan 1\n", "non-finite point coordinates"),
    ("noz.ply", _ASCII_PLY.format(n=2).replace("property float z\n", "") + "0 0\n1 1\n",
     "PLY vertex element has no 'z' property"),
])
def test_short_or_garbled_ascii_clouds_are_refused(tmp_path, name, content, needle):
    """open3d reads these as zeros or uninitialised memory, with only a warning (RPly: Unexpected end of file)."""
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(BrrtInputError, match=needle):
        read_point_cloud(path)


def test_an_ascii_ply_with_faces_after_its_vertices_is_read(tmp_path):
    path = tmp_path / "mesh.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                    "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")  # fmt: skip
    np.testing.assert_allclose(read_point_cloud(path)[0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]], atol=1e-6)


def test_a_truncated_binary_pcd_is_refused(tmp_path):
    path = tmp_path / "t.pcd"
    path.write_bytes(_PCD.format(n=10, kind="binary").encode() + np.ones((2, 3), "<f4").tobytes())
    with pytest.raises(BrrtInputError, match=r"truncated PCD file \(24 data bytes, header needs 120\)"):
        read_point_cloud(path)


@pytest.mark.parametrize("suffix", [".ply", ".pcd"])
def test_a_binary_cloud_is_checked_from_its_header_and_size_alone(tmp_path, monkeypatch, suffix):
    points = np.random.default_rng(0).uniform(-1, 1, (5000, 3))
    path = tmp_path / f"c{suffix}"
    write_point_cloud(path, points)
    monkeypatch.setattr(Path, "read_bytes", lambda self: pytest.fail(f"{self} read whole"))
    got, _ = read_point_cloud(path)  # open3d reads the body once; our checks read the header
    assert np.allclose(got, points, atol=1e-6)


def test_a_header_line_across_the_first_64_kib_is_read_whole(tmp_path):
    points = np.random.default_rng(1).uniform(-1, 1, (10, 3))
    head = _ply_header(10)
    pad = 65536 - len(head) + len(b"\n")  # "end_header" ends at byte 65536, and its newline is the next byte
    lines = [b"comment " + b"x" * 91 + b"\n"] * (pad // 100 - 1)  # short lines: open3d takes no long ones
    rest = pad - sum(map(len, lines))
    lines.append(b"comment " + b"x" * (rest - 9) + b"\n")
    head = head.replace(b"end_header", b"".join(lines) + b"end_header")
    assert head.find(b"end_header") + len(b"end_header") == 65536 == head.index(b"\n", head.find(b"end_header"))
    path = tmp_path / "long.ply"
    path.write_bytes(head + points.astype("<f8").tobytes())
    got, _ = read_point_cloud(path)
    assert np.allclose(got, points)


def test_a_ply_header_line_open3d_would_overflow_on_is_refused(tmp_path):
    path = tmp_path / "long_line.ply"
    path.write_bytes(_ply_header(2).replace(b"end_header", b"comment " + b"x" * 1100 + b"\nend_header")
                     + np.ones((2, 3), "<f8").tobytes())  # fmt: skip
    with pytest.raises(BrrtInputError, match="PLY header line 7 is 1108 bytes long, over the 1000"):
        read_point_cloud(path)  # open3d: "*** buffer overflow detected ***", the process aborted


def _ply_header(n: int) -> bytes:
    return (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {n}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    ).encode()


def test_point_cloud_errors(tmp_path, cloud):
    points, colors = cloud
    cases = []
    empty = tmp_path / "empty.ply"
    empty.write_bytes(_ply_header(0))
    cases.append((empty, "empty"))
    nan = tmp_path / "nan.ply"
    nan.write_bytes(_ply_header(2) + np.array([[0.0, 1.0, 2.0], [np.nan, 0.0, 0.0]], "<f8").tobytes())
    cases.append((nan, "non-finite"))
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\x01 not a ply")
    cases.append((garbage, "not a PLY"))
    garbage_pcd = tmp_path / "garbage.pcd"
    garbage_pcd.write_bytes(b"hello\n")
    cases.append((garbage_pcd, "not a PCD"))
    double_pcd = tmp_path / "double.pcd"
    double_pcd.write_bytes(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
        b"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA binary\n" + np.ones(3, "<f8").tobytes()
    )
    cases.append((double_pcd, "SIZE 8"))
    truncated = tmp_path / "truncated.ply"
    truncated.write_bytes(_ply_header(100) + np.ones(3, "<f8").tobytes())
    cases.append((truncated, "truncated"))
    cases.append((tmp_path / "missing.pcd", "does not exist"))
    cases.append((tmp_path / "cloud.xyz", ".xyz"))
    for path, needle in cases:
        with pytest.raises(BrrtInputError) as err:
            read_point_cloud(path)
        assert str(err.value).startswith(str(path)) and needle in str(err.value), (path, str(err.value))

    out = tmp_path / "out.ply"
    for bad_points, bad_colors, needle in [
        (np.zeros((0, 3)), None, "empty"),
        (np.zeros((4, 2)), None, "(N, 3)"),
        (np.array([[0.0, np.inf, 0.0]]), None, "non-finite"),
        (points, colors[:10], "colors must have shape"),
        (points, colors * 2, "[0, 1]"),
    ]:
        with pytest.raises(BrrtInputError) as err:
            write_point_cloud(out, bad_points, bad_colors)
        assert str(err.value).startswith(str(out)) and needle in str(err.value)
    with pytest.raises(BrrtInputError, match=r"\.xyz"):
        write_point_cloud(tmp_path / "c.xyz", points)
    assert not out.exists()


def test_scene_io_does_not_import_open3d():
    code = "import sys, brrt.geometry.scene_io, brrt.geometry.meshing; assert 'open3d' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
