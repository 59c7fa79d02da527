"""Bottleneck points from a fine-tuned checkpoint: grid + start + goal (metres) -> k points (metres, base frame).

The checkpoint (``data/finetune/model.pt``, written by the finetune stage) carries everything needed: the
network's config and weights (a BottleneckNet, the dense head, or a HeatmapNet, the heatmap head), and in
``extra`` the label frame (``label_frame``: how start, goal and labels were normalized) and the grid the network
was trained on (``grid``: a GridSpec dict). So::

    p = load_predictor("data/finetune/model.pt")
    points = p.predict(grid, start, goal)            # (3, 3) metres
    points = predict_scene(scene, start, goal, p)    # senses the scene first (the sensing pose)

Bad input (missing or foreign checkpoint, a grid of another shape or spec, a non-finite start or goal) is a
:class:`~brrt.errors.BrrtInputError` naming the file or value; a start or goal outside the network's grid is its
subclass :class:`~brrt.errors.OutsideGridError`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from brrt.errors import BrrtInputError, BrrtTypeError, OutsideGridError
from brrt.geometry.voxel_grid import GridSpec
from brrt.labelling.dataset import LabelFrame
from brrt.learning.checkpoint import load_checkpoint
from brrt.learning.heatmap import BOTTLENECK_MODELS, BottleneckModel
from brrt.planning.problem import as_count, as_point

__all__ = ["Predictor", "check_inside", "load_predictor", "predictor_extra", "sense_grid", "predict_scene"]


def predictor_extra(frame: LabelFrame, spec: Optional[GridSpec], n_labels: int = 3) -> dict[str, Any]:
    """The ``extra`` keys :func:`load_predictor` needs (the finetune stage writes these and more)."""
    return {"label_frame": frame.to_dict(), "grid": spec.to_dict() if spec is not None else None,
            "n_labels": int(n_labels)}  # fmt: skip


@dataclass(frozen=True, eq=False)
class Predictor:
    """A fine-tuned bottleneck model (either head) with its label frame and training grid spec."""

    model: BottleneckModel
    frame: LabelFrame
    spec: Optional[GridSpec]
    n_labels: int
    source: str = ""

    def _check_grids(self, grids: np.ndarray) -> np.ndarray:
        shape = tuple(self.model.config.backbone.in_shape)
        g = np.asarray(grids, dtype=np.float32)
        if g.ndim != 4 or tuple(g.shape[1:]) != shape:
            raise BrrtInputError(f"{self.source or 'model'}: expected grids of shape "
                                 f"(B, {', '.join(map(str, shape))}), got {g.shape}")  # fmt: skip
        if not np.all(np.isfinite(g)):
            raise BrrtInputError("grid: non-finite values")
        return g

    def check_spec(self, spec: GridSpec) -> None:
        """The grid a scene was sensed into must be the one the network was trained on."""
        if self.spec is None:
            return
        same = (tuple(spec.shape) == tuple(self.spec.shape)
                and np.allclose(spec.origin, self.spec.origin, atol=1e-9)
                and math.isclose(spec.voxel_size, self.spec.voxel_size, abs_tol=1e-12))  # fmt: skip
        if not same:
            raise BrrtInputError(f"{self.source or 'model'}: trained on the grid {_spec_text(self.spec)}, but this "
                                 f"query's is {_spec_text(spec)} (another robot or grid setting?)")  # fmt: skip

    @torch.inference_mode()
    def predict_batch(self, grids: Any, starts: Any, goals: Any) -> np.ndarray:
        """``(B, X, Y, Z)`` grids, ``(B, 3)`` starts and goals (m) -> ``(B, k, 3)`` points (m, base frame)."""
        g = self._check_grids(grids)
        s, e = _rows3(starts, "starts"), _rows3(goals, "goals")
        if not (len(s) == len(e) == len(g)):
            raise BrrtInputError(f"predict: {len(g)} grids, {len(s)} starts and {len(e)} goals")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(e))):
            raise BrrtInputError("predict: non-finite start or goal")
        cond = self.frame.normalize(np.concatenate([s, e], axis=1)).astype(np.float32)
        out = self.model(torch.from_numpy(g).unsqueeze(1), torch.from_numpy(cond)).double().numpy()
        return self.frame.denormalize(out).reshape(len(g), self.n_labels, 3)

    def predict(self, grid: Any, start: Any, goal: Any) -> np.ndarray:
        """One query: a ``(X, Y, Z)`` grid, start and goal (m, base frame) -> ``(k, 3)`` bottleneck points (m).
        A start or goal outside the grid the network was trained on is refused (:meth:`check_query`)."""
        return self._predict_one(grid, *self.check_query(start, goal))

    def check_query(self, start: Any, goal: Any, names: tuple[str, str] = ("start", "goal")
                    ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """The checks a query can have before its scene is sensed (which takes seconds): the start and goal as
        finite 3-vectors, inside the network's grid when the checkpoint records it. ``names`` name them in the
        errors (the CLI's ``("--start", "--goal")``); :meth:`predict_on` then runs the query on the sensed grid."""
        names = _names(names)
        s, e = as_point(start, names[0]), as_point(goal, names[1])
        if self.spec is not None:
            check_inside(self.spec, s, e, names)
        return s, e

    def predict_on(self, grid: Any, spec: GridSpec, start: Any, goal: Any,
                   names: tuple[str, str] = ("start", "goal")) -> np.ndarray:  # fmt: skip
        """:meth:`predict` of a grid of ``spec``, checked first (:meth:`check_spec`, and the start and goal inside
        it, named by ``names`` as in :meth:`check_query`): the ``(grid, spec, start, goal) -> (k, 3)`` signature of
        the planners' bottleneck predictors (``evaluate``'s ``model_predictor``), and the second half of a query
        :meth:`check_query` passed before sensing (the check here costs microseconds)."""
        self.check_spec(spec)
        names = _names(names)
        s, e = as_point(start, names[0]), as_point(goal, names[1])
        check_inside(spec, s, e, names)  # the spec is the network's (check_spec): once is enough
        return self._predict_one(grid, s, e)

    def _predict_one(self, grid: Any, s: np.ndarray, e: np.ndarray) -> np.ndarray:
        """One query whose start and goal (finite 3-vectors) were checked against the grid already."""
        return self.predict_batch(np.asarray(grid)[None], s[None], e[None])[0]


def _spec_text(spec: GridSpec) -> str:
    """A grid for a message: its origin and voxel size rounded to a micrometre (not -0.5599999999999999)."""
    origin = ", ".join(f"{round(float(v), 6):g}" for v in spec.origin)
    return f"(origin [{origin}] m, voxel {round(float(spec.voxel_size), 6):g} m, shape {list(spec.shape)})"


def _names(names: Any) -> tuple[str, str]:
    """What the errors call the start and goal: two non-empty strings, as :func:`brrt.planning.plan_scene` takes."""
    if not (isinstance(names, (tuple, list)) and len(names) == 2 and all(isinstance(n, str) and n for n in names)):
        raise BrrtInputError(f"names must be two non-empty strings (start, goal), got {names!r}")
    return names[0], names[1]


def _rows3(value: Any, what: str) -> np.ndarray:
    """``value`` as ``(B, 3)`` float64 rows (one point as ``(3,)`` too), or :class:`BrrtInputError` naming ``what``."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise BrrtInputError(f"predict: {what}: expected (B, 3) numbers, got {type(value).__name__}") from None
    if a.shape == (3,):
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 3:
        raise BrrtInputError(f"predict: {what}: expected (B, 3) numbers, got shape {a.shape}")
    return a


def check_inside(spec: GridSpec, start: Any, goal: Any, names: tuple[str, str] = ("start", "goal")) -> None:
    """:class:`~brrt.errors.OutsideGridError` (a BrrtInputError) when ``start`` or ``goal`` (m, base frame) lies
    outside the grid of ``spec``: the network sees the scene inside its grid only, and its predictions for a query
    outside are extrapolation."""
    for what, p in zip(names, (start, goal)):
        p = np.asarray(p, dtype=np.float64).reshape(3)
        if not spec.contains(p[None])[0]:
            box = " - ".join("[" + ", ".join(f"{v:.2f}" for v in c) + "]" for c in (spec.lo, spec.hi))
            raise OutsideGridError(f"{what} {p.tolist()} is outside the network's grid {box} m")


def load_predictor(path: str | os.PathLike) -> Predictor:
    """Read a fine-tuned checkpoint (onto the CPU); errors name the file when it is not a bottleneck model with
    its frame."""
    path = Path(path)
    try:
        model, config, extra = load_checkpoint(path, map_location="cpu")
    except BrrtInputError as exc:  # torch's unpickling errors run over several lines: keep the first
        lines = str(exc).strip().splitlines()
        if len(lines) < 2:
            raise
        first = lines[0]  # closing the parenthesis torch's text opened
        raise BrrtInputError(first + (" ...)" if first.count("(") > first.count(")") else " ...")) from exc
    if not isinstance(model, BOTTLENECK_MODELS):
        raise BrrtInputError(f"{path}: a {type(model).__name__} checkpoint, not a fine-tuned bottleneck model "
                             "(data/finetune/model.pt)")  # fmt: skip
    if "label_frame" not in extra:
        raise BrrtInputError(f"{path}: no 'label_frame' in the checkpoint's extra (not written by the finetune stage)")
    frame = LabelFrame.from_dict(extra["label_frame"], where=f"{path} extra 'label_frame'")
    spec = GridSpec.from_dict(extra["grid"], where=f"{path} extra 'grid'") if extra.get("grid") is not None else None
    k = int(extra.get("n_labels", config.n_outputs // 3))
    if k < 1 or 3 * k != config.n_outputs:
        raise BrrtInputError(f"{path}: {config.n_outputs} outputs do not hold {k} xyz points")
    if spec is not None and tuple(spec.shape) != tuple(config.backbone.in_shape):
        raise BrrtInputError(f"{path}: grid shape {spec.shape} differs from the network input "
                             f"{config.backbone.in_shape}")
    if config.cond_dim != 6:
        raise BrrtInputError(f"{path}: the network takes {config.cond_dim} condition numbers, expected 6 (start, goal)")
    model.eval()
    return Predictor(model=model, frame=frame, spec=spec, n_labels=k, source=str(path))


def _sensing_args(scene: Any, seed: Any, camera_yaw: Any) -> tuple[Any, int, Optional[float]]:
    """:func:`sense_grid`'s scene, seed and camera yaw checked (before a checkpoint loads or sensing starts)."""
    from brrt.geometry.scene import Scene

    if not isinstance(scene, Scene):
        hint = " (read a file with brrt.geometry.scene_io.load_scene)" if isinstance(scene, (str, os.PathLike)) else ""
        raise BrrtTypeError(f"scene: expected a brrt Scene{hint}, got {type(scene).__name__}")
    seed = as_count(seed, "seed")
    if camera_yaw is None:
        return scene, seed, None
    if isinstance(camera_yaw, bool) or not isinstance(camera_yaw, (int, float, np.integer, np.floating)):
        raise BrrtInputError(f"camera yaw: expected a number of degrees or None, got {camera_yaw!r}")
    if not math.isfinite(float(camera_yaw)):
        raise BrrtInputError(f"camera yaw: non-finite value {camera_yaw!r}")
    return scene, seed, float(camera_yaw)


def robot_grid(robot: Any = "ur5") -> tuple[Any, GridSpec]:
    """``(RobotModel, GridSpec)``: the robot (a catalog name, a URDF path or a RobotModel) and the grid
    :func:`sense_grid` senses for it (its defaults' ``grid`` section), known before any sensing: a checkpoint
    trained on another grid is refused by :meth:`Predictor.check_spec` without the seconds a sensing takes."""
    from brrt.config import from_mapping
    from brrt.robots.catalog import load_robot
    from brrt.robots.model import RobotModel
    from brrt.sensing.sense import grid_spec
    from brrt.settings import GridSettings, model_defaults

    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    return model, grid_spec(from_mapping(GridSettings, model_defaults(model)["grid"], "grid"))


def sense_grid(scene: Any, robot: Any = "ur5", seed: int = 0, camera_yaw: Optional[float] = None
               ) -> tuple[np.ndarray, GridSpec]:  # fmt: skip
    """Sense ``scene`` as ``brrt sense`` does (the robot in its sensing configuration, the robot's default camera,
    kinematic self-filter) and return its 32³ grid and spec. ``robot`` is a catalog name, a URDF path or a
    :class:`~brrt.robots.model.RobotModel`; ``camera_yaw`` in degrees, None faces the obstacles."""
    import dataclasses

    from brrt.config import from_mapping
    from brrt.robots.catalog import load_robot
    from brrt.sensing.sense import facing_yaw_deg, grid_spec, sense_scene
    from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, SensorSettings, model_defaults

    from brrt.robots.model import RobotModel

    scene, seed, camera_yaw = _sensing_args(scene, seed, camera_yaw)
    model = robot if isinstance(robot, RobotModel) else load_robot(robot)
    sections = model_defaults(model)
    sensor = from_mapping(SensorSettings, sections["sensor"], "sensor")
    grid = from_mapping(GridSettings, sections["grid"], "grid")
    # only the grid is returned: the octree's unknown leaves would be work thrown away
    octree = dataclasses.replace(from_mapping(OctreeSettings, sections["octree"], "octree"), unknown="free")
    home = sections["robot"].get("home")
    q_sense = model.q_home if home is None else np.asarray(home, dtype=float)  # as synth_scenes sensed the training set
    yaw = facing_yaw_deg(scene, grid_spec(grid)) if camera_yaw is None else camera_yaw
    sensor = dataclasses.replace(sensor, yaw_deg=yaw)
    if sensor.grid_views == "primary":
        sensor = dataclasses.replace(sensor, extra_views=())  # the grid is the primary camera's: skip the rig
    sensed = sense_scene(scene, model, q_sense, sensor, PreprocessSettings(), grid, octree,
                         np.random.default_rng(seed))  # fmt: skip
    return sensed.grid, sensed.spec


def predict_scene(scene: Any, start: Any, goal: Any, predictor: Predictor | str | os.PathLike, *,
                  robot: Any = "ur5", seed: int = 0, camera_yaw: Optional[float] = None,
                  names: tuple[str, str] = ("start", "goal"), timings: Optional[dict[str, float]] = None
                  ) -> np.ndarray:  # fmt: skip
    """Sense ``scene`` (see :func:`sense_grid`; ``robot`` a name, URDF path or RobotModel) and predict its ``(k, 3)``
    bottleneck points (m, base frame) for the start and goal (m, base frame).

    The start and goal are checked before sensing (:meth:`Predictor.check_query`; ``names`` name them in the
    errors). ``timings``, when given, receives ``sense_s`` and ``inference_s`` (seconds)."""
    names = _names(names)
    for point, name in ((start, names[0]), (goal, names[1])):  # before loading a checkpoint (torch: seconds)
        as_point(point, name)
    _sensing_args(scene, seed, camera_yaw)
    p = predictor if isinstance(predictor, Predictor) else load_predictor(predictor)
    s, e = p.check_query(start, goal, names)
    model, expected = robot_grid(robot)
    p.check_spec(expected)  # another robot's grid: refused before sensing
    t0 = time.perf_counter()
    grid, spec = sense_grid(scene, robot=model, seed=seed, camera_yaw=camera_yaw)
    t1 = time.perf_counter()
    points = p.predict_on(grid, spec, s, e, names)
    if timings is not None:
        timings.update(sense_s=t1 - t0, inference_s=time.perf_counter() - t1)
    return points
