"""VoxNet (Maturana & Scherer, IROS 2015) and the bottleneck regressor built on its convolutional features.

VoxNet, exactly as published (input ``1 x 32^3`` occupancy, values in [-1, 1])::

    Conv3d(1 -> 32, 5^3, stride 2) -> LeakyReLU(0.1) -> Dropout(0.2)         features
    Conv3d(32 -> 32, 3^3)          -> LeakyReLU(0.1) -> MaxPool3d(2) -> Dropout(0.3)
    flatten (32 * 6^3 = 6912) -> Linear(128) -> ReLU -> Dropout(0.4) -> Linear(K)   head

Parameter count: features 4,032 + 27,680 = 31,712; hidden layer 884,864; output ``129 K``. That is 917,866
for our 10 classes and 921,736 for ``K = 40`` (ModelNet40): the 921,736 that Patil et al. report is exactly
VoxNet with a 40-way output.

:class:`BottleneckNet` (the fine-tuned network of Patil, Rout & Kalaichelvi) keeps VoxNet's convolutional
``features`` (frozen by default), replaces the head by a new ``Linear(6912 -> fc_hidden)``, concatenates the
normalised start and goal (6 numbers) to its activations, and ends with a linear layer of 9 outputs (three
bottleneck points, no softmax): 917,791 parameters at the defaults, 886,079 of them trainable when frozen.

Configs are frozen dataclasses next to the models (nanoGPT's ``GPTConfig``); a checkpoint stores
``dataclasses.asdict(config)`` and :mod:`brrt.learning.checkpoint` rebuilds exactly the same network.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import torch
from torch import nn

from brrt.errors import ConfigError

try:
    from brrt.learning import _warpcore
except ImportError:  # not built (a source tree without `make install`): problem_grid takes grid_sample
    _warpcore = None

__all__ = [
    "VoxNetConfig",
    "VoxNet",
    "BottleneckNetConfig",
    "BottleneckNet",
    "conv_output_shape",
    "param_count",
    "problem_frame",
    "problem_grid",
]

Activation = Literal["relu", "leaky_relu"]
OutputOffset = Literal["none", "segment"]
Frame = Literal["world", "problem"]


def param_count(module: nn.Module, trainable_only: bool = False) -> int:
    """Number of parameters of ``module`` (only those with ``requires_grad`` when ``trainable_only``)."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only))


@dataclass(frozen=True)
class VoxNetConfig:
    """Hyper-parameters of :class:`VoxNet`; the defaults are Maturana & Scherer's VoxNet with 10 classes."""

    n_classes: int = 10
    in_shape: tuple[int, int, int] = (32, 32, 32)
    conv1_filters: int = 32
    conv1_kernel: int = 5
    conv1_stride: int = 2
    conv2_filters: int = 32
    conv2_kernel: int = 3
    pool: int = 2
    fc_hidden: int = 128
    dropout: tuple[float, float, float] = (0.2, 0.3, 0.4)  # after conv1, after the pool, after the hidden FC
    leaky_slope: float = 0.1
    hidden_activation: Activation = "relu"

    def __post_init__(self) -> None:
        object.__setattr__(self, "in_shape", tuple(int(v) for v in self.in_shape))
        object.__setattr__(self, "dropout", tuple(float(v) for v in self.dropout))
        for name in ("n_classes", "conv1_filters", "conv1_kernel", "conv1_stride", "conv2_filters",
                     "conv2_kernel", "pool", "fc_hidden"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"VoxNetConfig.{name}: expected a positive integer, got {v!r}")
        if len(self.in_shape) != 3 or min(self.in_shape) < 1:
            raise ConfigError(f"VoxNetConfig.in_shape: expected 3 positive integers, got {self.in_shape!r}")
        if len(self.dropout) != 3 or not all(0.0 <= p < 1.0 for p in self.dropout):
            raise ConfigError(f"VoxNetConfig.dropout: expected 3 probabilities in [0, 1), got {self.dropout!r}")
        if self.hidden_activation not in ("relu", "leaky_relu"):
            raise ConfigError(f"VoxNetConfig.hidden_activation: 'relu' or 'leaky_relu', got {self.hidden_activation!r}")
        if min(conv_output_shape(self)) < 1:
            raise ConfigError(f"VoxNetConfig: input {self.in_shape} is too small for the convolutions")

    @property
    def feature_dim(self) -> int:
        """Length of the flattened convolutional features (6912 at the defaults)."""
        d, h, w = conv_output_shape(self)
        return self.conv2_filters * d * h * w


def conv_output_shape(config: VoxNetConfig) -> tuple[int, int, int]:
    """Spatial shape after conv1 (valid, strided), conv2 (valid) and the max pool: ``(6, 6, 6)`` for 32^3."""
    out = []
    for n in config.in_shape:
        n1 = (n - config.conv1_kernel) // config.conv1_stride + 1
        n2 = n1 - config.conv2_kernel + 1
        out.append(n2 // config.pool if n2 > 0 else 0)
    return tuple(out)  # type: ignore[return-value]


def _hidden_activation(config: VoxNetConfig) -> nn.Module:
    return nn.ReLU() if config.hidden_activation == "relu" else nn.LeakyReLU(config.leaky_slope)


def _features(config: VoxNetConfig) -> nn.Sequential:
    """The convolutional features, their weights laid out channels-last (NDHWC).

    On the CPU oneDNN runs channels-last 3-D convolutions faster than NCDHW ones: a VoxNet training step
    (batch 32) takes about 0.7 times as long, one inference forward pass about 0.9 times (2-core AMD EPYC,
    2026-12-18). The weights are initialised first and then re-laid out, so their values do not depend on
    the layout; ``state_dict`` round trips keep the values whatever the layout of the tensors loaded.
    """
    return nn.Sequential(
        nn.Conv3d(1, config.conv1_filters, config.conv1_kernel, stride=config.conv1_stride),
        nn.LeakyReLU(config.leaky_slope),
        nn.Dropout(config.dropout[0]),
        nn.Conv3d(config.conv1_filters, config.conv2_filters, config.conv2_kernel),
        nn.LeakyReLU(config.leaky_slope),
        nn.MaxPool3d(config.pool),
        nn.Dropout(config.dropout[1]),
    ).to(memory_format=torch.channels_last_3d)


class VoxNet(nn.Module):
    """VoxNet classifier: ``forward(x (B, 1, *in_shape)) -> logits (B, n_classes)`` (no softmax)."""

    def __init__(self, config: VoxNetConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else VoxNetConfig()
        c = self.config
        self.features = _features(c)
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(c.feature_dim, c.fc_hidden),
            _hidden_activation(c),
            nn.Dropout(c.dropout[2]),
            nn.Linear(c.fc_hidden, c.n_classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(_run_features(self.features, x))

    def param_count(self, trainable_only: bool = False) -> int:
        return param_count(self, trainable_only)


def problem_frame(cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The frame of each problem, in the grid's normalized frame: ``(origin (B, 3), rotation (B, 3, 3))``.

    ``cond`` (B, 6) holds the normalized start and goal. The origin is their midpoint; the rotation's columns are
    the problem's axes: x from start to goal, z the base frame's z made orthogonal to x (its x where start to
    goal is within about 18 degrees of vertical), y = z x x. No scaling: a problem-frame unit is a grid unit.
    """
    s, g = cond[:, :3], cond[:, 3:6]
    origin = 0.5 * (s + g)
    x = g - s
    x = x / x.norm(dim=1, keepdim=True).clamp_min(1e-9)
    ez = torch.zeros_like(x)
    ez[:, 2] = 1.0
    ex = torch.zeros_like(x)
    ex[:, 0] = 1.0
    up = torch.where((x[:, 2].abs() > 0.95)[:, None], ex, ez)
    z = up - (up * x).sum(dim=1, keepdim=True) * x
    z = z / z.norm(dim=1, keepdim=True).clamp_min(1e-9)
    y = torch.cross(z, x, dim=1)
    return origin, torch.stack([x, y, z], dim=2)


def _lattice(n: int, ref: torch.Tensor) -> torch.Tensor:
    """The ``n`` voxel centres of one axis in ``[-1, 1]`` (``grid_sample``'s ``align_corners=False`` convention)."""
    return (2.0 * torch.arange(n, dtype=ref.dtype, device=ref.device) + 1.0) / n - 1.0


def problem_grid(grid: torch.Tensor, cond: torch.Tensor,
                 frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
    """``grid`` (B, C, X, Y, Z) resampled (trilinear) on the same lattice laid along each problem's frame.

    The normalized frame is the grid box's ``[-1, 1]^3`` (a cubic grid), which is also ``grid_sample``'s
    coordinate box (``align_corners=False``), so a problem-frame point ``c`` samples the grid at
    ``origin + R c``; outside the box the value is 0 (unknown). ``frame``: :func:`problem_frame` of ``cond`` when
    the caller has it already. The sample points are built axis by axis (three broadcast sums, not
    ``affine_grid``'s per-voxel matrix product: the same points to rounding, and 10 times cheaper).

    Float32 CPU tensors outside autograd go to the compiled kernel (``brrt.learning._warpcore``, built by
    ``make install``), which generates the same points in the same order and applies ``grid_sample``'s formula:
    the output is bit for bit the same, in about half the time (0.6-0.7 against 1.2-1.7 ms for one 32³ grid on one
    core, the points included; the kernel runs on the calling thread).
    Anything else (another device or dtype, a grid that needs gradients, the kernel not built) takes
    ``grid_sample``.
    """
    origin, rot = problem_frame(cond.to(grid.dtype)) if frame is None else frame
    origin, rot = origin.to(grid.dtype), rot.to(grid.dtype)
    n = grid.shape[2]
    u = _lattice(n, grid)
    # grid_sample reads our (X, Y, Z) arrays as (D, H, W) and its coordinates in the order (W, H, D) = (z, y, x):
    # flip the coordinate order of the origin and of the rotation's rows
    o, r = origin.flip(-1), rot.flip(-2)  # (B, 3), (B, 3 coords, 3 axes)
    if _native_ok(grid, o, r):
        return _problem_grid_native(grid, o, r, u)
    ax = [u[None, :, None] * r[:, None, :, k] for k in range(3)]  # (B, n, 3): steps along the problem's x, y, z
    plane = (o[:, None, :] + ax[0])[:, :, None, :] + ax[1][:, None, :, :]  # (B, n, n, 3): small sums first
    flow = plane[:, :, :, None, :] + ax[2][:, None, None, :, :]  # one full-size sum
    return nn.functional.grid_sample(grid, flow, mode="bilinear", padding_mode="zeros", align_corners=False)


def _native_ok(grid: torch.Tensor, o: torch.Tensor, r: torch.Tensor) -> bool:
    """Whether :func:`problem_grid` can take the compiled kernel for these tensors."""
    if _warpcore is None or grid.ndim != 5:
        return False
    if any(t.device.type != "cpu" or t.dtype != torch.float32 for t in (grid, o, r)):
        return False
    return not (torch.is_grad_enabled() and (grid.requires_grad or o.requires_grad or r.requires_grad))


def _problem_grid_native(grid: torch.Tensor, o: torch.Tensor, r: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """:func:`problem_grid`'s samples by ``_warpcore.problem_grid`` (float32 CPU tensors, see there)."""
    b, c, d, h, w = grid.shape
    n = len(u)
    out = torch.empty((b, c, n, n, n), dtype=torch.float32)
    g, oc, rc, uc = (t.detach().contiguous() for t in (grid, o, r, u))
    _warpcore.problem_grid(g.numpy(), oc.numpy(), rc.numpy(), uc.numpy(), out.numpy(), b, c, d, h, w, n)
    return out


def _run_features(features: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``features(x)`` on a channels-last input; without autograd, in eval mode, on a CPU, each Conv3d calls
    oneDNN directly.

    torch's Conv3d dispatch picks a slow kernel for a single 32³ grid (5 ms against 1.2 ms for VoxNet's second
    convolution on one core); ``torch.mkldnn_convolution`` computes the same convolution (to rounding).
    Training (autograd on) and other devices take the ordinary path. The input is laid out like the weights
    (channels-last, see :func:`_features`); the output's values and shape do not depend on the layout.
    """
    x = x.contiguous(memory_format=torch.channels_last_3d)
    if (torch.is_grad_enabled() or features.training or x.device.type != "cpu" or x.dtype != torch.float32
            or not torch.backends.mkldnn.is_available()):  # fmt: skip
        return features(x)
    for m in features:
        if isinstance(m, nn.Conv3d) and m.padding_mode == "zeros" and not isinstance(m.padding, str):
            w = m.weight.contiguous(memory_format=torch.channels_last_3d)  # a no-op unless reloaded otherwise
            x = torch.mkldnn_convolution(x.contiguous(memory_format=torch.channels_last_3d), w, m.bias, m.padding,
                                         m.stride, m.dilation, m.groups)  # fmt: skip
        else:
            x = m(x)
    return x


@dataclass(frozen=True)
class BottleneckNetConfig:
    """Hyper-parameters of :class:`BottleneckNet`.

    ``backbone`` describes the convolutional features (only its conv fields and ``in_shape`` matter; keep
    the pretrained VoxNet's config here so its ``features`` weights load). ``cond_dim`` numbers (normalised
    start and goal) are concatenated after the new hidden layer; ``n_outputs`` = 3 points x 3 coordinates.
    """

    backbone: VoxNetConfig = field(default_factory=VoxNetConfig)
    fc_hidden: int = 128
    cond_dim: int = 6
    n_outputs: int = 9
    dropout: float = 0.4
    hidden_activation: Activation = "relu"
    freeze_features: bool = True
    output_offset: OutputOffset = "none"
    feature_norm: bool = False
    frame: Frame = "world"

    def __post_init__(self) -> None:
        if self.output_offset not in ("none", "segment"):
            raise ConfigError(f"BottleneckNetConfig.output_offset: 'none' or 'segment', got {self.output_offset!r}")
        if self.frame not in ("world", "problem"):
            raise ConfigError(f"BottleneckNetConfig.frame: 'world' or 'problem', got {self.frame!r}")
        if not isinstance(self.backbone, VoxNetConfig):
            raise ConfigError(f"BottleneckNetConfig.backbone: expected a VoxNetConfig, got {self.backbone!r}")
        for key, needs in (("frame", self.frame == "problem"), ("output_offset", self.output_offset == "segment")):
            if needs and (self.cond_dim != 6 or self.n_outputs % 3):
                raise ConfigError(f"BottleneckNetConfig.{key} {getattr(self, key)!r} needs cond_dim 6 (start, goal) "
                                  "and xyz outputs")  # fmt: skip
        if self.frame == "problem" and len(set(self.backbone.in_shape)) != 1:
            raise ConfigError(f"BottleneckNetConfig.frame 'problem' needs a cubic grid, got {self.backbone.in_shape}")
        for name in ("fc_hidden", "n_outputs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"BottleneckNetConfig.{name}: expected a positive integer, got {v!r}")
        if isinstance(self.cond_dim, bool) or not isinstance(self.cond_dim, int) or self.cond_dim < 0:
            raise ConfigError(f"BottleneckNetConfig.cond_dim: expected an integer >= 0, got {self.cond_dim!r}")
        if not 0.0 <= float(self.dropout) < 1.0:
            raise ConfigError(f"BottleneckNetConfig.dropout: expected a probability in [0, 1), got {self.dropout!r}")
        if self.hidden_activation not in ("relu", "leaky_relu"):
            raise ConfigError(
                f"BottleneckNetConfig.hidden_activation: 'relu' or 'leaky_relu', got {self.hidden_activation!r}"
            )


class BottleneckNet(nn.Module):
    """``forward(grid (B, 1, 32, 32, 32), cond (B, cond_dim)) -> (B, n_outputs)`` linear outputs.

    features (VoxNet convs, frozen when ``config.freeze_features``) -> flatten -> Linear(fc_hidden) -> ReLU
    -> Dropout -> concat(cond) -> Linear(n_outputs).
    """

    def __init__(self, config: BottleneckNetConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else BottleneckNetConfig()
        c = self.config
        self.features = _features(c.backbone)
        self.hidden = nn.Sequential(
            nn.Flatten(),
            nn.Linear(c.backbone.feature_dim, c.fc_hidden),
            nn.ReLU() if c.hidden_activation == "relu" else nn.LeakyReLU(c.backbone.leaky_slope),
            nn.Dropout(c.dropout),
        )
        self.out = nn.Linear(c.fc_hidden + c.cond_dim, c.n_outputs)
        if c.feature_norm:  # fixed standardization of the flattened features (training-set statistics)
            self.register_buffer("feat_mean", torch.zeros(c.backbone.feature_dim))
            self.register_buffer("feat_std", torch.ones(c.backbone.feature_dim))
        if c.output_offset == "segment":
            k = c.n_outputs // 3
            self.register_buffer("seg_frac", torch.arange(1, k + 1, dtype=torch.float32) / (k + 1), persistent=False)
        self.set_features_frozen(c.freeze_features)

    @property
    def feature_shape(self) -> tuple[int, ...]:
        """One problem's features (what :meth:`features_of` gives per problem): ``(feature_dim,)``."""
        return (self.config.backbone.feature_dim,)

    @staticmethod
    def feature_stats(feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-feature mean and std of flat features ``(B, feature_dim)`` (for :meth:`set_feature_stats`)."""
        return feat.mean(dim=0), feat.std(dim=0)

    def set_feature_stats(self, mean: torch.Tensor, std: torch.Tensor, eps: float = 1e-3) -> None:
        """Set the fixed feature standardization (``feature_norm``): ``(f - mean) / max(std, eps)``."""
        if not self.config.feature_norm:
            raise ConfigError("BottleneckNet.set_feature_stats: the config has feature_norm False")
        self.feat_mean.copy_(mean.reshape(-1).to(self.feat_mean))
        self.feat_std.copy_(torch.clamp(std.reshape(-1).to(self.feat_std), min=eps))

    def offset(self, cond: torch.Tensor) -> torch.Tensor | None:
        """The fixed output offset for ``output_offset`` "segment": k evenly spaced start-goal points (B, 3k)."""
        if self.config.output_offset != "segment":
            return None
        s, g = cond[:, None, :3], cond[:, None, 3:6]
        f = self.seg_frac.to(cond.dtype)[None, :, None]
        return (s + f * (g - s)).reshape(len(cond), -1)

    def frame_of(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """:func:`problem_frame` of ``cond`` with ``frame`` "problem", else None (``warp`` and ``head`` take it)."""
        return problem_frame(cond) if self.config.frame == "problem" else None

    def head(self, feat: torch.Tensor, cond: torch.Tensor,
             frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """The dense layers on flattened convolutional features ``feat`` (B, feature_dim).

        With ``frame`` "problem" the last layer's outputs are point offsets along the problem's axes (from the
        start-goal midpoint, or from the segment points with ``output_offset`` "segment"), rotated back into the
        grid's normalized frame here, so the network's outputs are always in that frame. ``frame``:
        :meth:`frame_of` ``(cond)`` when the caller has it already.
        """
        if self.config.feature_norm:
            feat = (feat - self.feat_mean) / self.feat_std
        h = self.hidden(feat)
        if self.config.cond_dim:
            h = torch.cat([h, cond.to(h.dtype)], dim=1)
        out = self.out(h)
        c = cond.to(out.dtype)
        off = self.offset(c)
        if self.config.frame == "problem":
            origin, rot = self.frame_of(c) if frame is None else (frame[0].to(c.dtype), frame[1].to(c.dtype))
            q = out.reshape(len(out), -1, 3)
            base = off.reshape(q.shape) if off is not None else origin[:, None, :].expand_as(q)
            return (base + q @ rot.transpose(1, 2)).reshape(len(out), -1)  # row k: rot @ q[k]
        return out if off is None else out + off

    def warp(self, grid: torch.Tensor, cond: torch.Tensor,
             frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """The grid the convolutions see: ``grid`` itself (``frame`` "world") or resampled in the problem frame."""
        if self.config.frame != "problem":
            return grid
        return problem_grid(grid, cond, frame)

    def features_of(self, grid: torch.Tensor, cond: torch.Tensor,
                    frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """Flattened convolutional features (B, feature_dim) of a batch of problems."""
        return _run_features(self.features, self.warp(grid, cond, frame)).flatten(1)

    def set_features_frozen(self, frozen: bool) -> None:
        """Switch ``requires_grad`` of the convolutional features (the optimizer must be built after this)."""
        for p in self.features.parameters():
            p.requires_grad_(not frozen)

    @classmethod
    def from_voxnet(cls, voxnet: VoxNet, config: BottleneckNetConfig | None = None) -> "BottleneckNet":
        """A BottleneckNet whose features are a copy of ``voxnet``'s (its config becomes the backbone)."""
        base = config if config is not None else BottleneckNetConfig()
        cfg = BottleneckNetConfig(
            backbone=voxnet.config,
            fc_hidden=base.fc_hidden,
            cond_dim=base.cond_dim,
            n_outputs=base.n_outputs,
            dropout=base.dropout,
            hidden_activation=base.hidden_activation,
            freeze_features=base.freeze_features,
            output_offset=base.output_offset,
            feature_norm=base.feature_norm,
            frame=base.frame,
        )
        net = cls(cfg)
        net.features.load_state_dict(voxnet.features.state_dict())
        return net

    def forward(self, grid: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        frame = self.frame_of(cond.to(grid.dtype))
        return self.head(self.features_of(grid, cond, frame), cond, frame)

    def param_count(self, trainable_only: bool = False) -> int:
        return param_count(self, trainable_only)
