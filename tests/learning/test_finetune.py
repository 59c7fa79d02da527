"""Fine-tuning: splits by scene, datasets and normalization, frozen layers stay frozen, a tiny end-to-end run
beats the midpoint baseline, and the stage writes a checkpoint that predicts by itself (frame included)."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from torch.utils.data import TensorDataset

from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.geometry.voxel_grid import GridSpec
from brrt.labelling.dataset import LabelEntry, LabelFrame, build_label_dataset, save_label_dataset
from brrt.learning.checkpoint import load_checkpoint, save_checkpoint
from brrt.learning.finetune import (
    FinetuneSettings,
    build_model,
    evaluate_m,
    finetune,
    fit,
    predict_normalized,
    scene_split,
    subset_by_scene,
    tensor_dataset,
)
from brrt.learning.metrics import matched_error, midpoint_baseline
from brrt.learning.predict import load_predictor
from brrt.learning.voxnet import VoxNet, VoxNetConfig
from tests.conftest import REPO

SPEC = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
SMALL_BACKBONE = VoxNetConfig(n_classes=3, conv1_filters=4, conv2_filters=4, fc_hidden=8)


def wall_scene_dataset(n_scenes: int = 30, per_scene: int = 4, seed: int = 0, prefix: str = "s"):
    """Scenes of a wall x = 0.4 (plane of voxels) with a square hole whose centre varies per scene; the labels
    are the hole centre and points 12 cm before and after it; start and goal on either side, spread widely."""
    rng = np.random.default_rng(seed)
    entries, grids = [], {}
    wall_i = int((0.4 - SPEC.origin[0]) / SPEC.voxel_size)
    for s in range(n_scenes):
        sid = f"{prefix}{s:03d}"
        g = np.full(SPEC.shape, -1.0, dtype=np.float32)
        g[wall_i] = 1.0
        hj, hk = rng.integers(12, 20), rng.integers(12, 20)
        g[wall_i, hj - 1 : hj + 2, hk - 1 : hk + 2] = -1.0
        grids[sid] = g
        hole = np.asarray(SPEC.origin) + (np.array([wall_i, hj, hk]) + 0.5) * SPEC.voxel_size
        labels = hole + np.array([[-0.12, 0, 0], [0, 0, 0], [0.12, 0, 0]])
        for p in range(per_scene):
            start = np.array([0.1, *rng.uniform([-0.6, 0.1], [0.6, 0.9])])
            goal = np.array([0.75, *rng.uniform([-0.6, 0.1], [0.6, 0.9])])
            entries.append(LabelEntry(f"{sid}_p{p}", sid, "wall", start.tolist(), goal.tolist(), labels,
                                      np.full(3, 0.02), 1.0, 100))  # fmt: skip
    return build_label_dataset(entries, grids, SPEC, 3, {"settings_key": "synthetic"})


def tiny_voxnet(seed: int = 0) -> VoxNet:
    torch.manual_seed(seed)
    return VoxNet(SMALL_BACKBONE)


def tiny_settings(**kw) -> FinetuneSettings:
    base = dict(epochs=60, patience=15, batch_size=16, fc_hidden=32, dropout=0.1, threads=1, ablations=False)
    return FinetuneSettings(**{**base, **kw})


@pytest.fixture(scope="module")
def ds():
    return wall_scene_dataset()


def test_scene_split_keeps_scenes_whole_and_is_about_one_to_nine(ds):
    sp = scene_split(ds, 0.1, 0.1, seed=0)
    parts = [set(ds.grid_index[i].tolist()) for i in (sp.train, sp.val, sp.test)]
    assert not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])  # no scene straddles
    assert sorted(np.concatenate([sp.train, sp.val, sp.test]).tolist()) == list(range(len(ds)))
    assert sp.sizes() == {"train": 96, "val": 12, "test": 12}  # 3 of 30 scenes, then 3 of 27
    again = scene_split(ds, 0.1, 0.1, seed=0)
    assert np.array_equal(again.test, sp.test)
    assert not np.array_equal(scene_split(ds, 0.1, 0.1, seed=1).test, sp.test)
    small = subset_by_scene(ds, sp.train, 20, seed=0)
    assert len(small) == 20 and set(small) <= set(sp.train.tolist())
    assert all(np.sum(ds.grid_index[small] == s) == 4 for s in np.unique(ds.grid_index[small]))


def test_tensor_dataset_shapes_and_normalization(ds):
    td = tensor_dataset(ds, [0, 5, 9])
    g, c, t = td.tensors
    assert g.shape == (3, 1, 32, 32, 32) and c.shape == (3, 6) and t.shape == (3, 9)
    assert g.dtype == c.dtype == t.dtype == torch.float32
    assert torch.equal(g[1, 0], torch.from_numpy(ds.grids[ds.grid_index[5]]))
    # every start, goal and label of the synthetic set lies inside the grid box: normalized into [-1, 1]
    assert np.abs(ds.inputs).max() <= 1.0 and np.abs(ds.targets).max() <= 1.0
    assert np.abs(ds.inputs).max() > 0.5  # and it uses the range (not squashed)
    frame = LabelFrame.from_grid_spec(SPEC)
    assert frame.half_extent == pytest.approx(0.96) and np.allclose(frame.centre, (0, 0, 0.4))
    pts = np.random.default_rng(0).normal(size=(5, 9))
    assert np.allclose(frame.denormalize(frame.normalize(pts)), pts)
    assert np.allclose(frame.normalize([[0.96, 0.0, 0.4]]), [[1.0, 0.0, 0.0]])


@pytest.mark.parametrize("cache", [False, True])
def test_frozen_convolutions_stay_bit_identical_while_dense_layers_learn(ds, cache):
    s = tiny_settings()
    model = build_model("frozen", tiny_voxnet(), s)
    assert all(not p.requires_grad for p in model.features.parameters())
    conv0 = {k: v.clone() for k, v in model.features.state_dict().items()}
    dense0 = model.hidden[1].weight.detach().clone()
    sp = scene_split(ds)
    hist = fit(model, tensor_dataset(ds, sp.train), tensor_dataset(ds, sp.val), epochs=3, patience=5,
               batch_size=16, cache_features=cache, threads=1)  # fmt: skip
    assert hist["cached"] is cache and hist["epochs_run"] == 3
    assert all(torch.equal(conv0[k], v) for k, v in model.features.state_dict().items())
    assert not torch.equal(dense0, model.hidden[1].weight)
    assert model.param_count(trainable_only=True) < model.param_count()


def test_tune_all_changes_the_convolutions_and_scratch_differs_from_pretrained(ds):
    s = tiny_settings()
    vox = tiny_voxnet(seed=5)  # not the seed of the new layers: scratch draws other convolutions
    tuned = build_model("tune_all", vox, s)
    assert torch.equal(tuned.features[0].weight, vox.features[0].weight)  # starts pretrained
    scratch = build_model("scratch", vox, s)
    assert not torch.equal(scratch.features[0].weight, vox.features[0].weight)
    sp = scene_split(ds)
    fit(tuned, tensor_dataset(ds, sp.train), tensor_dataset(ds, sp.val), epochs=1, batch_size=16, threads=1)
    assert not torch.equal(tuned.features[0].weight, vox.features[0].weight)
    with pytest.raises(BrrtInputError):
        build_model("frozen", None, s)
    with pytest.raises(BrrtInputError):
        build_model("frozen_maybe", vox, s)


def test_tiny_end_to_end_finetune_beats_the_midpoint_baseline_and_is_reproducible(ds):
    s = tiny_settings()
    model, res = finetune(ds, tiny_voxnet(), s)
    test = res["split_indices"]["test"]
    mid = float(matched_error(midpoint_baseline(ds.starts_goals_m()[test]), ds.labels_m()[test]).mean())
    assert res["baselines"]["midpoint"] == pytest.approx(mid)
    assert res["test_error_m"] < 0.6 * mid
    assert res["test_error_m"] == pytest.approx(evaluate_m(ds, test, predict_normalized(model, ds, test)))
    by = res["errors_by_split"]
    assert set(by) == {"train", "val", "test"} and by["test"]["error_m"] == res["test_error_m"]
    assert by["test"]["segment_even_m"] == pytest.approx(res["baselines"]["segment_even"])
    for name in ("train", "val"):
        idx = res["split_indices"][name]
        assert by[name]["n"] == len(idx)
        assert by[name]["error_m"] == pytest.approx(evaluate_m(ds, idx, predict_normalized(model, ds, idx)))
        assert by[name]["ratio"] == pytest.approx(by[name]["error_m"] / by[name]["segment_even_m"])
    h = res["history"]
    assert len(h["epoch"]) == res["epochs_run"] and h["train_loss"][-1] < h["train_loss"][0]
    assert min(h["val_loss"]) == pytest.approx(res["best_val_loss"])
    _, again = finetune(ds, tiny_voxnet(), s)
    assert again["test_error_m"] == res["test_error_m"]
    assert all(again["history"][k] == h[k] for k in ("train_loss", "val_loss", "test_loss"))


def test_settings_reject_bad_values_and_unknown_keys_and_the_conf_file_is_complete():
    conf = yaml.safe_load((REPO / "conf" / "finetune" / "default.yaml").read_text())
    s = from_mapping(FinetuneSettings, conf, "finetune")
    assert s.epochs == 170 and s.lr == 1e-3 and s.device == "cpu" and s.ablations is True
    assert set(conf) == set(FinetuneSettings.__dataclass_fields__)
    with pytest.raises(ConfigError):
        from_mapping(FinetuneSettings, {**conf, "learning_rate": 0.1}, "finetune")
    for bad in ({"test_fraction": 0.0}, {"epochs": 0}, {"dropout": 1.0}, {"device": "tpu"}):
        with pytest.raises(ConfigError):
            FinetuneSettings(**bad)


def test_cuda_requested_without_cuda_is_an_error(ds, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # asserted on a machine with CUDA too
    sp = scene_split(ds)
    model = build_model("frozen", tiny_voxnet(), tiny_settings())
    with pytest.raises(BrrtInputError, match="CUDA"):
        fit(model, tensor_dataset(ds, sp.train), tensor_dataset(ds, sp.val), epochs=1, device="cuda")


# ------------------------------------------------------------------------------------------------ the stage
def write_stage_inputs(root: Path, ds, voxnet: VoxNet) -> None:
    save_label_dataset(ds, root / "data" / "labels" / "train")
    eval_ds = wall_scene_dataset(n_scenes=3, per_scene=2, seed=9, prefix="e")
    save_label_dataset(eval_ds, root / "data" / "labels" / "eval")
    save_checkpoint(root / "data" / "pretrain" / "voxnet.pt", voxnet, voxnet.config, {"class_names": ["a", "b", "c"]})


def stage_cfg(root: Path, **kw) -> dict:
    conf = yaml.safe_load((REPO / "conf" / "finetune" / "default.yaml").read_text())
    conf.update(epochs=25, patience=8, batch_size=16, fc_hidden=32, dropout=0.1, threads=1, ablation_epochs=2,
                ablation_patience=2, small_n=40, **kw)  # fmt: skip
    return {"paths": {"data": str(root / "data"), "reports": str(root / "reports")}, "finetune": conf}


def test_stage_writes_model_report_history_and_figure_and_the_checkpoint_predicts_alone(ds, tmp_path):
    from pipeline.finetune import run

    write_stage_inputs(tmp_path, ds, tiny_voxnet())
    report = run(stage_cfg(tmp_path), tmp_path)
    on_disk = json.loads((tmp_path / "reports" / "finetune.json").read_text())
    assert on_disk == json.loads(json.dumps(report))
    for key in ("test_error_m", "baselines", "ablations", "n_train", "n_test", "params", "trainable_params",
                "train_time_s", "epochs_run", "eval_split", "errors_by_split"):  # fmt: skip
        assert key in report
    assert set(report["baselines"]) == {"mean_train_label", "midpoint", "segment_even"}
    assert report["n_train"] + report["n_val"] + report["n_test"] == len(ds)
    ab = report["ablations"]
    assert set(ab) == {f"{m}_{n}" for m in ("scratch", "frozen", "tune_all") for n in ("full", "40")}
    # the conf's main fit is mirror-augmented and its ablations are not: frozen_full is a fit of its own
    assert all(v["mirror_augment"] is False and v["reverse_augment"] is False for v in ab.values())
    assert ab["frozen_full"]["n_train"] == report["n_train"]
    assert ab["frozen_full"]["test_error_m"] != report["test_error_m"]
    assert ab["frozen_40"]["n_train"] + ab["frozen_40"]["n_val"] == 40
    assert ab["tune_all_full"]["trainable_params"] == report["params"] > ab["frozen_40"]["trainable_params"]
    assert ab["scratch_40"]["pretrained"] is False and ab["tune_all_40"]["epochs_run"] <= 2

    rows = list(csv.DictReader((tmp_path / "reports" / "finetune_history.csv").open()))
    assert len(rows) == report["epochs_run"] and {"epoch", "train_loss", "test_loss"} <= set(rows[0])
    png = (tmp_path / "reports" / "figures" / "finetune" / "learning_curve.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"

    # the checkpoint carries the normalization: predictions in metres with nothing else
    p = load_predictor(tmp_path / "data" / "finetune" / "model.pt")
    _, _, extra = load_checkpoint(tmp_path / "data" / "finetune" / "model.pt")
    assert extra["finetune"]["mirror_augment"] is True and "ablation_epochs" not in extra["finetune"]
    # reverse_augment is off in the conf, and recorded only when on (a fit without it writes the bytes it wrote
    # before the option existed)
    assert "reverse_augment" not in extra["finetune"] and "ablation_reverse_augment" not in extra["finetune"]
    assert p.frame == ds.frame and p.spec == SPEC and p.n_labels == 3
    test = np.arange(len(ds))[:5]
    sg = ds.starts_goals_m()[test]
    pts = p.predict_batch(ds.grids[ds.grid_index[test]], sg[:, 0], sg[:, 1])
    direct = ds.denormalize(predict_normalized(p.model, ds, test)).reshape(5, 3, 3)
    assert np.allclose(pts, direct, atol=1e-5)
    one = p.predict(ds.grid(0), sg[0, 0], sg[0, 1])
    assert one.shape == (3, 3) and np.allclose(one, pts[0], atol=1e-5)
    with pytest.raises(BrrtInputError, match="non-finite"):
        p.predict(ds.grid(0), [np.nan, 0, 0], sg[0, 1])
    with pytest.raises(BrrtInputError):
        p.predict(np.zeros((16, 16, 16)), sg[0, 0], sg[0, 1])


def test_ablations_reuse_the_main_fit_only_with_the_same_augmentation(ds):
    from brrt.learning.finetune import ABLATION_KEYS, HEAD_KEYS, finetune, fit_settings, run_ablations

    voxnet = tiny_voxnet()
    s = tiny_settings(epochs=10, patience=5, small_n=40, ablation_epochs=2, ablation_patience=2)
    _, main = finetune(ds, voxnet, s)
    same = run_ablations(ds, voxnet, s, main=main, modes=("frozen",))  # neither mirrored: reused
    assert same["frozen_full"]["test_error_m"] == main["test_error_m"]
    assert same["frozen_full"]["train_time_s"] == round(main["train_time_s"], 2)
    other = run_ablations(ds, voxnet, dataclasses.replace(s, ablation_mirror_augment=True), main=main,
                          modes=("frozen",))  # fmt: skip
    assert other["frozen_full"]["mirror_augment"] is True and same["frozen_full"]["mirror_augment"] is False
    assert other["frozen_full"]["test_error_m"] != main["test_error_m"]  # trained again, on the mirrored pool
    rev = run_ablations(ds, voxnet, dataclasses.replace(s, ablation_reverse_augment=True), main=main,
                        modes=("frozen",))  # fmt: skip
    assert rev["frozen_full"]["reverse_augment"] is True and same["frozen_full"]["reverse_augment"] is False
    assert rev["frozen_full"]["test_error_m"] != main["test_error_m"]  # trained again, on the reversed pool
    # a main fit with the reversed problems is reused by ablations with them, and only by those
    s_rev = dataclasses.replace(s, reverse_augment=True, ablation_reverse_augment=True)
    _, main_rev = finetune(ds, voxnet, s_rev)
    assert main_rev["test_error_m"] != main["test_error_m"]
    reused = run_ablations(ds, voxnet, s_rev, main=main_rev, modes=("frozen",))
    assert reused["frozen_full"]["test_error_m"] == main_rev["test_error_m"]
    # the checkpoint's settings: every field of the fit, none of the ablations' nor the other head's
    fs = fit_settings(s)
    assert set(fs) | set(ABLATION_KEYS) | set(HEAD_KEYS["heatmap"]) | {"reverse_augment"} == {
        f.name for f in dataclasses.fields(FinetuneSettings)}
    assert "reverse_augment" not in fs and fit_settings(s_rev)["reverse_augment"] is True
    assert not set(fs) & set(ABLATION_KEYS) and fs["epochs"] == 10


def test_a_small_n_not_below_the_pool_leaves_the_small_ablations_out_with_a_warning(ds, caplog):
    from brrt.learning.finetune import run_ablations, scene_split

    s = tiny_settings(epochs=2, patience=1, small_n=len(ds), ablation_epochs=1, ablation_patience=1)
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    with caplog.at_level("WARNING", logger="brrt.learning.finetune"):
        out = run_ablations(ds, tiny_voxnet(), s, modes=("frozen",))
    assert set(out) == {"frozen_full"}
    assert f"finetune.small_n={len(ds)} is not below the {len(split.train) + len(split.val)} problems" in caplog.text


def test_stage_fails_clearly_without_inputs_or_with_a_wrong_pretrained_checkpoint(ds, tmp_path):
    from pipeline.finetune import run

    with pytest.raises(BrrtInputError, match="label"):
        run(stage_cfg(tmp_path, ablations=False), tmp_path)
    write_stage_inputs(tmp_path, ds, tiny_voxnet())
    model = build_model("frozen", tiny_voxnet(), tiny_settings())
    save_checkpoint(tmp_path / "data" / "pretrain" / "voxnet.pt", model)  # a BottleneckNet, not a VoxNet
    with pytest.raises(BrrtInputError, match="VoxNet"):
        run(stage_cfg(tmp_path, ablations=False), tmp_path)
    with pytest.raises(ConfigError, match="finetune"):
        run({"paths": {"data": "d", "reports": "r"}}, tmp_path)


def test_mirror_augmentation_flips_the_grid_along_y_and_negates_y(ds):
    td = tensor_dataset(ds, [0, 5, 9], mirror=True)
    g, c, t = td.tensors
    assert g.shape == (6, 1, 32, 32, 32) and c.shape == (6, 6) and t.shape == (6, 9)
    assert torch.equal(g[3, 0], torch.from_numpy(ds.grids[ds.grid_index[0]][:, ::-1, :].copy()))
    assert not torch.equal(g[3], g[0])  # the holes are off the mid-plane in most scenes
    assert torch.allclose(c[4, 1::3], -c[1, 1::3]) and torch.equal(c[4, 0::3], c[1, 0::3])
    assert torch.allclose(t[5, 1::3], -t[2, 1::3]) and torch.equal(t[5, 2::3], t[2, 2::3])
    # the mirror of a hole scene is a hole scene whose labels sit at the mirrored hole
    wall_i = int((0.4 - SPEC.origin[0]) / SPEC.voxel_size)
    hole = np.argwhere(g[3, 0, wall_i].numpy() < 0).mean(axis=0)  # (j, k) voxel centre of the open hole
    y_hole = SPEC.origin[1] + (hole[0] + 0.5) * SPEC.voxel_size
    assert ds.denormalize(t[3].double().numpy()).reshape(3, 3)[1, 1] == pytest.approx(y_hole, abs=1e-6)


def test_reverse_augmentation_swaps_start_and_goal_and_reverses_the_labels(ds):
    from brrt.learning.finetune import reverse_problems

    fwd = tensor_dataset(ds, [0, 5, 9])
    td = tensor_dataset(ds, [0, 5, 9], reverse=True)
    g, c, t = td.tensors
    assert g.shape == (6, 1, 32, 32, 32) and c.shape == (6, 6) and t.shape == (6, 9)
    assert all(torch.equal(a[:3], b) for a, b in zip(td.tensors, fwd.tensors))  # the forward problems first
    assert torch.equal(g[3:], g[:3])  # the same scenes
    assert torch.equal(c[3:, :3], c[:3, 3:]) and torch.equal(c[3:, 3:], c[:3, :3])  # goal -> start
    assert torch.equal(t[3:, 0:3], t[:3, 6:9]) and torch.equal(t[3:, 3:6], t[:3, 3:6])  # last label first
    assert torch.equal(t[3:, 6:9], t[:3, 0:3])
    assert all(torch.equal(a, b) for a, b in zip(reverse_problems(reverse_problems(fwd)).tensors, fwd.tensors))
    # with the mirror images: problems, mirrors, then both reversed, in that order
    both = tensor_dataset(ds, [0, 5, 9], mirror=True, reverse=True)
    mirrored = tensor_dataset(ds, [0, 5, 9], mirror=True)
    assert len(both) == 12 and all(torch.equal(a[:6], b) for a, b in zip(both.tensors, mirrored.tensors))
    assert all(torch.equal(a[6:], b) for a, b in zip(both.tensors, reverse_problems(mirrored).tensors))
    with pytest.raises(BrrtInputError, match="reverse_problems"):
        reverse_problems(TensorDataset(g, c[:, :3], t))


def test_segment_offset_and_feature_norm_are_part_of_the_network():
    from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig

    torch.manual_seed(0)  # the weights, features and head weights below: the same whatever ran before
    cfg = BottleneckNetConfig(backbone=SMALL_BACKBONE, fc_hidden=8, output_offset="segment", feature_norm=True)
    net = BottleneckNet(cfg).eval()
    with torch.no_grad():
        net.out.weight.zero_()
        net.out.bias.zero_()
    cond = torch.tensor([[0.0, 0.0, 0.0, 1.0, -2.0, 4.0]])
    out = net(torch.zeros(1, 1, 32, 32, 32), cond)
    assert torch.allclose(out, torch.tensor([[0.25, -0.5, 1.0, 0.5, -1.0, 2.0, 0.75, -1.5, 3.0]]))
    feat = torch.randn(5, SMALL_BACKBONE.feature_dim)
    with torch.no_grad():
        net.out.weight.normal_()
        h0 = net.head(feat, cond.expand(5, 6)).clone()
        net.set_feature_stats(feat.mean(0), feat.std(0))
        h1 = net.head(feat, cond.expand(5, 6))
        want = net.out(torch.cat([net.hidden((feat - feat.mean(0)) / feat.std(0).clamp(min=1e-3)),
                                  cond.expand(5, 6)], 1))
    assert not torch.allclose(h1, h0) and torch.allclose(h1 - net.offset(cond.expand(5, 6)), want, atol=1e-5)
    assert torch.allclose(net.feat_std, feat.std(0).clamp(min=1e-3))
    with pytest.raises(ConfigError):
        BottleneckNetConfig(output_offset="centre")
    with pytest.raises(ConfigError):
        BottleneckNet(BottleneckNetConfig(backbone=SMALL_BACKBONE)).set_feature_stats(feat.mean(0), feat.std(0))


def test_segment_offset_mirror_and_feature_norm_train_and_round_trip(ds, tmp_path):
    s = tiny_settings(output_offset="segment", feature_norm=True, mirror_augment=True, epochs=30)
    model, res = finetune(ds, tiny_voxnet(), s)
    assert model.config.output_offset == "segment" and model.config.feature_norm
    assert not torch.allclose(model.feat_mean, torch.zeros_like(model.feat_mean))  # stats were set
    sp = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    assert res["split"]["train"] == len(sp.train)  # the reported split counts problems, not mirror copies
    mid = float(matched_error(midpoint_baseline(ds.starts_goals_m()[sp.test]), ds.labels_m()[sp.test]).mean())
    assert res["test_error_m"] < mid
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, model.config,
                    {"label_frame": ds.frame.to_dict(), "grid": SPEC.to_dict(), "n_labels": 3})
    p = load_predictor(path)
    i = int(sp.test[0])
    got = p.predict(ds.grid(i), ds.starts_goals_m()[i, 0], ds.starts_goals_m()[i, 1])
    want = ds.denormalize(predict_normalized(model, ds, [i])).reshape(3, 3)
    assert np.allclose(got, want, atol=1e-5)
    # the planners' signature checks the grid first: the trained one predicts the same, another is refused
    np.testing.assert_array_equal(p.predict_on(ds.grid(i), SPEC, *ds.starts_goals_m()[i]), got)
    other = GridSpec(SPEC.origin, SPEC.voxel_size * 2, SPEC.shape)
    with pytest.raises(BrrtInputError, match="trained on the grid"):
        p.predict_on(ds.grid(i), other, *ds.starts_goals_m()[i])
    with pytest.raises(ConfigError):
        FinetuneSettings(output_offset="middle")


def test_problem_frame_trains_with_cached_features_and_the_checkpoint_predicts_the_same(ds, tmp_path):
    s = tiny_settings(frame="problem", output_offset="segment", epochs=30)
    model, res = finetune(ds, tiny_voxnet(), s)
    assert model.config.frame == "problem" and res["feature_cache"]
    sp = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    mid = float(matched_error(midpoint_baseline(ds.starts_goals_m()[sp.test]), ds.labels_m()[sp.test]).mean())
    assert res["test_error_m"] < mid
    # the cached-feature head and the whole network agree: features_of warps the grid along each problem
    t = tensor_dataset(ds, sp.test[:4])
    with torch.no_grad():
        whole = model(t.tensors[0], t.tensors[1])
        head = model.head(model.features_of(t.tensors[0], t.tensors[1]), t.tensors[1])
        plain = model.head(model.features(t.tensors[0]).flatten(1), t.tensors[1])
    assert torch.allclose(whole, head) and not torch.allclose(whole, plain)
    path = tmp_path / "m.pt"
    save_checkpoint(path, model, model.config,
                    {"label_frame": ds.frame.to_dict(), "grid": SPEC.to_dict(), "n_labels": 3})
    p = load_predictor(path)
    i = int(sp.test[0])
    got = p.predict(ds.grid(i), ds.starts_goals_m()[i, 0], ds.starts_goals_m()[i, 1])
    assert np.allclose(got, ds.denormalize(predict_normalized(model, ds, [i])).reshape(3, 3), atol=1e-5)
    with pytest.raises(ConfigError, match="frame"):
        FinetuneSettings(frame="scene")
