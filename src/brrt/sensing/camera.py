"""Simulated eye-to-hand RGB-D camera (a Kinect v2 look-alike) by ray casting triangle meshes.

The camera follows the usual optical convention: its frame has **z forward, x right, y down**. Depth is the
z coordinate in that frame (what a Kinect reports), not the range along the ray.

Default set-up (the paper's eye-to-hand arrangement): the camera stands ``2.0 m`` in front of the robot base
(+x of the base frame) and ``1.2 m`` above it, heads horizontally towards ``look_at`` and is pitched down by
``tilt_deg`` (45 deg). Set ``tilt_deg=None`` to aim the optical axis exactly at ``look_at`` instead.

Depth noise: zero-mean Gaussian along each pixel's ray with standard deviation growing quadratically with
depth, ``sigma(z) = a + b * (z - z0)^2`` with ``a = 1.2 mm, b = 1.9 mm/m^2, z0 = 0.4 m``: the axial noise model
of Nguyen, Izadi & Lovell (3DIMPVT 2012), measured for the Kinect v1 at small incidence angles. The Kinect v2
(time of flight) is somewhat better, so this errs on the noisy side: 1.2 mm at 0.5 m, 4.4 mm at 1.7 m, 15 mm
at 3 m. Measured depths outside ``[min_range, max_range]`` give no return (depth 0), as on the device.

Colours: every robot link is orange ``(1.0, 0.5, 0.0)`` (the paper paints the arm so that colour-based
region growing can find it); obstacles cycle through a palette free of orange-like hues (greys, blues,
greens, purple). Each colour is shaded by ``ambient + (1 - ambient) * |n . d|`` (a light at the camera) and
gets a little per-channel Gaussian noise, so hue survives while brightness varies.

This module needs open3d (``open3d.t.geometry.RaycastingScene``, Embree underneath); ray casting is
deterministic, and the only randomness is the explicit ``numpy.random.Generator`` passed to ``capture``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from brrt.errors import BrrtInputError

# Open intervals (degrees) of a valid field of view and tilt; brrt.settings.SensorSettings checks its keys against
# the same limits
FOV_RANGE_DEG = (0.0, 180.0)
TILT_RANGE_DEG = (-90.0, 90.0)

ROBOT_RGB: tuple[float, float, float] = (1.0, 0.5, 0.0)
"""The robot links' paint: orange."""

OBSTACLE_PALETTE: tuple[tuple[float, float, float], ...] = (
    (0.55, 0.55, 0.55),  # grey
    (0.20, 0.35, 0.80),  # blue
    (0.25, 0.65, 0.30),  # green
    (0.80, 0.80, 0.78),  # off-white
    (0.20, 0.60, 0.65),  # teal
    (0.50, 0.30, 0.65),  # purple
    (0.35, 0.35, 0.40),  # dark slate
)
"""Obstacle colours, cycled in the order the meshes are given; none is close to the robot's orange."""

MeshList = Sequence[tuple[str, np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class CameraConfig:
    """Intrinsics, range, noise and eye-to-hand placement of the simulated camera (metres, degrees)."""

    width: int = 512
    height: int = 424
    hfov_deg: float = 70.6
    vfov_deg: float = 60.0
    min_range: float = 0.5
    max_range: float = 4.5
    # sigma(z) = noise_a + noise_b * (z - noise_z0)^2  (Nguyen et al. 2012); noise_a = noise_b = 0 disables noise.
    noise_a: float = 0.0012
    noise_b: float = 0.0019
    noise_z0: float = 0.4
    # Eye-to-hand placement in the robot base frame.
    position: tuple[float, float, float] = (2.0, 0.0, 1.2)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_deg: float | None = 45.0
    # Appearance.
    ambient: float = 0.35
    color_noise: float = 0.02

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise BrrtInputError(f"camera {name}: expected a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("hfov_deg", "vfov_deg"):
            v = float(getattr(self, name))
            if not (FOV_RANGE_DEG[0] < v < FOV_RANGE_DEG[1]):
                raise BrrtInputError(f"camera {name}: must be in (0, 180), got {v!r}")
            object.__setattr__(self, name, v)
        lo, hi = float(self.min_range), float(self.max_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise BrrtInputError(f"camera min_range/max_range: need 0 < min < max, got {lo!r}, {hi!r}")
        object.__setattr__(self, "min_range", lo)
        object.__setattr__(self, "max_range", hi)
        for name in ("noise_a", "noise_b", "color_noise"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise BrrtInputError(f"camera {name}: must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if not (0.0 <= float(self.ambient) <= 1.0):
            raise BrrtInputError(f"camera ambient: must be in [0, 1], got {self.ambient!r}")
        for name in ("position", "look_at"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise BrrtInputError(f"camera {name}: expected 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.tilt_deg is not None:
            t = float(self.tilt_deg)
            if not (TILT_RANGE_DEG[0] < t < TILT_RANGE_DEG[1]):
                raise BrrtInputError(f"camera tilt_deg: must be in (-90, 90), got {self.tilt_deg!r}")
            object.__setattr__(self, "tilt_deg", t)
        if np.allclose(self.position, self.look_at):
            raise BrrtInputError("camera position and look_at coincide")

    @property
    def fx(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(0.5 * self.hfov_deg))

    @property
    def fy(self) -> float:
        return 0.5 * self.height / math.tan(math.radians(0.5 * self.vfov_deg))

    @property
    def cx(self) -> float:
        return 0.5 * self.width

    @property
    def cy(self) -> float:
        return 0.5 * self.height

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 pinhole matrix K (pixel centres at integer + 0.5)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def depth_sigma(self, z: np.ndarray | float) -> np.ndarray:
        """Axial noise standard deviation (m) at depth ``z`` (m)."""
        z = np.asarray(z, dtype=np.float64)
        return self.noise_a + self.noise_b * (z - self.noise_z0) ** 2


def camera_pose(config: CameraConfig) -> np.ndarray:
    """``base_T_cam`` (4x4): the optical frame (z forward, x right, y down) in the robot base frame."""
    pos = np.asarray(config.position, dtype=np.float64)
    to_target = np.asarray(config.look_at, dtype=np.float64) - pos
    horiz = np.array([to_target[0], to_target[1], 0.0])
    hn = float(np.linalg.norm(horiz))
    if config.tilt_deg is None:
        forward = to_target / np.linalg.norm(to_target)
        if hn < 1e-9:
            raise BrrtInputError("camera look_at is straight above/below the camera: heading undefined")
    else:
        if hn < 1e-9:
            raise BrrtInputError("camera look_at is straight above/below the camera: heading undefined")
        pitch = math.radians(config.tilt_deg)
        forward = math.cos(pitch) * horiz / hn + np.array([0.0, 0.0, -math.sin(pitch)])
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = right, down, forward, pos
    return t


def pixel_directions(config: CameraConfig) -> np.ndarray:
    """(H, W, 3) ray directions in the camera frame, scaled so that their z component is 1.

    With this scaling the ray parameter at a hit equals the depth (camera-frame z) of the hit.
    """
    u = (np.arange(config.width, dtype=np.float64) + 0.5 - config.cx) / config.fx
    v = (np.arange(config.height, dtype=np.float64) + 0.5 - config.cy) / config.fy
    uu, vv = np.meshgrid(u, v)  # (H, W), row = v, column = u
    return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


@dataclass(frozen=True, eq=False)
class SensedCloud:
    """One simulated RGB-D frame.

    ``points_cam`` (N, 3) float64 in the CAMERA frame (z forward, x right, y down); ``colors`` (N, 3) in
    [0, 1]; ``labels`` (N,) int8 ground truth (1 robot, 0 scene); ``pixels`` (N,) int64 flat pixel index
    ``row * width + col`` of each point; ``segments`` (N,) int32 index into ``names`` of the mesh each point
    came from; ``depth`` (H, W) float32 measured depth, 0 where there is no return; ``camera_pose`` 4x4
    ``base_T_cam``.
    """

    points_cam: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    depth: np.ndarray
    camera_pose: np.ndarray
    pixels: np.ndarray
    segments: np.ndarray
    names: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(len(self.points_cam))

    @property
    def points_base(self) -> np.ndarray:
        """The points in the robot base frame."""
        r, t = self.camera_pose[:3, :3], self.camera_pose[:3, 3]
        return self.points_cam @ r.T + t

    @property
    def sensor_origin(self) -> np.ndarray:
        """The camera centre in the robot base frame."""
        return np.array(self.camera_pose[:3, 3], dtype=np.float64)


def _check_meshes(meshes: MeshList, what: str) -> list[tuple[str, np.ndarray, np.ndarray]]:
    out = []
    for i, item in enumerate(meshes):
        try:
            name, v, f = item
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"{what}[{i}]: expected a (name, vertices, faces) triple") from exc
        v = np.asarray(v, dtype=np.float64)
        f = np.asarray(f)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise BrrtInputError(f"{what} {name!r}: expected vertices (N, 3) and faces (M, 3), "
                                 f"got {v.shape}, {f.shape}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise BrrtInputError(f"{what} {name!r}: face index out of range")
        if not np.all(np.isfinite(v)):
            raise BrrtInputError(f"{what} {name!r}: non-finite vertex")
        out.append((str(name), v, f.astype(np.uint32)))
    return out


class RGBDCamera:
    """Ray-casting RGB-D camera: one ray per pixel against obstacle and robot-link triangle meshes."""

    def __init__(self, config: CameraConfig | None = None) -> None:
        self.config = config if config is not None else CameraConfig()
        self.base_T_cam = camera_pose(self.config)
        self._dirs_cam = pixel_directions(self.config).reshape(-1, 3)  # (H*W, 3), z = 1
        self._dirs_base = self._dirs_cam @ self.base_T_cam[:3, :3].T
        origin = np.broadcast_to(self.base_T_cam[:3, 3], self._dirs_base.shape)
        self._rays = np.ascontiguousarray(np.concatenate([origin, self._dirs_base], axis=1), dtype=np.float32)

    def _cast(self, meshes: list[tuple[str, np.ndarray, np.ndarray]]):
        import open3d as o3d

        h, w = self.config.height, self.config.width
        n = h * w
        if not meshes:
            return np.full(n, np.inf), np.full(n, -1, np.int64), np.zeros((n, 3))
        scene = o3d.t.geometry.RaycastingScene()
        id_to_index: dict[int, int] = {}
        for idx, (_, v, f) in enumerate(meshes):
            if len(f) == 0:
                continue
            gid = scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(v, dtype=np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(f, dtype=np.uint32)),
            )
            id_to_index[int(gid)] = idx
        ans = scene.cast_rays(o3d.core.Tensor(self._rays))
        t_hit = ans["t_hit"].numpy().astype(np.float64)
        gids = ans["geometry_ids"].numpy().astype(np.int64)
        normals = ans["primitive_normals"].numpy().astype(np.float64)
        lut = np.full(max(id_to_index, default=0) + 1, -1, dtype=np.int64)
        for gid, idx in id_to_index.items():
            lut[gid] = idx
        hit = np.isfinite(t_hit) & (gids >= 0) & (gids < len(lut))
        seg = np.full(n, -1, dtype=np.int64)
        seg[hit] = lut[gids[hit]]
        t_hit[seg < 0] = np.inf
        return t_hit, seg, normals

    def render_depth(self, scene_meshes: MeshList, robot_meshes: MeshList = ()) -> np.ndarray:
        """Noise-free depth image (H, W) float32, 0 where nothing is hit within range."""
        meshes = _check_meshes(scene_meshes, "scene mesh") + _check_meshes(robot_meshes, "robot mesh")
        t_hit, _, _ = self._cast(meshes)
        z = np.where((t_hit >= self.config.min_range) & (t_hit <= self.config.max_range), t_hit, 0.0)
        return z.reshape(self.config.height, self.config.width).astype(np.float32)

    def capture(
        self,
        scene_meshes: MeshList,
        robot_meshes: MeshList,
        rng: np.random.Generator,
        *,
        obstacle_colors: Mapping[str, Sequence[float]] | None = None,
    ) -> SensedCloud:
        """Capture one noisy frame of obstacles (label 0) and robot links (label 1).

        ``scene_meshes`` and ``robot_meshes`` are ``(name, vertices (N, 3) in the base frame, faces (M, 3))``
        triples (as from :func:`brrt.geometry.meshing.scene_meshes` and ``RobotModel.link_meshes(q)``).
        ``obstacle_colors`` optionally overrides the palette per obstacle name. Deterministic for a given
        ``rng`` state.
        """
        if not isinstance(rng, np.random.Generator):
            raise BrrtInputError(f"capture: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        cfg = self.config
        obstacles = _check_meshes(scene_meshes, "scene mesh")
        robot = _check_meshes(robot_meshes, "robot mesh")
        meshes = obstacles + robot
        n_obs = len(obstacles)

        base_rgb = np.empty((len(meshes), 3), dtype=np.float64)
        overrides = dict(obstacle_colors or {})
        for i, (name, _, _) in enumerate(obstacles):
            rgb = overrides.get(name, OBSTACLE_PALETTE[i % len(OBSTACLE_PALETTE)])
            base_rgb[i] = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
        base_rgb[n_obs:] = ROBOT_RGB

        t_hit, seg, normals = self._cast(meshes)
        idx = np.flatnonzero(np.isfinite(t_hit))
        z_true = t_hit[idx]
        # Range-dependent axial noise: scaling a z=1 direction by the noisy depth moves the point along its ray.
        z = z_true + cfg.depth_sigma(z_true) * rng.standard_normal(len(idx))
        keep = (z >= cfg.min_range) & (z <= cfg.max_range)
        idx, z = idx[keep], z[keep]
        s = seg[idx]

        points_cam = self._dirs_cam[idx] * z[:, None]
        d = self._dirs_base[idx]
        cos = np.abs(np.einsum("ij,ij->i", normals[idx], d)) / np.linalg.norm(d, axis=1)
        shade = cfg.ambient + (1.0 - cfg.ambient) * cos
        colors = base_rgb[s] * shade[:, None]
        if cfg.color_noise > 0:
            colors = colors + cfg.color_noise * rng.standard_normal(colors.shape)
        colors = np.clip(colors, 0.0, 1.0)
        labels = (s >= n_obs).astype(np.int8)

        depth = np.zeros(cfg.height * cfg.width, dtype=np.float32)
        depth[idx] = z
        return SensedCloud(
            points_cam=points_cam,
            colors=colors,
            labels=labels,
            depth=depth.reshape(cfg.height, cfg.width),
            camera_pose=self.base_T_cam.copy(),
            pixels=idx.astype(np.int64),
            segments=s.astype(np.int32),
            names=tuple(name for name, _, _ in meshes),
        )
