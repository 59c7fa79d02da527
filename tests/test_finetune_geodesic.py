"""benchmarks/finetune_geodesic.py: standardization, channels, stacking, the reversed problems, the new scenes'
range and the report (the fields themselves: tests/learning/test_geodesic.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch


@pytest.fixture(scope="module")
def geo(benchmark_module):
    return benchmark_module("finetune_geodesic")


def test_standardize_and_channels(geo):
    x = torch.randn(6, 2, 3, 3, 3, generator=torch.Generator().manual_seed(0)) * 5 + 2
    z, stats = geo.standardize(x, np.arange(4))
    assert torch.allclose(z[:4].mean((0, 2, 3, 4)), torch.zeros(2), atol=1e-5)
    z2, _ = geo.standardize(x, stats=stats)
    assert torch.equal(z, z2)

    lat = object.__new__(geo.Lattice)
    lat.Fn, lat.channels = torch.zeros(6, 5, 3, 3, 3), 5
    both = geo.with_channels(lat, True, z)
    assert both.channels == 7 and torch.equal(both.Fn[:, 5:], z) and lat.channels == 5
    only = geo.with_channels(lat, False, z)
    assert only.channels == 2
    with pytest.raises(ValueError):
        geo.with_channels(lat, False, None)


def test_report_lists_every_head_with_its_mean(geo):
    fit = {"best_val_loss": 0.01, "fit_time_s": 10.0, "test_ratios": {"all": 0.7, "a": 0.6},
           "eval_ratios": {"all": 0.5, "b": 0.4}}  # fmt: skip
    other = {**fit, "best_val_loss": 0.03, "test_ratios": {"all": 0.9, "a": 0.8}}
    averaged = {"test_ratios": {"all": 0.65, "a": 0.55}, "eval_ratios": {"all": 0.45, "b": 0.35}}
    out = {"n_train": 8, "n_val": 1, "n_test": 1, "n_eval": 2, "seeds": 2, "tau": 0.12,
           "test_groups": ["all", "a"], "eval_groups": ["all", "b"],
           "field_cost": {"train": {"grid_ms": 20.0, "query_ms": 30.0, "n_grids": 2, "n_queries": 8}},
           "heads": {"lattice": {"fits": [fit, other]}},
           "rows": [geo._row("lattice", [fit, other]), geo._row("lattice, 2 fits averaged", [averaged])]}  # fmt: skip
    text = "\n".join(geo.render(out))
    assert "| lattice | 0.02000 | 0.800 [0.700, 0.900] | 0.700 | 0.500 [0.500, 0.500] |" in text
    assert "| lattice, 2 fits averaged |  | 0.650 | 0.550 | 0.450 |" in text  # one prediction: no val loss, no range
    assert "| lattice, 2 fits averaged | 0.450 | 0.350 |" in text  # by evaluation family
    assert "20 ms per scene (distance transform and graph" in text and "30 ms per problem" in text
    assert "the scipy kernel" in text  # reports written before the compiled kernel: scipy's
    assert "new training scenes" not in text and "--scenes" not in text

    out["field_cost"]["train"]["kernel"] = "native"
    text = "\n".join(geo.render({**out, "scenes": 12, "n_train_new": 5}))
    assert "20 ms per scene (distance transform, 2 scenes)" in text and "the native kernel" in text
    assert "(8 train, of them 5 in 12 new training scenes (4-run labels) / 1 val" in text
    # the heads and threads of the run are in the command too, where they are not the defaults
    assert '`benchmarks/finetune_geodesic.py --seeds 2 --scenes 12 --heads "lattice"`' in text
    text = "\n".join(geo.render({**out, "threads": 1, "heads": dict.fromkeys(geo.HEADS, {"fits": [fit]})}))
    assert "`benchmarks/finetune_geodesic.py --seeds 2 --threads 1`" in text
    # --epochs shows where it is not the conf's cap of the run (recorded), whatever that cap is
    assert "--epochs" not in "\n".join(geo.render({**out, "epochs": 60, "epochs_default": 60}))
    assert "`benchmarks/finetune_geodesic.py --seeds 2 --epochs 40 --heads \"lattice\"`" in "\n".join(
        geo.render({**out, "epochs": 40, "epochs_default": 60}))


@pytest.mark.parametrize("k", [0, 487])
def test_new_scenes_out_of_range_are_refused_before_any_work(geo, tmp_path, k):
    with pytest.raises(ValueError, match=r"--scenes must lie in 1\.\.486"):
        geo.with_new_scenes(None, tmp_path, k)


def test_reversed_dataset_swaps_start_and_goal_and_reverses_the_labels(geo):
    from brrt.labelling.dataset import LabelEntry, build_label_dataset
    from brrt.geometry.voxel_grid import GridSpec

    rng = np.random.default_rng(0)
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    entries = [LabelEntry(problem_id=f"p{j}", scene_id="s", family="f", start=rng.uniform(-0.5, 0.5, 3).tolist(),
                          goal=rng.uniform(-0.5, 0.5, 3).tolist(), labels=rng.uniform(-0.5, 0.9, (3, 3)),
                          label_clearance=rng.uniform(0, 0.05, 3), path_length=1.0, tree_size=10) for j in range(2)]
    ds = build_label_dataset(entries, {"s": -np.ones((32, 32, 32), np.float32)}, spec, 3)
    r = geo.reversed_dataset(ds)
    assert np.allclose(r.starts_goals_m(), ds.starts_goals_m()[:, ::-1])
    assert np.allclose(r.labels_m(), ds.labels_m()[:, ::-1])
    assert np.allclose(geo.reversed_dataset(r).targets, ds.targets)


def test_stack_puts_the_second_lattice_after_the_first(geo):
    def lattice(v: float, n: int):
        lat = object.__new__(geo.Lattice)
        lat.Fn, lat.q, lat.half = torch.full((n, 2, 3, 3, 3), v), torch.full((n, 3, 3), v), torch.full((n,), v)
        lat.origin, lat.rot, lat.channels = torch.full((n, 3), v), torch.eye(3).expand(n, 3, 3) * v, 2
        return lat

    a, b = lattice(1.0, 3), lattice(2.0, 2)
    s = geo.stack(a, b)
    for name in ("Fn", "q", "half", "origin", "rot"):
        t = getattr(s, name)
        assert len(t) == 5 and torch.all(t[:3] == getattr(a, name)) and torch.all(t[3:] == getattr(b, name))
    assert s.channels == 2 and len(a.Fn) == 3  # the inputs are left as they were
