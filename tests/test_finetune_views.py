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
    from brrt.errors import BrrtInputError

    with pytest.raises(BrrtInputError, match=("problems.json" if what == "problems" else "octree.bt")
                       + f".* {views} is a cache of older data .* delete it"):  # one line, what to do
        mod.views_data(data, views, workers=1)
    assert all((views / name).is_symlink() for name in mod.LINKED)  # the stage's reach map, convolutions, cache


def test_grid_stats_counts_the_three_states(benchmark_module):
    mod = benchmark_module("finetune_views")

    class DS:
        grids = np.array([[-1.0, 0.0, 0.0, 0.5]])

    assert mod.grid_stats(DS()) == {"occupied": 0.25, "free": 0.25, "unknown": 0.5}


def _new_root(root, octree, grid_value, spec):
    from brrt.geometry.voxel_grid import save_grid

    d = root / "synth_scenes"
    (d / "scenes" / "s0").mkdir(parents=True)
    (d / "problems.json").write_text(json.dumps({"train": [{"id": "p0", "scene": "s0"}]}))
    (d / "scenes" / "s0" / "scene.json").write_text("{}")
    (d / "scenes" / "s0" / "octree.bt").write_bytes(octree)
    save_grid(d / "scenes" / "s0", np.full(spec.shape, grid_value, dtype=np.float32), spec)


@pytest.mark.parametrize("octree", [b"tree", b"other"])
def test_views_new_scenes_swaps_in_the_five_camera_grids(benchmark_module, tmp_path, monkeypatch, octree):
    """The stage's rows take the five-camera dataset's grids, the new scenes' rows their re-synthesized ones; an
    OctoMap that is not finetune_problems.py's stops it."""
    import dataclasses

    from brrt.geometry.voxel_grid import GridSpec

    mod = benchmark_module("finetune_views")
    import finetune_problems

    spec = GridSpec((0.0, 0.0, 0.0), 0.1, (2, 2, 2))
    data, views = tmp_path / "data", tmp_path / "views"
    _new_root(data / "benchmarks" / "finetune_problems" / "root", b"tree", 0.5, spec)
    _new_root(views / "new_scenes" / "root", octree, -0.5, spec)
    calls = []

    def fake_new_scenes(n, params, data_, work, workers):
        calls.append((n, params["sensor"]["grid_views"], work))
        return work / "root", [], 0.0

    monkeypatch.setattr(finetune_problems, "new_scenes", fake_new_scenes)

    @dataclasses.dataclass
    class DS:
        grids: np.ndarray
        scene_ids: np.ndarray

    tag = f"s{finetune_problems.NEW_SCENES_SEED}:"
    big = DS(np.stack([np.zeros(spec.shape), np.full(spec.shape, 0.5)]).astype(np.float32),
             np.array(["stage0", tag + "s0"]))  # fmt: skip
    ds_all = DS(np.ones((1, *spec.shape), dtype=np.float32), np.array(["stage0"]))
    from brrt.errors import BrrtInputError

    if octree != b"tree":
        with pytest.raises(BrrtInputError, match=f"octree.bt differs .* {views / 'new_scenes'} is a cache"):
            mod.views_new_scenes(big, ds_all, data, views, workers=1)
        return
    out = mod.views_new_scenes(big, ds_all, data, views, workers=1)
    assert calls == [(mod.NEW_SCENES, "all", views / "new_scenes")]
    assert out.grids.shape == big.grids.shape and out.grids.dtype == big.grids.dtype
    assert np.all(out.grids[0] == 1.0) and np.all(out.grids[1] == -0.5)  # stage's from ds_all, new re-synthesized
    with pytest.raises(BrrtInputError, match=f"not the stage's, in its order: delete {views}"):
        mod.views_new_scenes(big, DS(ds_all.grids, np.array(["other"])), data, views, workers=1)
    npy = views / "new_scenes" / "root" / "synth_scenes" / "scenes" / "s0" / "grid.npy"
    cache = f"{views / 'new_scenes'} is a damaged cache: delete it and run the study again"
    npy.write_bytes(b"not an array")
    with pytest.raises(BrrtInputError) as info:
        mod.views_new_scenes(big, ds_all, data, views, workers=1)
    assert str(info.value).startswith(f"{npy}: not a valid .npy array (") and str(info.value).endswith(f"; {cache}")
    npy.unlink()
    with pytest.raises(BrrtInputError) as info:
        mod.views_new_scenes(big, ds_all, data, views, workers=1)
    assert str(info.value) == f"{npy}: missing; {cache}"


def test_fit_fields_keeps_each_fit_and_reads_it_back(benchmark_module, tmp_path, monkeypatch):
    """A fit already in the cache is read back (the same predictions and record), not fitted again; a new seed, or
    other fields, labels or settings, fits anew."""
    from types import SimpleNamespace

    import torch

    mod = benchmark_module("finetune_views")

    class Lat:
        def run(self, head, idx):
            return head

        def to_metres(self, idx, out):
            return np.full((len(idx), 3, 3), float(out))

    fields = {"train": torch.zeros(4, 2)}
    monkeypatch.setattr(mod, "field_lattices", lambda *a, **k: SimpleNamespace(
        lat=Lat(), lat_ev=Lat(), train=fields["train"], eval=torch.zeros(2, 2)))  # fmt: skip
    monkeypatch.setattr(mod, "with_channels", lambda lat, conv, f: lat)
    fitted = []

    def fake_fit(lt, train, val, seed, epochs, patience, width):
        fitted.append(seed)
        return 10 + seed, {"seed": seed, "best_val_loss": 0.1 * seed}

    monkeypatch.setattr(mod, "fit_heatmap", fake_fit)
    class DS(SimpleNamespace):
        def __len__(self):
            return len(self.targets)

    ds, ev = DS(targets=np.zeros((4, 9), np.float32)), DS(targets=np.zeros((2, 9)))
    split = SimpleNamespace(train=np.array([0, 1]), val=np.array([2]), test=np.array([3]))
    s = SimpleNamespace(patience=3, heatmap_width=4)

    def run(seeds, settings=s):
        return mod.fit_fields([(ds, ev)], None, split, settings, seeds, 5, 0.03,
                              lambda p_te, p_ev: {"m": float(p_te.mean())}, cache=tmp_path / "fits")  # fmt: skip

    first = run(range(2))
    assert fitted == [0, 1] and [f["m"] for f in first] == [10.0, 11.0]
    again = run(range(3))
    assert fitted == [0, 1, 2]  # seeds 0 and 1 read back
    assert [f["m"] for f in again] == [10.0, 11.0, 12.0] and again[1]["best_val_loss"] == first[1]["best_val_loss"]
    assert np.array_equal(again[0]["pred"][1], first[0]["pred"][1])
    run(range(1), SimpleNamespace(patience=4, heatmap_width=4))
    fields["train"] = torch.ones(4, 2)
    run(range(1))
    assert fitted == [0, 1, 2, 0, 0]
    assert len(list((tmp_path / "fits").glob("*.npz"))) == 5
