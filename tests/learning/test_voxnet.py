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
    # the frozen convolutions 31,712 (above); new dense layers 6912*128 + 128, then (128 + 6)*9 + 9
    dense = 6912 * 128 + 128 + (128 + 6) * 9 + 9
    assert net.param_count(trainable_only=True) == dense == 886_079
    assert net.param_count() == 31_712 + dense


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


# ------------------------------------------------------------------------------------------------ problem frame
def test_problem_grid_is_the_grid_itself_along_x_and_a_quarter_turn_along_y():
    from brrt.learning.voxnet import problem_frame, problem_grid

    torch.manual_seed(4)
    g = torch.randn(2, 1, 32, 32, 32)
    cond = torch.tensor([[-0.5, 0.0, 0.0, 0.5, 0.0, 0.0], [0.0, -0.3, 0.0, 0.0, 0.3, 0.0]])
    origin, rot = problem_frame(cond)
    assert torch.allclose(origin, torch.zeros(2, 3)) and torch.allclose(rot[0], torch.eye(3))
    assert torch.allclose(rot[1], torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]))
    out = problem_grid(g, cond)
    assert torch.equal(out[0], g[0])  # voxel centres land on voxel centres: exact
    # start to goal along +y: problem x = base y, problem y = -base x, so out[i, j, k] = g[31 - j, i, k]
    assert torch.equal(out[1, 0], g[1, 0].flip(0).permute(1, 0, 2))


def test_problem_frame_is_orthonormal_z_up_and_handles_vertical_problems():
    from brrt.learning.voxnet import problem_frame

    torch.manual_seed(5)
    cond = torch.rand(64, 6) * 2 - 1
    cond[:4, 3:] = cond[:4, :3] + torch.tensor([0.0, 0.0, 0.7])  # vertical: z is then the base's x made orthogonal
    origin, rot = problem_frame(cond)
    assert torch.allclose(origin, 0.5 * (cond[:, :3] + cond[:, 3:]))
    assert torch.allclose(rot.transpose(1, 2) @ rot, torch.eye(3).expand(64, 3, 3), atol=1e-5)
    assert torch.allclose(torch.linalg.det(rot), torch.ones(64), atol=1e-5)
    u = cond[:, 3:] - cond[:, :3]
    assert torch.allclose(rot[:, :, 0], u / u.norm(dim=1, keepdim=True), atol=1e-6)
    steep = (u / u.norm(dim=1, keepdim=True))[:, 2].abs() > 0.95
    assert steep[:4].all() and (rot[~steep, 2, 2] > 0).all()  # z points up wherever start-goal is not near vertical
    assert torch.allclose(rot[:4, :, 2], torch.tensor([1.0, 0.0, 0.0]).expand(4, 3), atol=1e-6)


def test_problem_frame_network_turns_with_the_scene():
    """A quarter turn of the scene about the base z axis (grid, start, goal) turns the predictions with it, as far
    as they come from the grid (the start and goal also enter the last layer as base-frame numbers, which carry
    where the problem lies relative to the robot; zeroed here); the world-frame network has no such symmetry."""
    torch.manual_seed(6)
    grid = torch.rand(3, 1, 32, 32, 32) * 2 - 1
    cond = torch.rand(3, 6) * 1.2 - 0.6

    def turn(p):  # (x, y, z) -> (-y, x, z), on every xyz triple
        q = p.reshape(len(p), -1, 3)
        return torch.stack([-q[..., 1], q[..., 0], q[..., 2]], dim=-1).reshape(p.shape)

    grid_t = grid.flip(3).transpose(2, 3)  # g_t[i, j] = g[j, 31 - i]: the same turn of the voxels
    outs = {}
    for frame in ("world", "problem"):
        torch.manual_seed(7)
        net = BottleneckNet(BottleneckNetConfig(fc_hidden=16, frame=frame)).eval()
        with torch.no_grad():
            net.out.weight[:, 16:] = 0.0
            outs[frame] = (net(grid, cond), net(grid_t, turn(cond)))
    a, b = outs["problem"]
    assert torch.allclose(b, turn(a), atol=1e-4)
    a, b = outs["world"]
    assert not torch.allclose(b, turn(a), atol=1e-2)


def test_problem_frame_config_needs_start_goal_and_a_cube():
    from brrt.errors import ConfigError

    with pytest.raises(ConfigError, match="frame"):
        BottleneckNetConfig(frame="scene")
    with pytest.raises(ConfigError, match="cond_dim 6"):
        BottleneckNetConfig(frame="problem", cond_dim=3)
    with pytest.raises(ConfigError, match="cubic"):
        BottleneckNetConfig(backbone=VoxNetConfig(in_shape=(32, 32, 24)), frame="problem")


def test_inference_convolutions_match_the_training_path_and_problem_grid_matches_affine_grid():
    from torch import nn

    from brrt.learning.voxnet import _run_features, problem_frame, problem_grid

    torch.manual_seed(3)
    net = BottleneckNet(BottleneckNetConfig(frame="problem")).eval()
    g = torch.rand(3, 1, 32, 32, 32) * 2 - 1
    cond = torch.rand(3, 6) * 1.6 - 0.8
    with torch.no_grad():
        fast = _run_features(net.features, g)  # oneDNN directly (no autograd, eval, CPU)
    slow = net.features(g).detach()  # autograd on: torch's own Conv3d dispatch
    assert fast.shape == slow.shape and torch.allclose(fast, slow, atol=1e-5)
    # the broadcast sample points equal affine_grid's for the same frame (torch's (W, H, D) coordinate order)
    origin, rot = problem_frame(cond)
    p = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    theta = torch.cat([p @ rot @ p, (origin @ p)[:, :, None]], dim=2)
    ref = nn.functional.grid_sample(g, nn.functional.affine_grid(theta, list(g.shape), align_corners=False),
                                    align_corners=False)  # fmt: skip
    assert torch.allclose(problem_grid(g, cond), ref, atol=1e-4)
    assert not torch.allclose(problem_grid(g, cond), g, atol=1e-2)  # and it is a real resampling


def _grid_sample_path(monkeypatch, g, cond):
    """problem_grid with the compiled kernel switched off: torch's grid_sample."""
    import brrt.learning.voxnet as voxnet

    with monkeypatch.context() as m:
        m.setattr(voxnet, "_warpcore", None)
        return voxnet.problem_grid(g, cond)


def test_compiled_problem_grid_is_grid_sample_bit_for_bit_whatever_the_thread_count(monkeypatch):
    import brrt.learning.voxnet as voxnet

    assert voxnet._warpcore is not None, "brrt.learning._warpcore is not built: run make install"
    torch.manual_seed(4)
    g = torch.rand(3, 1, 32, 32, 32) * 2 - 1
    g[1] = torch.where(g[1] > 0.6, 1.0, -1.0)  # an occupancy-like grid too
    # frames inside the box, one start-goal pair near vertical (the frame's other branch), one far outside the box
    cond = torch.rand(3, 6) * 1.6 - 0.8
    cond[1, 3:6] = cond[1, 0:3] + torch.tensor([0.01, -0.02, 0.9])
    cond[2] = cond[2] * 2.5
    ref = _grid_sample_path(monkeypatch, g, cond)
    prev = torch.get_num_threads()
    try:
        outs = []
        for threads in (1, 2, 3):
            torch.set_num_threads(threads)
            outs.append(voxnet.problem_grid(g, cond))
            outs.append(torch.cat([voxnet.problem_grid(g[i : i + 1], cond[i : i + 1]) for i in range(3)]))
    finally:
        torch.set_num_threads(prev)
    for out in outs:
        assert out.shape == (3, 1, 32, 32, 32) and out.dtype == torch.float32
        assert torch.equal(out, ref)
    assert not torch.equal(ref[0], g[0])  # a real resampling
    assert (ref[2] == 0).any() and (ref[2] != 0).any()  # partly outside the box: zeros there
    # more than one channel
    g2 = torch.rand(2, 2, 32, 32, 32) * 2 - 1
    assert torch.equal(voxnet.problem_grid(g2, cond[:2]), _grid_sample_path(monkeypatch, g2, cond[:2]))


def test_problem_grid_takes_grid_sample_where_the_kernel_does_not_apply(monkeypatch):
    import brrt.learning.voxnet as voxnet

    calls = []
    real = voxnet._problem_grid_native
    monkeypatch.setattr(voxnet, "_problem_grid_native", lambda *a: calls.append(1) or real(*a))
    torch.manual_seed(6)
    g = torch.rand(1, 1, 32, 32, 32) * 2 - 1
    cond = torch.rand(1, 6) * 1.6 - 0.8
    voxnet.problem_grid(g, cond)
    assert len(calls) == 1  # float32 CPU: compiled
    out64 = voxnet.problem_grid(g.double(), cond.double())  # float64: grid_sample
    gg = g.clone().requires_grad_(True)
    out_grad = voxnet.problem_grid(gg, cond)  # a grid that needs gradients: grid_sample (autograd)
    assert len(calls) == 1
    assert out64.dtype == torch.float64 and out_grad.requires_grad
    out_grad.sum().backward()
    assert gg.grad is not None and gg.grad.abs().sum() > 0
    with torch.no_grad():
        assert len(calls) == 1 and voxnet.problem_grid(gg, cond) is not None and len(calls) == 2


def test_conv_weights_are_channels_last_and_load_from_either_layout():
    torch.manual_seed(5)
    net = VoxNet().eval()
    conv = [m for m in net.features if isinstance(m, torch.nn.Conv3d)]
    assert all(m.weight.is_contiguous(memory_format=torch.channels_last_3d) for m in conv)
    x = torch.rand(2, 1, 32, 32, 32) * 2 - 1
    with torch.no_grad():
        ref = net(x)
    # a state dict saved in the standard (NCDHW) layout loads into the same network, values unchanged
    state = {k: v.contiguous() for k, v in net.state_dict().items()}
    assert not state["features.3.weight"].is_contiguous(memory_format=torch.channels_last_3d)
    other = VoxNet().eval()
    other.load_state_dict(state)
    assert conv[1].weight.stride() == [m for m in other.features if isinstance(m, torch.nn.Conv3d)][1].weight.stride()
    with torch.no_grad():
        assert torch.equal(other(x), ref)


def test_compiled_problem_grid_checks_its_buffers():
    import numpy as np

    from brrt.learning import _warpcore

    g, o, r, u = (np.zeros(n, np.float32) for n in (8, 3, 9, 2))
    out = np.zeros(8, np.float32)
    _warpcore.problem_grid(g, o, r, u, out, 1, 1, 2, 2, 2, 2)  # the right sizes
    with pytest.raises(ValueError, match="grid has 32 bytes"):
        _warpcore.problem_grid(g, o, r, u, out, 1, 1, 3, 2, 2, 2)
    with pytest.raises(ValueError, match="out has"):
        _warpcore.problem_grid(g, o, r, u, np.zeros(7, np.float32), 1, 1, 2, 2, 2, 2)
    with pytest.raises(ValueError, match="positive"):
        _warpcore.problem_grid(g, o, r, u, out, 1, 0, 2, 2, 2, 2)
    with pytest.raises(ValueError, match="not C-contiguous"):
        _warpcore.problem_grid(g, o, r, u, np.zeros(16, np.float32)[::2], 1, 1, 2, 2, 2, 2)
