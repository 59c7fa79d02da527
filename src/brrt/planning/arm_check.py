"""Whole-arm collision check of a joint trajectory: every moving link against the world, and self-collision.

The planner only moves a tool sphere; this check replays the joint trajectory from
:func:`brrt.planning.trajectory.joint_path` with the robot's own collision geometry (its Pinocchio
``GeometryModel``: coal meshes and primitives). One Pinocchio ``GeometryModel`` holds the arm's moving links and
the world's obstacles (coal geometries built from the scene primitives and meshes, and/or one ``coal.OcTree`` for a
sensed world) with a collision pair per (link, obstacle); each configuration is then one
``pinocchio.computeCollisions`` call in C++ (batches go to Pinocchio's parallel collision pool). Self-collision
uses the robot's pruned self-collision pairs (:meth:`RobotModel.self_collision`).

Links fixed to the base (parent joint 0, e.g. the UR5's ``base_link``) are left out by default: no trajectory
moves them, and they sit on the mounting plane where floors and table tops end (z = 0), which would otherwise be
a collision at every configuration. The tool sphere itself is not part of the robot model (it is the planner's
abstraction around the flange), so nothing needs excluding for it.

Between consecutive rows of ``Q`` whose largest joint change exceeds ``max_joint_step`` (0.02 rad), configurations
are interpolated linearly so that no sample is further than that from the next.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Optional

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Scene, Sphere

__all__ = ["ArmCheckResult", "ArmCollisionChecker", "coal_geometry", "interpolate_joints"]


class ArmCheckResult(NamedTuple):
    """``free``; ``index``: the first row of ``Q`` whose configuration, or the motion from the previous row to
    it, collides (-1 when free); ``link``: the robot geometry involved; ``obstacle``: the obstacle's name,
    ``"octree"`` for the sensed map, or ``"self:<other link>"`` for a self-collision."""

    free: bool
    index: int
    link: str
    obstacle: str


def coal_geometry(shape: Any, name: str = "obstacle") -> Any:
    """A coal collision geometry for one scene shape (local frame, axis along local z as in the scene format)."""
    import coal

    if isinstance(shape, Box):
        return coal.Box(*(float(v) for v in shape.size))
    if isinstance(shape, Sphere):
        return coal.Sphere(float(shape.radius))
    if isinstance(shape, Cylinder):
        return coal.Cylinder(float(shape.radius), float(shape.height))
    if isinstance(shape, Capsule):
        return coal.Capsule(float(shape.radius), float(shape.height))
    if isinstance(shape, Mesh):
        m = coal.BVHModelOBBRSS()
        m.beginModel(len(shape.faces), len(shape.vertices))
        m.addVertices(np.ascontiguousarray(shape.vertices, dtype=np.float64))
        m.addTriangles(np.ascontiguousarray(shape.faces, dtype=np.int64))
        m.endModel()
        return m
    raise BrrtInputError(f"obstacle {name!r}: unsupported shape type {type(shape).__name__}")


def interpolate_joints(Q: np.ndarray, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """``(samples, row)``: ``Q`` with linear interpolation so consecutive samples differ by at most ``max_step``
    per joint; ``row[k]`` is the index of the row of ``Q`` that sample ``k`` leads up to (samples strictly
    between rows ``i - 1`` and ``i`` belong to ``i``)."""
    out, rows = [Q[:1]], [np.zeros(1, dtype=np.int64)]
    for i in range(1, len(Q)):
        d = float(np.max(np.abs(Q[i] - Q[i - 1])))
        n = max(1, int(math.ceil(d / max_step))) if d > max_step else 1
        t = (np.arange(1, n + 1) / n)[:, None]
        out.append(Q[i - 1] + t * (Q[i] - Q[i - 1]))
        rows.append(np.full(n, i, dtype=np.int64))
    return np.concatenate(out), np.concatenate(rows)


class ArmCollisionChecker:
    """Collision check of arm configurations against ``scene`` (exact geometry) and/or ``octree`` (a
    ``coal.OcTree`` of a sensed world, e.g. from :func:`brrt.geometry.octree.coal_octree`).

    ``margin`` (m) is a security margin: link-obstacle pairs closer than it count as colliding.
    ``include_fixed_links`` adds the links attached to the base (see the module notes). ``check_self`` adds the
    robot's self-collision test.
    """

    def __init__(
        self,
        robot: Any,
        scene: Optional[Scene] = None,
        octree: Any = None,
        *,
        margin: float = 0.0,
        max_joint_step: float = 0.02,
        include_fixed_links: bool = False,
        check_self: bool = True,
    ) -> None:
        import pinocchio as pin

        if scene is not None and not isinstance(scene, Scene):
            raise BrrtInputError(f"ArmCollisionChecker: expected a Scene, got {type(scene).__name__}")
        m = float(margin)
        if not (math.isfinite(m) and m >= 0):
            raise BrrtInputError(f"ArmCollisionChecker margin: must be a finite number >= 0, got {margin!r}")
        s = float(max_joint_step)
        if not (math.isfinite(s) and s > 0):
            raise BrrtInputError(f"ArmCollisionChecker max_joint_step: must be positive, got {max_joint_step!r}")
        self._pin = pin
        self.robot = robot
        self.max_joint_step = s
        self.check_self = bool(check_self)
        model = robot.model
        self._model = model
        self._data = model.createData()

        # The base frame in Pinocchio's world frame: scene obstacles are given in the base frame.
        d0 = model.createData()
        pin.framesForwardKinematics(model, d0, pin.neutral(model))
        oMb = d0.oMf[model.getFrameId(robot.base_frame)].copy()

        gm = pin.GeometryModel()
        links: list[int] = []
        for g in robot.collision_model.geometryObjects:
            if g.parentJoint == 0 and not include_fixed_links:
                continue
            links.append(gm.addGeometryObject(pin.GeometryObject(g.name, g.parentJoint, g.parentFrame,
                                                                 g.placement, g.geometry)))  # fmt: skip
        self.link_names = tuple(gm.geometryObjects[i].name for i in links)
        obstacles: list[int] = []
        self._keep: list[Any] = []  # keep the coal geometries alive with the model
        if scene is not None:
            for ob in scene.obstacles:
                geom = coal_geometry(ob.shape, ob.name)
                self._keep.append(geom)
                placement = oMb * pin.SE3(np.asarray(ob.pose.rotation, dtype=np.float64),
                                          np.asarray(ob.pose.position, dtype=np.float64))  # fmt: skip
                obstacles.append(gm.addGeometryObject(pin.GeometryObject(f"world/{ob.name}", 0, 0, placement, geom)))
        if octree is not None:
            import coal

            if not isinstance(octree, coal.OcTree):
                raise BrrtInputError(f"ArmCollisionChecker: octree must be a coal.OcTree, got {type(octree).__name__}")
            self._keep.append(octree)
            obstacles.append(gm.addGeometryObject(pin.GeometryObject("world/octree", 0, 0, oMb, octree)))
        self.obstacle_names = tuple(gm.geometryObjects[i].name.removeprefix("world/") for i in obstacles)
        for a in links:
            for b in obstacles:
                gm.addCollisionPair(pin.CollisionPair(a, b))
        self._gm = gm
        self._gd = gm.createData()
        for req in self._gd.collisionRequests:
            req.security_margin = m
        self._margin = m
        self._pool = None
        self._self_gd = robot.collision_model.createData()
        self.n_checked = 0

    # ------------------------------------------------------------------ single configurations

    def _world_hit(self, q: np.ndarray) -> Optional[tuple[str, str]]:
        pin = self._pin
        if len(self._gm.collisionPairs) == 0:
            return None
        if not pin.computeCollisions(self._model, self._data, self._gm, self._gd, q, True):
            return None
        for k, res in enumerate(self._gd.collisionResults):
            if res.isCollision():
                cp = self._gm.collisionPairs[k]
                a = self._gm.geometryObjects[cp.first].name
                b = self._gm.geometryObjects[cp.second].name.removeprefix("world/")
                return a, b
        return "?", "?"  # pragma: no cover - computeCollisions said yes

    def _self_hit(self, q: np.ndarray) -> Optional[tuple[str, str]]:
        pin, cm = self._pin, self.robot.collision_model
        if not pin.computeCollisions(self._model, self._data, cm, self._self_gd, q, True):
            return None
        for k, res in enumerate(self._self_gd.collisionResults):
            if res.isCollision():
                cp = cm.collisionPairs[k]
                return cm.geometryObjects[cp.first].name, "self:" + cm.geometryObjects[cp.second].name
        return "?", "self"  # pragma: no cover

    def config_collision(self, q: Any) -> Optional[tuple[str, str]]:
        """``None`` if configuration ``q`` is free, else ``(link, obstacle)`` of one colliding pair."""
        q = self.robot._check_q(q, "configuration")
        hit = self._world_hit(q)
        if hit is None and self.check_self:
            hit = self._self_hit(q)
        return hit

    def config_free(self, q: Any) -> bool:
        return self.config_collision(q) is None

    # ------------------------------------------------------------------ trajectories

    def _batch_hits(self, S: np.ndarray) -> np.ndarray:
        """(K,) bool: sample ``k`` collides with the world (Pinocchio's parallel pool)."""
        pin = self._pin
        if len(self._gm.collisionPairs) == 0 or len(S) == 0:
            return np.zeros(len(S), dtype=bool)
        if self._pool is None:
            threads = max(1, min(8, getattr(self.robot, "_threads", 1)))
            self._pool = pin.GeometryPool(self._model, self._gm, threads)
            for gd in self._pool.getGeometryDatas():
                for req in gd.collisionRequests:
                    req.security_margin = self._margin
            self._threads = threads
        res = pin.computeCollisionsInParallel(self._threads, self._pool, np.asfortranarray(S.T), True)
        return np.asarray(res, dtype=bool).reshape(len(S))

    def check(self, Q: Any) -> ArmCheckResult:
        """Check the joint trajectory ``Q`` (M, nq), interpolated to ``max_joint_step``; the first collision wins."""
        Q = np.asarray(Q, dtype=np.float64)
        if Q.ndim == 1:
            Q = Q[None]
        if Q.ndim != 2 or Q.shape[1] != self.robot.nq or not np.all(np.isfinite(Q)):
            raise BrrtInputError(f"ArmCollisionChecker.check: expected a finite (M, {self.robot.nq}) array, "
                                 f"got {Q.shape}")
        if len(Q) == 0:
            return ArmCheckResult(True, -1, "", "")
        S, rows = interpolate_joints(Q, self.max_joint_step)
        self.n_checked += len(S)
        bad = self._batch_hits(S)
        if self.check_self:
            bad |= self.robot.self_collision_batch(S)
        hits = np.flatnonzero(bad)
        if len(hits) == 0:
            return ArmCheckResult(True, -1, "", "")
        k = int(hits[0])
        link, obstacle = self.config_collision(S[k]) or ("?", "?")
        return ArmCheckResult(False, int(rows[k]), link, obstacle)
