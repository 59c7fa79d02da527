"""The heatmap head (finetune.head: heatmap): its points lie on the problem-frame lattice and turn with the scene,
it fine-tunes with the convolutions frozen and finds a wall's hole, its checkpoint predicts by itself, and its
settings are checked and recorded apart from the dense head's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import yaml

from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.learning.checkpoint import load_checkpoint, save_checkpoint
from brrt.learning.finetune import (
    FinetuneSettings,
    build_model,
    finetune,
    fit,
    fit_settings,
    predict_normalized,
    scene_split,
    tensor_dataset,
)
from brrt.learning.heatmap import HeatmapNet, HeatmapNetConfig, cell_centres, lattice_size
from brrt.learning.metrics import matched_error, midpoint_baseline, segment_baseline
from brrt.learning.predict import load_predictor
from brrt.learning.voxnet import BottleneckNet, VoxNetConfig, problem_frame
from tests.conftest import REPO
from tests.learning.test_finetune import SPEC, tiny_settings, tiny_voxnet, wall_scene_dataset


def heatmap_settings(**kw) -> FinetuneSettings:
    return tiny_settings(**{"head": "heatmap", "frame": "problem", "feature_norm": True, "heatmap_width": 8,
                            "epochs": 40, "patience": 10, **kw})  # fmt: skip


@pytest.fixture(scope="module")
def ds():
    return wall_scene_dataset()


def test_lattice_cells_are_the_second_convolutions_receptive_field_centres():
    b = VoxNetConfig()
    assert lattice_size(b) == (12, 12, 12)  # 32 -> 14 (5³, stride 2) -> 12 (3³)
    u = cell_centres(12, 32)
    # cell 0 of conv2 covers conv1 cells 0..2, centred on conv1 cell 1, centred on voxels 2..6 -> voxel 4
    assert u[0].item() == pytest.approx((2 * 4 + 1) / 32 - 1)
    assert torch.allclose(u[1:] - u[:-1], torch.full((11,), 2 * 2 / 32))  # one cell per conv1 stride (2 voxels)
    # the stride leaves voxel 31 out: the last cell is centred on voxel 26, not the mirror of voxel 4
    assert u[-1].item() == pytest.approx((2 * 26 + 1) / 32 - 1)


def test_points_lie_among_the_cells_and_turn_with_the_scene():
    """The heatmap head sees the start and goal only through the problem frame, so a quarter turn of the scene
    about the base z axis (grid, start, goal) turns its predictions exactly (to rounding)."""
    torch.manual_seed(2)
    net = HeatmapNet(HeatmapNetConfig(width=8)).eval()
    grid = torch.rand(3, 1, 32, 32, 32) * 2 - 1
    cond = torch.rand(3, 6) * 1.2 - 0.6

    def turn(p):  # (x, y, z) -> (-y, x, z), on every xyz triple
        q = p.reshape(len(p), -1, 3)
        return torch.stack([-q[..., 1], q[..., 0], q[..., 2]], dim=-1).reshape(p.shape)

    with torch.no_grad():
        out = net(grid, cond)
        out_t = net(grid.flip(3).transpose(2, 3), turn(cond))
        q = net.points(net.features_of(grid, cond), cond)
    assert out.shape == (3, 9)
    assert torch.allclose(out_t, turn(out), atol=1e-4)
    lim = float(net.coords.abs().max())
    assert float(q.abs().max()) <= lim + 1e-6  # a weighted mean of cell centres
    origin, rot = problem_frame(cond)
    assert torch.allclose(out.reshape(3, 3, 3), origin[:, None] + q @ rot.transpose(1, 2), atol=1e-6)
    with torch.enable_grad():  # the training path (autograd, torch's convolutions) computes the same
        assert torch.allclose(net(grid, cond).detach(), out, atol=1e-5)


@pytest.mark.slow  # a heatmap-head fit: 49 s on the slow machine of 2026-12-25, the suite's second heaviest
def test_heatmap_fine_tune_keeps_the_convolutions_frozen_finds_the_hole_and_round_trips(ds, tmp_path):
    s = heatmap_settings()
    vox = tiny_voxnet()
    model, res = finetune(ds, vox, s)
    assert isinstance(model, HeatmapNet) and res["feature_cache"]
    assert all(torch.equal(a, b)
               for a, b in zip(model.features.state_dict().values(), vox.features.state_dict().values()))
    assert not torch.equal(model.feat_std, torch.ones_like(model.feat_std))  # standardization set from training
    assert res["trainable_params"] < res["params"]
    sp = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    sg = ds.starts_goals_m()[sp.test]
    labels = ds.labels_m()[sp.test]
    mid = float(matched_error(midpoint_baseline(sg), labels).mean())
    seg = float(matched_error(segment_baseline(sg, [0.25, 0.5, 0.75]), labels).mean())
    assert res["test_error_m"] < 0.6 * min(mid, seg)
    # cached-feature head == whole network; the checkpoint rebuilds it and the predictor serves it
    t = tensor_dataset(ds, sp.test[:4])
    with torch.no_grad():
        assert torch.allclose(model(t.tensors[0], t.tensors[1]),
                              model.head(model.features_of(t.tensors[0], t.tensors[1]), t.tensors[1]))  # fmt: skip
    path = tmp_path / "m.pt"
    extra = {"label_frame": ds.frame.to_dict(), "grid": SPEC.to_dict(), "n_labels": 3, "finetune": fit_settings(s)}
    save_checkpoint(path, model, model.config, extra)
    assert torch.load(path, weights_only=True)["model_type"] == "HeatmapNet"
    loaded, config, got_extra = load_checkpoint(path)
    assert type(loaded) is HeatmapNet and config == model.config and got_extra["finetune"]["head"] == "heatmap"
    assert all(not p.requires_grad for p in loaded.features.parameters())
    p = load_predictor(path)
    i = int(sp.test[0])
    got = p.predict(ds.grid(i), ds.starts_goals_m()[i, 0], ds.starts_goals_m()[i, 1])
    assert np.allclose(got, ds.denormalize(predict_normalized(model, ds, [i])).reshape(3, 3), atol=1e-5)
    _, again = finetune(ds, tiny_voxnet(), s)  # deterministic for a seed
    assert again["test_error_m"] == res["test_error_m"]


def test_heatmap_ablation_modes_train_the_convolutions_and_the_dense_head_is_unchanged(ds):
    vox = tiny_voxnet(seed=5)
    s = heatmap_settings()
    tuned = build_model("tune_all", vox, s)
    scratch = build_model("scratch", vox, s)
    assert isinstance(tuned, HeatmapNet) and isinstance(scratch, HeatmapNet)
    assert torch.equal(tuned.features[0].weight, vox.features[0].weight)
    assert not torch.equal(scratch.features[0].weight, vox.features[0].weight)
    sp = scene_split(ds)
    hist = fit(tuned, tensor_dataset(ds, sp.train), tensor_dataset(ds, sp.val), epochs=1, batch_size=16, threads=1)
    assert not hist["cached"] and not torch.equal(tuned.features[0].weight, vox.features[0].weight)
    assert isinstance(build_model("frozen", vox, dataclasses.replace(s, head="dense")), BottleneckNet)


def test_settings_check_the_head_and_record_only_the_heads_own_keys():
    with pytest.raises(ConfigError, match="finetune.head"):
        FinetuneSettings(head="conv")
    with pytest.raises(ConfigError, match="frame"):
        FinetuneSettings(head="heatmap", frame="world")
    with pytest.raises(ConfigError, match="heatmap_width"):
        FinetuneSettings(head="heatmap", frame="problem", heatmap_width=0)
    with pytest.raises(ConfigError, match="problem frame"):
        HeatmapNetConfig(frame="world")
    with pytest.raises(ConfigError, match="cond_dim"):
        HeatmapNetConfig(cond_dim=3)
    with pytest.raises(ConfigError, match="cubic"):
        HeatmapNetConfig(backbone=VoxNetConfig(in_shape=(32, 32, 24)))
    dense = fit_settings(FinetuneSettings(frame="problem"))
    heat = fit_settings(FinetuneSettings(head="heatmap", frame="problem"))
    # a dense record is what checkpoints held before the heatmap head existed: no keys of the other head
    assert not {"head", "heatmap_width"} & set(dense) and {"fc_hidden", "dropout", "output_offset"} <= set(dense)
    assert heat["head"] == "heatmap" and heat["heatmap_width"] == 32
    assert not {"fc_hidden", "dropout", "output_offset", "ablations"} & set(heat)


def test_the_heatmap_conf_group_composes_into_valid_settings():
    """conf/finetune/heatmap.yaml extends default.yaml (what `-S finetune=heatmap` selects)."""
    base = yaml.safe_load((REPO / "conf" / "finetune" / "default.yaml").read_text())
    over = yaml.safe_load((REPO / "conf" / "finetune" / "heatmap.yaml").read_text())
    assert over.pop("defaults") == ["default", "_self_"]
    assert set(over) <= set(base)  # only keys the default defines
    s = from_mapping(FinetuneSettings, {**base, **over}, "finetune")
    assert s.head == "heatmap" and s.frame == "problem" and s.heatmap_width == base["heatmap_width"]
    assert from_mapping(FinetuneSettings, base, "finetune").head == "dense"  # the default stays the paper's


def test_the_stage_with_the_heatmap_head_reports_it_and_writes_a_heatmap_checkpoint(ds, tmp_path):
    from pipeline.finetune import run
    from tests.learning.test_finetune import stage_cfg, write_stage_inputs

    write_stage_inputs(tmp_path, ds, tiny_voxnet())
    cfg = stage_cfg(tmp_path, head="heatmap", heatmap_width=8, mirror_augment=False, ablations=False)
    report = run(cfg, tmp_path)
    assert report["head"] == "heatmap" and report["ablations"] == {}
    assert report["trainable_params"] < report["params"]
    path = tmp_path / "data" / "finetune" / "model.pt"
    assert torch.load(path, weights_only=True)["model_type"] == "HeatmapNet"
    _, _, extra = load_checkpoint(path)
    assert extra["finetune"]["head"] == "heatmap" and "fc_hidden" not in extra["finetune"]
    p = load_predictor(path)
    assert isinstance(p.model, HeatmapNet)
    sg = ds.starts_goals_m()[:2]
    pts = p.predict_batch(ds.grids[ds.grid_index[:2]], sg[:, 0], sg[:, 1])
    assert pts.shape == (2, 3, 3) and np.all(np.isfinite(pts))
    with pytest.raises(ConfigError, match="frame"):
        run(stage_cfg(tmp_path, head="heatmap", frame="world", ablations=False), tmp_path)


# ------------------------------------------------------------------------------------------------ geodesic fields
def test_the_geodesic_lattice_is_the_fields_in_metres_warped_and_pooled_and_is_memoized(ds):
    """The network computes the fields in the normalized frame (grid box [-1, 1]³, lengths / half extent): the same
    lattice as the fields of the grid in metres (brrt.learning.geodesic, as benchmarks/finetune_geodesic.py makes
    them), resampled along the problem frame and pooled; a problem asked again comes from the memo."""
    from brrt.learning.geodesic import FIELDS, GeodesicFields, pool_to_lattice
    from brrt.learning.heatmap import FIELD_MEMO
    from brrt.learning.voxnet import problem_grid

    h = ds.frame.half_extent
    net = HeatmapNet(HeatmapNetConfig(geodesic=True, geodesic_tool_radius=0.05 / h, geodesic_tau=0.12 / h)).eval()
    assert net.config.lattice_channels == 32 + len(FIELDS) and net.feat_mean.shape == (36,)
    idx = np.arange(6)
    grids = torch.from_numpy(ds.grids[ds.grid_index[idx]]).unsqueeze(1)
    cond = torch.from_numpy(ds.inputs[idx]).float()
    got = net.fields_of(grids, cond)
    gf = GeodesicFields(np.asarray(SPEC.origin), SPEC.voxel_size, 0.05, 0.12)
    sg = ds.starts_goals_m()
    world = torch.from_numpy(np.stack([gf.fields(ds.grid(i), sg[i, 0], sg[i, 1]) for i in idx]))
    want = pool_to_lattice(problem_grid(world, cond), 12)
    assert got.shape == (6, 4, 12, 12, 12) and torch.allclose(got, want, atol=1e-5)
    assert float(got[:, 0].max()) > 0.9  # the short paths pass through the lattice (through the wall's hole)
    assert len(net._field_memo) == 6
    again = net.fields_of(grids[2:4], cond[2:4])
    assert len(net._field_memo) == 6 and torch.equal(again, got[2:4])
    with torch.no_grad():  # the features: conv2's lattice, then the fields
        feat = net.features_of(grids, cond)
    assert feat.shape == (6, 36, 12, 12, 12) and torch.equal(feat[:, 32:], got)
    assert FIELD_MEMO >= 4 * len(ds)  # a stage-sized fit's problems fit in the memo


@pytest.mark.slow  # two heatmap-head fits: 41 s on the slow machine of 2026-12-25
def test_geodesic_fine_tune_finds_the_hole_better_keeps_the_convolutions_frozen_and_round_trips(ds, tmp_path):
    s = heatmap_settings(geodesic=True, epochs=25)
    with pytest.raises(BrrtInputError, match=r"the fields need the robot's tool radius \(robot\.tool_radius\)$"):
        finetune(ds, tiny_voxnet(), s)
    vox = tiny_voxnet()
    model, res = finetune(ds, vox, s, tool_radius=0.05)
    _, plain = finetune(ds, tiny_voxnet(), dataclasses.replace(s, geodesic=False))
    assert isinstance(model, HeatmapNet) and model.config.geodesic and res["feature_cache"]
    h = ds.frame.half_extent
    assert model.config.geodesic_tool_radius == pytest.approx(0.05 / h)
    assert model.config.geodesic_tau == pytest.approx(0.12 / h)
    assert all(torch.equal(a, b)
               for a, b in zip(model.features.state_dict().values(), vox.features.state_dict().values()))
    assert model.feat_std.shape == (4 + 4,) and float(model.feat_std[4:].min()) > 1e-3  # the fields standardized too
    # the hole is where the short paths run: the fields find it better than the tiny convolutions alone
    assert res["test_error_m"] < 0.6 * plain["test_error_m"]
    path = tmp_path / "m.pt"
    extra = {"label_frame": ds.frame.to_dict(), "grid": SPEC.to_dict(), "n_labels": 3, "finetune": fit_settings(s)}
    save_checkpoint(path, model, model.config, extra)
    loaded, config, got_extra = load_checkpoint(path)
    assert config == model.config and got_extra["finetune"]["geodesic"] is True
    p = load_predictor(path)
    sp = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    i = int(sp.test[0])
    got = p.predict(ds.grid(i), ds.starts_goals_m()[i, 0], ds.starts_goals_m()[i, 1])
    assert np.allclose(got, ds.denormalize(predict_normalized(model, ds, [i])).reshape(3, 3), atol=1e-5)
    # the ablations that train the convolutions run the fields once per problem (the memo), not once per batch
    tuned = build_model("tune_all", vox, s, geodesic_n=(0.05 / h, 0.12 / h))
    hist = fit(tuned, tensor_dataset(ds, sp.train), tensor_dataset(ds, sp.val), epochs=2, batch_size=16, threads=1)
    assert not hist["cached"] and not torch.equal(tuned.features[0].weight, vox.features[0].weight)
    assert tuned.geodesic_fields.n_query == len(sp.train) + len(sp.val)


def test_geodesic_settings_are_checked_recorded_with_the_heatmap_head_and_compose():
    with pytest.raises(ConfigError, match="finetune.geodesic"):
        FinetuneSettings(geodesic=True)  # the dense head
    with pytest.raises(ConfigError, match="geodesic_tau"):
        FinetuneSettings(head="heatmap", frame="problem", geodesic=True, geodesic_tau=0.0)
    with pytest.raises(ConfigError, match="geodesic_tau"):
        HeatmapNetConfig(geodesic=True, geodesic_tool_radius=0.05)
    with pytest.raises(ConfigError, match="geodesic_tool_radius"):
        HeatmapNetConfig(geodesic=True, geodesic_tool_radius=-1.0, geodesic_tau=0.1)
    with pytest.raises(ConfigError, match="lattice"):
        HeatmapNetConfig(backbone=VoxNetConfig(conv1_stride=1), geodesic=True, geodesic_tau=0.1)
    # the dense head's record is unchanged by the fields' keys; the heatmap head records them
    assert not {"geodesic", "geodesic_tau"} & set(fit_settings(FinetuneSettings(frame="problem")))
    assert fit_settings(FinetuneSettings(head="heatmap", frame="problem"))["geodesic"] is False
    base = yaml.safe_load((REPO / "conf" / "finetune" / "default.yaml").read_text())
    heat = yaml.safe_load((REPO / "conf" / "finetune" / "heatmap.yaml").read_text())
    geo = yaml.safe_load((REPO / "conf" / "finetune" / "geodesic.yaml").read_text())
    assert geo.pop("defaults") == ["heatmap", "_self_"] and heat.pop("defaults") == ["default", "_self_"]
    assert set(geo) <= set(base)
    s = from_mapping(FinetuneSettings, {**base, **heat, **geo}, "finetune")
    assert s.head == "heatmap" and s.geodesic and s.geodesic_tau == base["geodesic_tau"]
    assert base["geodesic"] is False


def test_the_stage_with_the_geodesic_fields_needs_the_tool_radius_and_records_it(ds, tmp_path):
    from pipeline.finetune import run
    from tests.learning.test_finetune import stage_cfg, write_stage_inputs

    write_stage_inputs(tmp_path, ds, tiny_voxnet())
    cfg = stage_cfg(tmp_path, head="heatmap", heatmap_width=8, mirror_augment=False, ablations=False, geodesic=True)
    cfg["finetune"]["epochs"] = 4
    with pytest.raises(ConfigError, match="robot.tool_radius"):
        run(cfg, tmp_path)
    report = run({**cfg, "robot": {"tool_radius": 0.05}}, tmp_path)
    assert report["head"] == "heatmap" and report["geodesic"] == {"tool_radius_m": 0.05, "tau_m": 0.12}
    path = tmp_path / "data" / "finetune" / "model.pt"
    model, config, extra = load_checkpoint(path)
    assert config.geodesic and extra["geodesic"]["tool_radius_m"] == 0.05 and extra["finetune"]["geodesic"] is True
    p = load_predictor(path)
    sg = ds.starts_goals_m()[:2]
    pts = p.predict_batch(ds.grids[ds.grid_index[:2]], sg[:, 0], sg[:, 1])
    assert pts.shape == (2, 3, 3) and np.all(np.isfinite(pts))
