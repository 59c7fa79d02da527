"""benchmarks/finetune_heatmap.py: its cell centres are the convolutions' receptive-field centres, and its
soft-argmax returns the cell a heatmap picks."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(scope="module")
def hm(benchmark_module):
    return benchmark_module("finetune_heatmap")


def test_cell_centres_are_the_receptive_field_centres(hm):
    from brrt.learning.voxnet import VoxNet

    net = VoxNet()
    conv1, conv2 = net.features[0], net.features[3]
    n = 32
    x = (2 * torch.arange(n, dtype=torch.float32) + 1) / n - 1  # voxel centres along the first axis
    grid = x[:, None, None].expand(n, n, n)[None, None].contiguous()
    with torch.no_grad():
        # averaging kernels of the network's own sizes and strides: the output is the mean voxel centre seen
        a = torch.nn.functional.conv3d(grid, torch.full((1, 1, *conv1.kernel_size), 1 / conv1.weight[0].numel()),
                                       stride=conv1.stride)  # fmt: skip
        b = torch.nn.functional.conv3d(a, torch.full((1, 1, *conv2.kernel_size), 1 / conv2.weight[0, 0].numel()))
    m = b.shape[-1]
    assert m == 12
    assert torch.allclose(b[0, 0, :, 0, 0], hm.cell_centres(m, n), atol=1e-6)


def test_flat_heatmaps_give_the_mean_cell_and_the_geometry_channels_are_right(hm):
    n = 4
    u = torch.linspace(-0.75, 0.75, n)
    coords = torch.stack(torch.meshgrid(u, u, u, indexing="ij"))
    head = hm.HeatmapHead(2, coords, k=3, width=4)
    with torch.no_grad():
        for m in head.net:
            if isinstance(m, torch.nn.Conv3d):
                m.weight.zero_()
                m.bias.zero_()
    out = head(torch.zeros(1, 2, n, n, n), torch.tensor([0.3]))
    assert torch.allclose(out, torch.zeros(1, 3, 3), atol=1e-6)  # flat heatmaps: the mean of the cell centres

    geo = head.geometry(torch.tensor([0.3]))
    assert geo.shape == (1, 5, n, n, n)
    assert torch.allclose(geo[0, :3], coords)
    on_segment = (coords[1].abs() < 1e-6) & (coords[2].abs() < 1e-6) & (coords[0].abs() <= 0.3)
    assert not on_segment.any()  # no cell centre on the axis here; the nearest ones are 0.25 * sqrt(2) away
    d = geo[0, 3]
    expect = torch.sqrt((coords[0] - coords[0].clamp(-0.3, 0.3)) ** 2 + coords[1] ** 2 + coords[2] ** 2)
    assert torch.allclose(d, expect)
    assert torch.allclose(geo[0, 4], (coords[0] / 0.3).clamp(-3, 3))


def test_soft_argmax_follows_a_peaked_heatmap(hm):
    n = 4
    u = torch.linspace(-0.75, 0.75, n)
    coords = torch.stack(torch.meshgrid(u, u, u, indexing="ij"))
    head = hm.HeatmapHead(1, coords, k=1, width=2)
    peak = (1, 2, 3)

    class Peak(torch.nn.Module):
        def forward(self, x):
            h = torch.full((x.shape[0], 1, n, n, n), -50.0)
            h[:, :, peak[0], peak[1], peak[2]] = 50.0
            return h

    head.net = Peak()
    out = head(torch.zeros(2, 1, n, n, n), torch.tensor([0.2, 0.4]))
    assert out.shape == (2, 1, 3)
    assert torch.allclose(out[0, 0], coords[:, peak[0], peak[1], peak[2]], atol=1e-5)


def test_lattice_frames_round_trip_and_a_fit_keeps_its_best_epoch(hm):
    """The problem-frame labels map back to the world labels; the features are standardized on the training
    rows; a fit returns the head of its best validation epoch."""
    import numpy as np

    from brrt.geometry.voxel_grid import GridSpec
    from brrt.labelling.dataset import LabelEntry, build_label_dataset
    from brrt.learning.voxnet import VoxNet

    rng = np.random.default_rng(3)
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    grids = {f"s{i}": rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32) for i in range(3)}
    entries = [LabelEntry(problem_id=f"{sid}-{j}", scene_id=sid, family="f", start=rng.uniform(-0.5, 0.5, 3).tolist(),
                          goal=rng.uniform(-0.5, 0.5, 3).tolist(), labels=rng.uniform(-0.5, 0.9, (3, 3)),
                          label_clearance=rng.uniform(0, 0.05, 3), path_length=1.0, tree_size=10)
               for sid in grids for j in range(2)]  # fmt: skip
    ds = build_label_dataset(entries, grids, spec, 3)
    torch.manual_seed(0)
    net = VoxNet().eval()
    train, val = np.arange(4), np.arange(4, 6)
    lat = hm.Lattice(ds, net, train)
    idx = torch.arange(len(ds))
    assert np.allclose(lat.to_metres(idx, lat.q), ds.labels_m(), atol=1e-5)
    f = lat.Fn[torch.from_numpy(train)]
    assert torch.allclose(f.mean((0, 2, 3, 4)), torch.zeros(lat.channels), atol=1e-4)
    assert lat.Fn.shape == (len(ds), lat.channels, 12, 12, 12)
    head, rec = hm.fit_heatmap(lat, train, val, seed=0, epochs=4, patience=4, width=4)
    assert 1 <= rec["best_epoch"] <= rec["epochs_run"] <= 4
    v = torch.from_numpy(val)
    assert float(((lat.run(head, v) - lat.q[v]) ** 2).mean()) == pytest.approx(rec["best_val_loss"], rel=1e-6)


def test_point_losses_are_the_metric_and_its_ordered_forms(hm):
    import numpy as np

    from brrt.learning.metrics import matched_error

    gen = torch.Generator().manual_seed(0)
    pred, tgt = torch.randn(5, 3, 3, generator=gen), torch.randn(5, 3, 3, generator=gen)
    assert torch.isclose(hm.point_loss(pred, tgt, "mse"), ((pred - tgt) ** 2).mean())
    assert abs(float(hm.point_loss(pred, tgt, "dist")) - float((pred - tgt).norm(dim=-1).mean())) < 1e-5
    # matched: the test metric (order-free), never above the ordered distance, and blind to the points' order
    m = float(hm.point_loss(pred, tgt, "matched"))
    assert abs(m - matched_error(pred.numpy(), tgt.numpy()).mean()) < 1e-5
    assert m < float(hm.point_loss(pred, tgt, "dist"))
    assert abs(float(hm.point_loss(pred[:, [2, 0, 1]], tgt, "matched")) - m) < 1e-6
    p = pred.clone().requires_grad_(True)
    hm.point_loss(p, p.detach().clone(), "dist").backward()  # at zero distance: a finite gradient
    assert np.isfinite(p.grad.numpy()).all()
    with pytest.raises(ValueError, match="loss must be one of"):
        hm.point_loss(pred, tgt, "l1")
