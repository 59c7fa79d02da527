"""brrt.manifest.read_manifest: the one check of synth_scenes' manifest that label_expert, evaluate and the
planning benchmark share."""

from __future__ import annotations

import json

import pytest

from brrt.errors import BrrtInputError
from brrt.manifest import read_manifest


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
