"""benchmarks/finetune_views.py: the five-camera data root must hold the stage's problems and scenes, or it stops."""

from __future__ import annotations

import json

import numpy as np
import pytest


def _synth(root, problems, octree=b"tree"):
    d = root / "synth_scenes"
    (d / "scenes" / "s0").mkdir(parents=True)
    (d / "manifest.json").write_text("{}")
    (d / "problems.json").write_text(json.dumps(problems))
    (d / "scenes" / "s0" / "scene.json").write_text("{}")
    (d / "scenes" / "s0" / "octree.bt").write_bytes(octree)


@pytest.mark.parametrize("what", ["problems", "octree"])
def test_views_data_refuses_other_scenes_or_problems(benchmark_module, tmp_path, what):
    mod = benchmark_module("finetune_views")
    data, views = tmp_path / "data", tmp_path / "views"
    for name in mod.LINKED:
        (data / name).mkdir(parents=True)
    _synth(data, {"train": [{"id": "p0"}]})
    _synth(views, {"train": [{"id": "p1" if what == "problems" else "p0"}]},
           b"other" if what == "octree" else b"tree")  # fmt: skip
    with pytest.raises(RuntimeError, match="problems.json" if what == "problems" else "octree.bt"):
        mod.views_data(data, views, workers=1)
    assert all((views / name).is_symlink() for name in mod.LINKED)  # the stage's reach map, convolutions, cache


def test_grid_stats_counts_the_three_states(benchmark_module):
    mod = benchmark_module("finetune_views")

    class DS:
        grids = np.array([[-1.0, 0.0, 0.0, 0.5]])

    assert mod.grid_stats(DS()) == {"occupied": 0.25, "free": 0.25, "unknown": 0.5}
