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
