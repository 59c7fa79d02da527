"""brrt.manifest: read_synth_json, the one reading of synth_scenes' JSON files, and read_manifest, the one check of
its manifest that label_expert, evaluate and the planning benchmark share."""

from __future__ import annotations

import json

import pytest

from brrt.errors import BrrtInputError
from brrt.manifest import read_manifest, read_problems, read_scene_grid, read_synth_json


def _write(d, doc):
    d.mkdir(parents=True, exist_ok=True)
    (d / "manifest.json").write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return d


def test_a_complete_manifest_is_returned_whole(tmp_path):
    doc = {"robot": {"name": "ur5", "tool_radius": 0.05}, "octree_resolution": 0.02, "grid": {"shape": [32] * 3}}
    d = _write(tmp_path / "s", doc)
    assert read_manifest(d, require=("octree_resolution", "grid"), tool_radius=0.05) == doc
    assert read_manifest(d) == doc  # nothing asked, nothing checked beyond a JSON object
    _write(d, {**doc, "robot": {"tool_radius": 1}})
    assert read_manifest(d, tool_radius=1.0)["robot"]["tool_radius"] == 1  # an integer radius is a number
    with pytest.raises(BrrtInputError, match="require is a sequence of key names, got the string 'grid'"):
        read_manifest(d, require="grid")  # not the keys 'g', 'r', 'i', 'd'


@pytest.mark.parametrize(
    "doc, kwargs, says",
    [
        (None, {}, "manifest.json: missing; run the synth_scenes stage first"),
        ("{not json", {}, "manifest.json: not valid JSON"),
        ("[1, 2]", {}, "manifest.json: expected a JSON object, got list"),
        ({"robot": {"tool_radius": 0.05}}, {"require": ("octree_resolution",)},
         "manifest.json: no octree_resolution (written by an older synth_scenes); re-run synth_scenes"),
        ({"octree_resolution": 0.02}, {"tool_radius": 0.05}, "manifest.json: no robot.tool_radius"),
        ({"robot": "ur5"}, {"tool_radius": 0.05}, "manifest.json: no robot.tool_radius"),
        ({"robot": {"tool_radius": 0.05}}, {"require": ("grid",)}, "manifest.json: no grid (written by an older"),
        ({"robot": {"tool_radius": "5 cm"}}, {"tool_radius": 0.05}, "robot.tool_radius is '5 cm', not a number"),
        ({"robot": {"tool_radius": True}}, {"tool_radius": 1.0}, "robot.tool_radius is True, not a number"),
        ({"robot": {"tool_radius": 0.06}}, {"tool_radius": 0.05},
         "config key 'robot.tool_radius' is 0.05 but "),
        ({"robot": {"tool_radius": 0.06}}, {"tool_radius": 0.05, "radius_source": "params.yaml's robot.tool_radius"},
         "params.yaml's robot.tool_radius is 0.05 but "),
    ],
)
def test_a_bad_manifest_is_refused_naming_the_file(tmp_path, doc, kwargs, says):
    d = tmp_path / "s"
    if doc is None:
        d.mkdir()
    else:
        _write(d, doc)
    with pytest.raises(BrrtInputError) as e:
        read_manifest(d, **kwargs)
    assert says in str(e.value) and str(d / "manifest.json") in str(e.value), str(e.value)
    if "tool_radius is 0.05 but" in says:
        assert str(e.value).endswith("was made with 0.06; re-run synth_scenes")


def test_read_synth_json_says_to_run_or_re_run_synth_scenes(tmp_path):
    d = tmp_path / "synth_scenes"
    d.mkdir()
    with pytest.raises(BrrtInputError) as e:
        read_synth_json(d, "problems.json")
    assert str(e.value) == f"{d / 'problems.json'}: missing; run the synth_scenes stage first"
    (d / "problems.json").write_text('{"train": [', encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"problems\.json: not valid JSON \(.*\); re-run synth_scenes$"):
        read_synth_json(d, "problems.json")
    (d / "problems.json").write_text('{"train": [], "eval": [1]}', encoding="utf-8")
    assert read_synth_json(d, "problems.json") == {"train": [], "eval": [1]}  # the shape is the caller's to check


_P = {"id": "a", "family": "f", "scene": "s", "start": [0.1, 0.2, 0.3], "goal": [0.3, 0.2, 0.1]}


def test_read_problems_returns_the_splits_asked_for(tmp_path):
    (tmp_path / "problems.json").write_text(json.dumps({"train": [_P], "eval": [{**_P, "id": "b"}]}))
    assert read_problems(tmp_path, ("eval",)) == {"eval": [{**_P, "id": "b"}]}
    assert read_problems(tmp_path, ("train", "eval")) == {"train": [_P], "eval": [{**_P, "id": "b"}]}
    with pytest.raises(BrrtInputError, match=r"^read_problems: splits is a sequence of split names, got 'eval'$"):
        read_problems(tmp_path, "eval")


@pytest.mark.parametrize("doc, splits, says", [
    ({"eval": []}, ("train", "eval"), "expected an object with 'train' and 'eval' lists"),
    ({"train": [], "eval": {}}, ("eval",), "expected an object with an 'eval' list"),
    ({"train": [_P, 3]}, ("train",), "train problem 1 is 3, not an object"),
    ({"train": [{**_P, "goal": None}]}, ("train",), "train problem 0 ('a') goal: expected 3 numbers, got None"),
    ({"train": [{**_P, "start": [0, 0, 1e400]}]}, ("train",), "train problem 0 ('a') start: non-finite value"),
    ({"train": [_P], "eval": [_P]}, ("train", "eval"), "eval problem 0: id 'a' given twice"),
    ({"train": [{**_P, "scene": None}]}, ("train",), "train problem 0 has 'scene' None, not a non-empty string"),
    ({"eval": [{**_P, "id": 7}]}, ("eval",), "eval problem 0 has 'id' 7, not a non-empty string"),
    ({"eval": [{**_P, "family": ""}]}, ("eval",), "eval problem 0 has 'family' '', not a non-empty string"),
])  # fmt: skip
def test_a_bad_problems_file_names_the_split_and_the_problem(tmp_path, doc, splits, says):
    (tmp_path / "problems.json").write_text(json.dumps(doc).replace("Infinity", "1e400"))
    with pytest.raises(BrrtInputError) as e:
        read_problems(tmp_path, splits)
    assert str(e.value).startswith(f"{tmp_path / 'problems.json'}: {says}"), str(e.value)
    assert str(e.value).endswith("; re-run synth_scenes")


def test_read_scene_grid_says_to_run_or_re_run_synth_scenes(tmp_path):
    import numpy as np

    from brrt.geometry.voxel_grid import GridSpec, save_grid

    scene = tmp_path / "scenes" / "s"
    with pytest.raises(BrrtInputError) as e:
        read_scene_grid(scene)
    assert str(e.value) == f"{scene / 'grid.json'}: missing; run the synth_scenes stage first"
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    save_grid(scene, np.zeros((32, 32, 32), np.float32), spec)
    grid, got = read_scene_grid(scene)
    assert got == spec and grid.shape == (32, 32, 32)
    np.save(scene / "grid.npy", np.full((32, 32, 32), 2.0, np.float32))
    with pytest.raises(BrrtInputError, match=r"grid\.npy: .*; re-run synth_scenes$"):
        read_scene_grid(scene)
    (scene / "grid.json").write_text("{", encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"grid\.json: not valid JSON \(") as e:
        read_scene_grid(scene)
    assert str(e.value).endswith("; re-run synth_scenes") and str(e.value).count("re-run synth_scenes") == 1
