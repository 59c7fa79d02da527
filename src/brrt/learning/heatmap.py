"""The heatmap head: the bottleneck regressor with a head that localizes, instead of dense layers.

:class:`HeatmapNet` keeps :class:`~brrt.learning.voxnet.BottleneckNet`'s inputs, outputs and frozen, pretrained
VoxNet convolutions, and always looks at the grid in the problem frame (the grid resampled along each problem's
start-goal frame, :func:`~brrt.learning.voxnet.problem_grid`). It replaces the pool and the dense layers by a small
fully convolutional net on the second convolution's output *before* its pool (for a 32³ grid 12³ cells of 32
channels, 12 cm each in the default grid; standardized with training-set statistics, ``feature_norm``), with the
problem's geometry as five more channels: the cells' problem-frame coordinates, their distance to the start-goal
segment and their position along it. Three 3³ convolutions (dilations 1, 2 and 4, so each cell sees most of the
lattice), then one heatmap per bottleneck; a softmax over the cells (with a learned temperature) and the
heatmap-weighted mean of the cell centres (soft-argmax) give each point in the problem frame, rotated back into
the grid's normalized frame. So the network answers *where* in the grid, which dense layers on pooled features
answer poorly (``benchmarks/finetune_heatmap.py`` and ``finetune_combined.py`` measure both heads).

With ``geodesic`` the lattice gains four more channels that say where the grid's short free paths from the start
to the goal run (:mod:`brrt.learning.geodesic`'s fields: computed from the sensed grid, the start and the goal in
the grid's own frame, resampled along the problem frame like the grid, averaged over each cell; no parameters, so
they are part of the frozen features the fine-tune caches). ``benchmarks/finetune_geodesic.py`` measured them.

It is the ``finetune`` stage's ``head: heatmap`` (``conf/finetune/heatmap.yaml``; with the fields
``conf/finetune/geodesic.yaml``); the default, and the paper's architecture, is ``head: dense``
(:class:`~brrt.learning.voxnet.BottleneckNet`). Both load with
:func:`~brrt.learning.checkpoint.load_checkpoint` and serve :class:`~brrt.learning.predict.Predictor`,
``brrt predict`` and ``brrt plan --model``.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Union

import numpy as np
import torch
from torch import nn

from brrt.errors import ConfigError
from brrt.learning.geodesic import FIELDS, GeodesicFields, pool_to_lattice
from brrt.learning.voxnet import (
    BottleneckNet,
    VoxNet,
    VoxNetConfig,
    _features,
    _run_features,
    param_count,
    problem_frame,
    problem_grid,
)

__all__ = ["HeatmapNetConfig", "HeatmapNet", "HeatmapHead", "BottleneckModel", "BOTTLENECK_MODELS", "cell_centres",
           "lattice_size"]

N_GEOMETRY = 5
"""Geometry channels beside the features: x, y, z of the cell, distance to the start-goal segment, position along it."""

FIELD_MEMO = 8192
"""Problems whose lattice fields a :class:`HeatmapNet` keeps (about 27 kB each for 12³ cells): fits that run the
convolutions every batch (the ablations that train them) compute each problem's fields once."""


def lattice_size(config: VoxNetConfig) -> tuple[int, int, int]:
    """Spatial shape of the second convolution's output (before the pool): ``(12, 12, 12)`` for 32³."""
    return tuple(((n - config.conv1_kernel) // config.conv1_stride + 1) - config.conv2_kernel + 1
                 for n in config.in_shape)  # type: ignore[return-value]  # fmt: skip


def cell_centres(n: int, grid_n: int, conv1_kernel: int = 5, conv1_stride: int = 2,
                 conv2_kernel: int = 3) -> torch.Tensor:
    """Normalized coordinates (the grid box is [-1, 1]) of the ``n`` cells of conv2's output along one axis.

    Without padding, cell j of conv2 covers conv1 cells j .. j + k2 - 1, centred on conv1 cell j + (k2 - 1) / 2,
    which is centred on input voxel stride * that + (k1 - 1) / 2; voxel i's centre is (2 i + 1) / grid_n - 1.
    """
    j = torch.arange(n, dtype=torch.float32)
    voxel = conv1_stride * (j + (conv2_kernel - 1) / 2) + (conv1_kernel - 1) / 2
    return (2 * voxel + 1) / grid_n - 1


class HeatmapHead(nn.Module):
    """Standardized lattice features ``(B, C, n, n, n)`` + half the start-goal distance ``(B,)`` -> ``k`` points
    ``(B, k, 3)`` in the problem frame (normalized units): the geometry channels, three 3³ convolutions
    (dilations 1, 2, 4), one heatmap per point, softmax with a learned temperature, soft-argmax over ``coords``
    (``(3, n, n, n)``, the cells' problem-frame centres)."""

    def __init__(self, c_in: int, coords: torch.Tensor, k: int = 3, width: int = 32) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv3d(c_in + N_GEOMETRY, width, 3, padding=1), nn.ReLU(),
            nn.Conv3d(width, width, 3, padding=2, dilation=2), nn.ReLU(),
            nn.Conv3d(width, width, 3, padding=4, dilation=4), nn.ReLU(),
            nn.Conv3d(width, k, 1),
        )  # fmt: skip
        self.log_temperature = nn.Parameter(torch.zeros(()))
        self.register_buffer("coords", coords, persistent=False)  # follows from the config: not in checkpoints

    def geometry(self, half: torch.Tensor) -> torch.Tensor:
        """(B, 5, n, n, n): x, y, z of each cell, its distance to the segment from (-half, 0, 0) to (half, 0, 0),
        and x / half (clipped to +-3); ``half`` (B,) is half the start-goal distance (normalized units)."""
        x, y, z = (self.coords[i][None] for i in range(3))
        h = half[:, None, None, None].clamp_min(1e-6)
        on = torch.maximum(torch.minimum(x, h), -h)
        dist = torch.sqrt((x - on) ** 2 + y**2 + z**2)
        along = (x / h).clamp(-3, 3)
        return torch.cat([self.coords[None].expand(len(half), -1, -1, -1, -1), dist[:, None], along[:, None]], 1)

    def forward(self, feat: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
        x = torch.cat([feat, self.geometry(half.to(feat.dtype)).to(feat.dtype)], 1)
        # training takes torch's convolutions; inference oneDNN's directly (the same values to rounding, faster)
        y = self.net(x) if (self.training or torch.is_grad_enabled()) else _run_features(self.net, x)
        logits = y.flatten(2) * torch.exp(self.log_temperature)
        return torch.einsum("bkm,cm->bkc", torch.softmax(logits, -1), self.coords.flatten(1).to(feat.dtype))


@dataclass(frozen=True)
class HeatmapNetConfig:
    """Hyper-parameters of :class:`HeatmapNet`.

    ``backbone``: the pretrained VoxNet's config (its conv fields and ``in_shape``; a cubic grid). ``width``:
    channels of the head's three convolutions. ``n_outputs`` = 3 per point. ``frame`` is always "problem" (the
    heatmaps are laid over the problem-frame lattice); it is recorded so that code reading a bottleneck model's
    ``config.frame`` sees what this one does.

    ``geodesic``: also the four geodesic fields (:data:`brrt.learning.geodesic.FIELDS`) as lattice channels.
    ``geodesic_tool_radius`` (free voxels lie farther than it from every occupied one) and ``geodesic_tau`` (the
    fields' length scale) are in the normalized frame's units, where the grid box is [-1, 1]³: metres divided by
    the label frame's ``half_extent`` (the fine-tune converts them).
    """

    backbone: VoxNetConfig = field(default_factory=VoxNetConfig)
    cond_dim: int = 6
    n_outputs: int = 9
    width: int = 32
    freeze_features: bool = True
    feature_norm: bool = True
    frame: str = "problem"
    geodesic: bool = False
    geodesic_tool_radius: float = 0.0
    geodesic_tau: float = 0.0

    def __post_init__(self) -> None:
        if self.geodesic:
            r, tau = self.geodesic_tool_radius, self.geodesic_tau
            if not (isinstance(r, (int, float)) and math.isfinite(r) and r >= 0):
                raise ConfigError(f"HeatmapNetConfig.geodesic_tool_radius: a finite number >= 0, got {r!r}")
            if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
                raise ConfigError(f"HeatmapNetConfig.geodesic_tau: a positive number (normalized units), got {tau!r}")
        if not isinstance(self.backbone, VoxNetConfig):
            raise ConfigError(f"HeatmapNetConfig.backbone: expected a VoxNetConfig, got {self.backbone!r}")
        if self.frame != "problem":
            raise ConfigError("HeatmapNetConfig.frame: the heatmap head works in the problem frame only, "
                              f"got {self.frame!r}")
        if self.cond_dim != 6:
            raise ConfigError("HeatmapNetConfig.cond_dim: the heatmap head needs the start and goal (6), "
                              f"got {self.cond_dim!r}")
        for name in ("n_outputs", "width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"HeatmapNetConfig.{name}: expected a positive integer, got {v!r}")
        if self.n_outputs % 3:
            raise ConfigError(f"HeatmapNetConfig.n_outputs: xyz points (a multiple of 3), got {self.n_outputs}")
        if len(set(self.backbone.in_shape)) != 1:
            raise ConfigError(f"HeatmapNetConfig: the problem frame needs a cubic grid, got {self.backbone.in_shape}")
        if min(lattice_size(self.backbone)) < 1:
            raise ConfigError(f"HeatmapNetConfig: the grid {self.backbone.in_shape} is too small for the convolutions")
        b = self.backbone
        if self.geodesic and (b.conv1_kernel, b.conv1_stride, b.conv2_kernel) != (5, 2, 3):
            raise ConfigError("HeatmapNetConfig.geodesic: the fields are pooled onto VoxNet's lattice "
                              "(conv1 5³ stride 2, conv2 3³), not conv1 "
                              f"{b.conv1_kernel}³ stride {b.conv1_stride}, conv2 {b.conv2_kernel}³")

    @property
    def lattice_channels(self) -> int:
        """Channels of the lattice the head sees: conv2's filters, and the fields with ``geodesic``."""
        return self.backbone.conv2_filters + (len(FIELDS) if self.geodesic else 0)


class HeatmapNet(nn.Module):
    """``forward(grid (B, 1, N, N, N), cond (B, 6)) -> (B, n_outputs)``: k points in the grid's normalized frame.

    features (VoxNet's convolutions up to conv2's activation, frozen when ``config.freeze_features``; the pool
    and the dropout after it are kept but unused, so the pretrained weights load as they are) on the grid in the
    problem frame [-> concat(the geodesic fields on the same lattice), with ``config.geodesic``] -> per-channel
    standardization -> concat(geometry) -> Conv3d(3³) -> ReLU -> Conv3d(3³, dilation
    2) -> ReLU -> Conv3d(3³, dilation 4) -> ReLU -> Conv3d(1³, k) -> softmax over the cells -> soft-argmax ->
    rotated back. ``features_of`` and ``head`` split the forward pass like BottleneckNet's (the fine-tune caches
    the frozen part).
    """

    def __init__(self, config: HeatmapNetConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else HeatmapNetConfig()
        c = self.config
        b = c.backbone
        self.features = _features(b)
        self.n_feature_layers = next(i for i, m in enumerate(self.features) if isinstance(m, nn.MaxPool3d))
        n = lattice_size(b)[0]
        u = cell_centres(n, b.in_shape[0], b.conv1_kernel, b.conv1_stride, b.conv2_kernel)
        coords = torch.stack(torch.meshgrid(u, u, u, indexing="ij"))
        self.heatmaps = HeatmapHead(c.lattice_channels, coords, c.n_outputs // 3, c.width)
        if c.feature_norm:  # fixed per-channel standardization of the lattice (training-set statistics)
            self.register_buffer("feat_mean", torch.zeros(c.lattice_channels))
            self.register_buffer("feat_std", torch.ones(c.lattice_channels))
        self.set_features_frozen(c.freeze_features)
        # the fields' computer (geodesic only), on the grid in the normalized frame: origin -1, voxels 2 / n wide
        self.geodesic_fields: GeodesicFields | None = None
        if c.geodesic:
            self.geodesic_fields = GeodesicFields(np.full(3, -1.0), 2.0 / b.in_shape[0], float(c.geodesic_tool_radius),
                                                  float(c.geodesic_tau))  # fmt: skip
        self._field_memo: OrderedDict[bytes, torch.Tensor] = OrderedDict()

    # -------------------------------------------------------------------------------------------- features
    @property
    def feature_shape(self) -> tuple[int, ...]:
        """One problem's lattice features (what :meth:`features_of` gives per problem): ``(C, n, n, n)``."""
        return (self.config.lattice_channels, *lattice_size(self.config.backbone))

    @staticmethod
    def feature_stats(feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-channel mean and std of a batch of lattices ``(B, C, n, n, n)`` (for :meth:`set_feature_stats`)."""
        return feat.mean(dim=(0, 2, 3, 4)), feat.std(dim=(0, 2, 3, 4))

    def set_feature_stats(self, mean: torch.Tensor, std: torch.Tensor, eps: float = 1e-3) -> None:
        """Set the fixed standardization (``feature_norm``): ``(f - mean) / max(std, eps)`` per channel."""
        if not self.config.feature_norm:
            raise ConfigError("HeatmapNet.set_feature_stats: the config has feature_norm False")
        self.feat_mean.copy_(mean.reshape(-1).to(self.feat_mean))
        self.feat_std.copy_(torch.clamp(std.reshape(-1).to(self.feat_std), min=eps))

    def frame_of(self, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:func:`~brrt.learning.voxnet.problem_frame` of ``cond`` (``warp`` and ``head`` take it)."""
        return problem_frame(cond)

    def warp(self, grid: torch.Tensor, cond: torch.Tensor,
             frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """The grid the convolutions see: resampled along the problem's frame."""
        return problem_grid(grid, cond, frame)

    def features_of(self, grid: torch.Tensor, cond: torch.Tensor,
                    frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """conv2's activations before the pool, ``(B, C, n, n, n)``, of a batch of problems."""
        layers = self.features[: self.n_feature_layers]
        layers.training = self.features.training  # a slice is a new Sequential: give it the features' mode
        lat = _run_features(layers, self.warp(grid, cond, frame)).contiguous()
        if self.config.geodesic:
            lat = torch.cat([lat, self.fields_of(grid, cond, frame).to(lat)], 1)
        return lat

    @torch.no_grad()
    def fields_of(self, grid: torch.Tensor, cond: torch.Tensor,
                  frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """The geodesic fields of a batch of problems on the lattice, ``(B, 4, n, n, n)`` float32 on ``grid``'s
        device: computed on each world grid (:class:`~brrt.learning.geodesic.GeodesicFields`, in the normalized
        frame), resampled along the problem frame (:func:`~brrt.learning.voxnet.problem_grid`) and averaged over
        each cell (:func:`~brrt.learning.geodesic.pool_to_lattice`). A problem asked again (same grid, start and
        goal) is served from a memo of the last :data:`FIELD_MEMO` problems."""
        gf = self.geodesic_fields
        if gf is None:
            raise ConfigError("HeatmapNet.fields_of: the config has geodesic False")
        m = lattice_size(self.config.backbone)[0]
        g = grid.detach().to("cpu", torch.float32).numpy()[:, 0]
        if g.shape[1:] != self.config.backbone.in_shape:
            raise ValueError(f"HeatmapNet.fields_of: grids of {self.config.backbone.in_shape}, not {g.shape[1:]}")
        c = cond.detach().to("cpu", torch.float32)
        origin, rot = problem_frame(c) if frame is None else (frame[0].detach().to("cpu", torch.float32),
                                                              frame[1].detach().to("cpu", torch.float32))  # fmt: skip
        keys = [hashlib.blake2b(g[i].tobytes() + c[i].numpy().tobytes(), digest_size=16).digest()
                for i in range(len(g))]
        todo = [i for i, k in enumerate(keys) if k not in self._field_memo]
        if todo:
            cn = c.numpy().astype(np.float64)
            w = torch.from_numpy(np.stack([gf.fields(g[i], cn[i, :3], cn[i, 3:]) for i in todo]))
            idx = torch.as_tensor(todo)
            lat = pool_to_lattice(problem_grid(w, c[idx], (origin[idx], rot[idx])), m)
            for j, i in enumerate(todo):
                self._field_memo[keys[i]] = lat[j].clone()
            while len(self._field_memo) > FIELD_MEMO:
                self._field_memo.popitem(last=False)
        return torch.stack([self._field_memo[k] for k in keys]).to(grid.device)

    def set_features_frozen(self, frozen: bool) -> None:
        """Switch ``requires_grad`` of the convolutional features (the optimizer must be built after this)."""
        for p in self.features.parameters():
            p.requires_grad_(not frozen)

    # -------------------------------------------------------------------------------------------- head
    @property
    def coords(self) -> torch.Tensor:
        """The cells' centres in the problem frame, ``(3, n, n, n)`` (normalized units)."""
        return self.heatmaps.coords

    def points(self, feat: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """The k points ``(B, k, 3)`` in each problem's frame (normalized units) from lattice features ``feat``."""
        if self.config.feature_norm:
            feat = (feat - self.feat_mean[None, :, None, None, None]) / self.feat_std[None, :, None, None, None]
        return self.heatmaps(feat, 0.5 * (cond[:, 3:6] - cond[:, :3]).norm(dim=1))

    def head(self, feat: torch.Tensor, cond: torch.Tensor,
             frame: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:  # fmt: skip
        """Lattice features ``feat`` -> the points in the grid's normalized frame, ``(B, n_outputs)``."""
        q = self.points(feat, cond)
        c = cond.to(q.dtype)
        origin, rot = self.frame_of(c) if frame is None else (frame[0].to(c.dtype), frame[1].to(c.dtype))
        return (origin[:, None, :] + q @ rot.transpose(1, 2)).reshape(len(q), -1)  # row k: origin + rot @ q[k]

    def forward(self, grid: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        frame = self.frame_of(cond.to(grid.dtype))
        return self.head(self.features_of(grid, cond, frame), cond, frame)

    @classmethod
    def from_voxnet(cls, voxnet: VoxNet, config: HeatmapNetConfig | None = None) -> "HeatmapNet":
        """A HeatmapNet whose features are a copy of ``voxnet``'s (its config becomes the backbone)."""
        base = config if config is not None else HeatmapNetConfig()
        net = cls(replace(base, backbone=voxnet.config))
        net.features.load_state_dict(voxnet.features.state_dict())
        return net

    def param_count(self, trainable_only: bool = False) -> int:
        return param_count(self, trainable_only)


BottleneckModel = Union[BottleneckNet, HeatmapNet]
"""A fine-tuned bottleneck regressor: the dense head (the paper's) or the heatmap head."""

BOTTLENECK_MODELS: tuple[type[nn.Module], ...] = (BottleneckNet, HeatmapNet)
