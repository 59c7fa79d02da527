"""VoxNet and BottleneckNet: shapes, parameter counts, frozen features."""

from __future__ import annotations

import pytest
import torch
from torch.utils.data import TensorDataset

from brrt.errors import BrrtInputError
from brrt.learning.train import train_regressor
from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNet, VoxNetConfig, conv_output_shape


def test_voxnet_logits_shape_on_a_32_cube():
    net = VoxNet(VoxNetConfig(n_classes=7)).eval()
    out = net(torch.zeros(3, 1, 32, 32, 32))
    assert out.shape == (3, 7)
    assert conv_output_shape(net.config) == (6, 6, 6)
    assert net.config.feature_dim == 6912


def test_voxnet_parameter_counts_match_the_published_architecture():
    # features 4,032 + 27,680; hidden 6912*128 + 128; output 129 K
    assert VoxNet(VoxNetConfig(n_classes=10)).param_count() == 917_866
    # the 921,736 of Patil et al. is VoxNet with a 40-way (ModelNet40) output
    assert VoxNet(VoxNetConfig(n_classes=40)).param_count() == 921_736
    net = VoxNet()
    assert sum(p.numel() for p in net.features.parameters()) == 31_712
    layers = [type(m).__name__ for m in net.features] + [type(m).__name__ for m in net.head]
    assert layers == ["Conv3d", "LeakyReLU", "Dropout", "Conv3d", "LeakyReLU", "MaxPool3d", "Dropout",
                      "Flatten", "Linear", "ReLU", "Dropout", "Linear"]  # fmt: skip
    assert [m.p for m in net.modules() if isinstance(m, torch.nn.Dropout)] == [0.2, 0.3, 0.4]
    assert net.features[0].stride == (2, 2, 2) and net.features[0].kernel_size == (5, 5, 5)


def test_voxnet_config_rejects_an_input_too_small():
    with pytest.raises(BrrtInputError, match="too small"):
        VoxNetConfig(in_shape=(8, 8, 8))


def test_bottleneck_net_has_nine_linear_outputs_and_uses_the_condition():
    torch.manual_seed(0)
    net = BottleneckNet().eval()
    grid = torch.rand(4, 1, 32, 32, 32) * 2 - 1
    cond = torch.rand(4, 6)
    out = net(grid, cond)
    assert out.shape == (4, 9)
    assert not torch.equal(out, net(grid, cond + 1.0))  # start/goal enter the last layer
    assert (out < 0).any()  # no softmax / squashing at the output
    assert net.param_count() == 917_791
    assert net.param_count(trainable_only=True) == 886_079


def test_bottleneck_net_frozen_features_stay_bit_identical_while_dense_layers_learn():
    torch.manual_seed(1)
    net = BottleneckNet(BottleneckNetConfig(freeze_features=True))
    assert all(not p.requires_grad for p in net.features.parameters())
    assert all(p.requires_grad for p in net.hidden.parameters()) and all(p.requires_grad for p in net.out.parameters())
    before = {k: v.clone() for k, v in net.state_dict().items()}
    ds = TensorDataset(torch.rand(12, 1, 32, 32, 32) * 2 - 1, torch.rand(12, 6), torch.rand(12, 9))
    train_regressor(net, ds, ds, epochs=2, batch_size=4, patience=5, seed=0)
    after = net.state_dict()
    for k in before:
        if k.startswith("features."):
            assert torch.equal(before[k], after[k]), k
    assert not torch.equal(before["hidden.1.weight"], after["hidden.1.weight"])
    assert not torch.equal(before["out.weight"], after["out.weight"])


def test_bottleneck_net_from_voxnet_copies_the_features_and_unfreezes_on_request():
    torch.manual_seed(2)
    vox = VoxNet()
    net = BottleneckNet.from_voxnet(vox, BottleneckNetConfig(freeze_features=False))
    assert net.config.backbone == vox.config
    for (ka, a), (kb, b) in zip(vox.features.state_dict().items(), net.features.state_dict().items()):
        assert ka == kb and torch.equal(a, b)
    assert all(p.requires_grad for p in net.features.parameters())
