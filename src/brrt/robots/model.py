"""A serial manipulator: Pinocchio kinematics, Coal self-collision, triangle meshes, and inverse kinematics.

Conventions:

* Every pose is expressed in the robot's **base frame** (``base_frame``, the URDF's root link unless a name
  says otherwise), as a 4x4 homogeneous matrix.
* Joint vectors ``q`` have ``nq`` entries, one per 1-DoF joint (revolute or prismatic). URDF ``continuous``
  joints are turned into revolute joints limited to +-2 pi when the model is built (:mod:`brrt.robots.catalog`),
  so ``q_lower``/``q_upper`` are always finite.
* The planner keeps the tool at a fixed orientation, :data:`DEFAULT_TOOL_ROTATION` unless a rotation is passed.

Inverse kinematics solves the full pose (position and the fixed rotation) with damped least squares:
:meth:`RobotModel.ik_position` is the reference, one target at a time, with Pinocchio's
``computeFrameJacobian`` and ``log3``; :meth:`RobotModel.ik_batch` runs the same iteration vectorized over
many targets with NumPy (forward kinematics and Jacobians of the tool chain written out for 1-DoF joints) and
checks self-collision with Pinocchio's parallel collision pool.
"""

from __future__ import annotations

import functools
import os
from typing import Optional

import numpy as np
import pinocchio as pin

from brrt.errors import BrrtInputError
from brrt.geometry.meshing import shape_mesh
from brrt.geometry.scene import Box, Capsule, Cylinder, Sphere

#: The fixed end-effector orientation used for planning (in the base frame): a +90 deg turn about base y, so
#: the tool's z axis (the approach direction out of the flange) points horizontally forward along base +x,
#: its x axis points down (-z) and its y axis along base +y. Every IK entry point takes a rotation argument
#: that overrides it.
DEFAULT_TOOL_ROTATION = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
DEFAULT_TOOL_ROTATION.setflags(write=False)

_TWO_PI = 2.0 * np.pi
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _log3_batch(E: np.ndarray) -> np.ndarray:
    """Rotation vectors of a batch of rotation matrices (N, 3, 3); SciPy handles angles near pi."""
    tr = E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2]
    cos = np.clip(0.5 * (tr - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    w = 0.5 * np.stack([E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], axis=1)
    sin = np.sin(theta)
    small = theta < 1e-6
    scale = np.where(small, 1.0 + theta * theta / 6.0, theta / np.where(small, 1.0, sin))
    out = w * scale[:, None]
    near_pi = theta > np.pi - 1e-3
    if np.any(near_pi):
        from scipy.spatial.transform import Rotation  # rare path; keeps start-up light

        out[near_pi] = Rotation.from_matrix(E[near_pi]).as_rotvec()
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _geometry_mesh(geom, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (local frame) of one Coal collision geometry."""
    kind = type(geom).__name__
    if kind.startswith("BVHModel"):
        v = np.array(geom.vertices(), dtype=np.float64).reshape(-1, 3)
        f = np.empty((geom.num_tris, 3), dtype=np.int64)
        for i in range(geom.num_tris):
            t = geom.tri_indices(i)
            f[i] = (t[0], t[1], t[2])
        return v, f
    # Primitives (Coal's convention, like URDF's and brrt's: centred, axis along local z).
    if kind == "Box":
        return shape_mesh(Box(tuple(2.0 * np.asarray(geom.halfSide, dtype=float))), resolution=16)
    if kind == "Cylinder":
        return shape_mesh(Cylinder(float(geom.radius), 2.0 * float(geom.halfLength)), resolution=24)
    if kind == "Sphere":
        return shape_mesh(Sphere(float(geom.radius)), resolution=24)
    if kind == "Capsule":
        return shape_mesh(Capsule(float(geom.radius), 2.0 * float(geom.halfLength)), resolution=24)
    raise BrrtInputError(f"{what}: unsupported collision geometry type {kind}")


# ----------------------------------------------------------------------------------------------------------


_REACH_CACHE_VERSION = 1


class RobotModel:
    """A fixed-base serial arm built from a Pinocchio model and its collision ``GeometryModel``.

    Build it with :func:`brrt.robots.catalog.load_robot`. Arrays exposed as attributes are read-only (the
    catalog shares one instance per robot). The object keeps Pinocchio ``Data`` buffers, so one instance must
    not be used from several threads at once.

    Self-collision pairs: whatever pairs ``collision_model`` already holds (e.g. from an SRDF); if it holds
    none, all pairs. Then, like an SRDF generator would, pairs of geometries on the same or adjacent joints,
    pairs in contact at ``q_home``, and pairs in contact in at least 95 % of 400 random configurations
    (fixed seed) are removed.
    """

    def __init__(
        self,
        name: str,
        model: "pin.Model",
        collision_model: "pin.GeometryModel",
        *,
        tool_frame: str = "tool0",
        base_frame: Optional[str] = None,
        q_home: Optional[np.ndarray] = None,
        source: Optional[str] = None,
    ) -> None:
        self.name = str(name)
        self.source = source if source is not None else self.name
        self.model = model
        self.collision_model = collision_model
        self._data = model.createData()
        what = f"robot {self.name!r}"

        if model.nq != model.nv:
            raise BrrtInputError(f"{what}: only 1-DoF joints are supported (nq={model.nq}, nv={model.nv})")
        kinds = []
        for j in range(1, model.njoints):
            short = model.joints[j].shortname()
            if short in _REVOLUTE:
                kinds.append("R")
            elif short in _PRISMATIC:
                kinds.append("P")
            else:
                raise BrrtInputError(f"{what}: joint {model.names[j]!r} has unsupported type {short}")
        self.nq = int(model.nq)
        self.joint_names = tuple(model.names[j] for j in range(1, model.njoints))

        lo = np.array(model.lowerPositionLimit, dtype=np.float64)
        hi = np.array(model.upperPositionLimit, dtype=np.float64)
        for k, kind in enumerate(kinds):
            if kind == "R":
                lo[k] = max(lo[k], -_TWO_PI) if np.isfinite(lo[k]) else -_TWO_PI
                hi[k] = min(hi[k], _TWO_PI) if np.isfinite(hi[k]) else _TWO_PI
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise BrrtInputError(f"{what}: prismatic joints need finite limits")
        if np.any(lo > hi):
            bad = [self.joint_names[k] for k in np.flatnonzero(lo > hi)]
            raise BrrtInputError(f"{what}: lower limit above upper limit for joints {bad}")
        self.q_lower = _readonly(lo)
        self.q_upper = _readonly(hi)
        self.v_max = _readonly(model.velocityLimit)

        if not model.existFrame(tool_frame):
            raise BrrtInputError(f"{what}: no frame named {tool_frame!r}")
        self.tool_frame = tool_frame
        self._tool_fid = model.getFrameId(tool_frame)
        if base_frame is None:
            base_frame = "base_link" if model.existFrame("base_link") else model.frames[1].name
        if not model.existFrame(base_frame):
            raise BrrtInputError(f"{what}: no frame named {base_frame!r}")
        self.base_frame = base_frame
        base_fid = model.getFrameId(base_frame)
        if model.frames[base_fid].parentJoint != 0:
            raise BrrtInputError(f"{what}: base frame {base_frame!r} must not move with a joint")
        pin.framesForwardKinematics(model, self._data, pin.neutral(model))
        self._oMb = self._data.oMf[base_fid].copy()  # base frame in Pinocchio's world (universe) frame
        self._bMo = self._oMb.inverse()
        self._bMo_h = self._bMo.homogeneous.copy()

        self._build_chain(kinds)

        if q_home is None:
            q_home = np.clip(np.zeros(self.nq), self.q_lower, self.q_upper)
        self.q_home = _readonly(self._check_q(q_home, "q_home"))

        self._geom_data = collision_model.createData()
        self._prune_collision_pairs()
        self._threads = max(1, min(8, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1))
        self._pool: Optional[pin.GeometryPool] = None

        self._local_meshes = []
        for g in collision_model.geometryObjects:
            v, f = _geometry_mesh(g.geometry, f"{what}: geometry {g.name!r}")
            v = _readonly(v)
            f = np.asarray(f, dtype=np.int64)
            f.setflags(write=False)
            self._local_meshes.append((g.name, v, f))

    # ------------------------------------------------------------------ kinematic chain for batched FK / IK

    def _build_chain(self, kinds: list[str]) -> None:
        m = self.model
        tool = m.frames[self._tool_fid]
        chain = [int(j) for j in m.supports[tool.parentJoint] if j != 0]
        d = m.createData()
        pin.forwardKinematics(m, d, pin.neutral(m))
        self._chain_idx_q = np.array([m.idx_qs[j] for j in chain], dtype=np.int64)
        self._chain_revolute = np.array([kinds[j - 1] == "R" for j in chain])
        self._chain_rot = np.array([m.jointPlacements[j].rotation for j in chain])
        self._chain_trans = np.array([m.jointPlacements[j].translation for j in chain])
        axes, skews, skews2 = [], [], []
        for j in chain:
            s = np.asarray(d.joints[j].S).reshape(6)
            a = s[3:] if kinds[j - 1] == "R" else s[:3]
            a = a / np.linalg.norm(a)
            axes.append(a)
            k = _skew(a)
            skews.append(k)
            skews2.append(k @ k)
        self._chain_axis = np.array(axes)
        # Per joint: [translation | M axis | M | M K | M K^2]^T, see _fk_chain.
        self._chain_wt = np.array(
            [
                np.column_stack([t, r @ a, r, r @ k, r @ k2]).T
                for t, r, a, k, k2 in zip(self._chain_trans, self._chain_rot, axes, skews, skews2)
            ]
        )
        self._tool_rot = tool.placement.rotation.copy()
        self._tool_trans = tool.placement.translation.copy()
        # The last chain joint's origin in the tool frame (constant: the tool is rigid on that joint's child).
        self._last_joint_in_tool = -self._tool_rot.T @ self._tool_trans
        # Placements are relative to the parent joint; the chain from the root must be unbroken.
        for a, b in zip(chain[:-1], chain[1:]):
            if m.parents[b] != a:
                raise BrrtInputError(f"robot {self.name!r}: tool chain is not serial at {m.names[b]!r}")
        if chain and m.parents[chain[0]] != 0:
            raise BrrtInputError(f"robot {self.name!r}: tool chain does not start at the root")
        if len(chain) < 2:
            raise BrrtInputError(f"robot {self.name!r}: needs at least two joints between base and tool")

    def _fk_chain(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vectorized FK in Pinocchio's world frame: tool (p (N,3), R (N,3,3)), joint axes and origins (N,k,3).

        The N rotations are kept transposed side by side, ``Rt[:, 3m + i] = R_m[i, :]``, so that per joint
        one (11 x 3) @ (3 x 3N) product gives the joint origin step, its axis, and the rotation's three
        Rodrigues terms R M, R M K, R M K^2 (M the joint placement, K the axis' cross-product matrix) as
        contiguous rows.
        """
        n = len(Q)
        k = len(self._chain_idx_q)
        Rt = np.tile(np.eye(3), n)  # (3, 3n)
        p = np.zeros(3 * n)
        axes = np.empty((n, k, 3))
        origins = np.empty((n, k, 3))
        for i in range(k):
            out = self._chain_wt[i] @ Rt  # (11, 3n)
            p = p + out[0]
            axes[:, i] = out[1].reshape(n, 3)
            origins[:, i] = p.reshape(n, 3)
            qi = Q[:, self._chain_idx_q[i]]
            if self._chain_revolute[i]:
                s = np.repeat(np.sin(qi), 3)
                c = np.repeat(1.0 - np.cos(qi), 3)
                Rt = out[2:5] + s * out[5:8] + c * out[8:11]
            else:
                p = p + out[1] * np.repeat(qi, 3)
                Rt = out[2:5]
        p_tool = (p + self._tool_trans @ Rt).reshape(n, 3)
        R_tool = (self._tool_rot.T @ Rt).reshape(3, n, 3).transpose(1, 2, 0)
        return p_tool, R_tool, axes, origins

    def _jacobian_chain(self, p_tool, axes, origins) -> np.ndarray:
        """World-aligned 6 x nq Jacobians (linear; angular) at the tool origin, batched."""
        n = len(p_tool)
        J = np.zeros((n, 6, self.nq))
        lin = np.where(
            self._chain_revolute[None, :, None], np.cross(axes, p_tool[:, None, :] - origins), axes
        )
        ang = np.where(self._chain_revolute[None, :, None], axes, 0.0)
        J[:, :3, self._chain_idx_q] = lin.transpose(0, 2, 1)
        J[:, 3:, self._chain_idx_q] = ang.transpose(0, 2, 1)
        return J

    # ------------------------------------------------------------------ input checks

    def _check_q(self, q, what: str = "q") -> np.ndarray:
        try:
            q = np.asarray(q, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"{what}: expected {self.nq} joint values") from exc
        if q.shape != (self.nq,):
            raise BrrtInputError(f"{what}: expected shape ({self.nq},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise BrrtInputError(f"{what}: non-finite joint value")
        return q

    def _check_Q(self, Q, what: str = "Q") -> np.ndarray:
        Q = np.asarray(Q, dtype=np.float64)
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise BrrtInputError(f"{what}: expected shape (N, {self.nq}), got {Q.shape}")
        if not np.all(np.isfinite(Q)):
            raise BrrtInputError(f"{what}: non-finite joint value")
        return Q

    @staticmethod
    def _check_rotation(rotation, what: str = "rotation") -> np.ndarray:
        if rotation is None:
            return DEFAULT_TOOL_ROTATION.copy()
        try:
            r = np.asarray(rotation, dtype=np.float64)
        except (TypeError, ValueError):
            raise BrrtInputError(f"{what}: expected a finite 3x3 rotation matrix, got {rotation!r}") from None
        if r.shape != (3, 3) or not np.all(np.isfinite(r)):
            raise BrrtInputError(f"{what}: expected a finite 3x3 rotation matrix")
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise BrrtInputError(f"{what}: not a proper rotation matrix")
        return r

    # ------------------------------------------------------------------ kinematics

    def fk(self, q) -> dict[str, np.ndarray]:
        """Placements (4x4, base frame) of every link, joint and extra frame of the model at ``q``."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self._data, q)
        out = {}
        for i, fr in enumerate(self.model.frames):
            out[fr.name] = self._bMo_h @ self._data.oMf[i].homogeneous
        return out

    def tool_pose(self, q) -> np.ndarray:
        """4x4 pose of ``tool_frame`` in the base frame."""
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self._data, q)
        pin.updateFramePlacement(self.model, self._data, self._tool_fid)
        return self._bMo_h @ self._data.oMf[self._tool_fid].homogeneous

    def tool_position(self, q) -> np.ndarray:
        return self.tool_pose(q)[:3, 3].copy()

    def tool_pose_batch(self, Q) -> np.ndarray:
        """(N, 4, 4) tool poses in the base frame for a batch of configurations (vectorized, no Pinocchio)."""
        Q = self._check_Q(Q)
        p, R, _, _ = self._fk_chain(Q)
        T = np.zeros((len(Q), 4, 4))
        T[:, :3, :3] = R
        T[:, :3, 3] = p
        T[:, 3, 3] = 1.0
        return self._bMo_h @ T

    def default_tool_rotation(self) -> np.ndarray:
        """The planning orientation of the tool in the base frame (a copy of :data:`DEFAULT_TOOL_ROTATION`)."""
        return DEFAULT_TOOL_ROTATION.copy()

    def shoulder_position(self, q=None) -> np.ndarray:
        """Origin of the second joint of the tool chain (the shoulder, axis 2) in the base frame at ``q``
        (default ``q_home``). It moves with the first joint when the shoulder is offset from axis 1."""
        q = self.q_home if q is None else self._check_q(q)
        p = self._world_to_base_points(self._joint_origins(q[None])[0, 1][None])[0]
        return p

    def _joint_origins(self, Q: np.ndarray) -> np.ndarray:
        return self._fk_chain(Q)[3]

    def _world_to_base_points(self, P: np.ndarray) -> np.ndarray:
        return P @ self._bMo.rotation.T + self._bMo.translation

    def _extreme(self, fun, sign: float, Q: np.ndarray, values: np.ndarray, n_refine: int = 3) -> float:
        """max (sign=+1) or min (sign=-1) of ``fun`` over the joint box: the best of the samples ``Q``
        (``values = fun(Q)``) refined with bounded L-BFGS-B from the ``n_refine`` best ones."""
        order = np.argsort(-sign * values)[:n_refine]
        from scipy.optimize import minimize  # imported here: scipy.optimize costs ~0.7 s at start-up

        best = float(np.max(sign * values))
        bounds = list(zip(self.q_lower, self.q_upper))
        for i in order:
            res = minimize(lambda q: -sign * float(fun(q[None])[0]), Q[i], method="L-BFGS-B", bounds=bounds)
            q = np.clip(res.x, self.q_lower, self.q_upper)
            best = max(best, sign * float(fun(q[None])[0]))
        return sign * best

    @functools.cached_property
    def _reach_stats(self) -> dict:
        """Reach figures (see :meth:`_compute_reach_stats`), cached on disk per kinematic model, since they take
        about a second to compute and every IK call needs them (``$BRRT_CACHE_DIR``, default
        ``~/.cache/brrt``; delete it freely)."""
        import hashlib
        import json
        import os
        from pathlib import Path

        key = hashlib.sha256(
            repr((_REACH_CACHE_VERSION, self.nq, self.q_lower.tolist(), self.q_upper.tolist(),
                  [str(p) for p in self.model.jointPlacements], self.tool_frame)).encode()
        ).hexdigest()[:20]
        cache = (Path(os.environ.get("BRRT_CACHE_DIR", Path.home() / ".cache" / "brrt"))
                 / f"reach-{self.name}-{key}.json")
        try:
            data = json.loads(cache.read_text())
            return {k: (np.asarray(v) if isinstance(v, list) else v) for k, v in data.items()}
        except (OSError, ValueError):
            pass
        stats = self._compute_reach_stats()
        try:
            from brrt.atomic import atomic_write_text

            plain = {k: (v.tolist() if isinstance(v, np.ndarray) else float(v)) for k, v in stats.items()}
            atomic_write_text(cache, json.dumps(plain, sort_keys=True))
        except OSError:  # a read-only home: just recompute next time
            pass
        return stats

    def _compute_reach_stats(self) -> dict:
        """Reach figures from 20 000 random configurations (fixed seed), extremes refined by local optimization."""
        rng = np.random.default_rng(20240531)
        Q = rng.uniform(self.q_lower, self.q_upper, size=(20_000, self.nq))
        _, _, axes, origins = self._fk_chain(Q[:1])
        a0, o0, o1 = axes[0, 0], origins[0, 0], origins[0, 1]
        h1 = float(np.dot(o1 - o0, a0))
        # Centre of the workspace sphere: the point of axis 1 at the shoulder's height (configuration independent).
        centre = o0 + a0 * h1

        def tool_to_shoulder(Qb):
            p, _, _, o = self._fk_chain(Qb)
            return np.linalg.norm(p - o[:, 1], axis=1)

        def tool_to_centre(Qb):
            return np.linalg.norm(self._fk_chain(Qb)[0] - centre, axis=1)

        def last_joint_to_shoulder(Qb):
            o = self._fk_chain(Qb)[3]
            return np.linalg.norm(o[:, -1] - o[:, 1], axis=1)

        d_last = last_joint_to_shoulder(Q)
        return {
            "reach": self._extreme(tool_to_shoulder, 1.0, Q, tool_to_shoulder(Q)),
            "centre": centre,
            "radius": self._extreme(tool_to_centre, 1.0, Q, tool_to_centre(Q)),
            "axis0": a0,
            "origin0": o0,
            "h1": h1,
            "rho": float(np.linalg.norm((o1 - o0) - h1 * a0)),
            "last_min": self._extreme(last_joint_to_shoulder, -1.0, Q, d_last),
            "last_max": self._extreme(last_joint_to_shoulder, 1.0, Q, d_last),
        }

    def reach_radius(self) -> float:
        """Largest distance between tool0 and the shoulder (:meth:`shoulder_position`, same configuration)
        within the joint limits: the best of 20 000 random configurations (fixed seed) refined by bounded
        local optimization."""
        return self._reach_stats["reach"]

    def workspace_sphere(self) -> tuple[np.ndarray, float]:
        """(centre, radius) of a sphere holding every sampled tool0 position: the centre is the point of
        axis 1 at the shoulder's height, so it does not depend on the configuration."""
        st = self._reach_stats
        return self._world_to_base_points(st["centre"][None])[0], st["radius"]

    # ------------------------------------------------------------------ geometry

    def link_meshes(self, q) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """The collision geometry at ``q``: ``[(geometry name, V (N,3) float64 base frame, F (M,3) int64)]``."""
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self._data, q)
        pin.updateGeometryPlacements(self.model, self._data, self.collision_model, self._geom_data)
        out = []
        for i, (name, v, f) in enumerate(self._local_meshes):
            T = self._bMo_h @ self._geom_data.oMg[i].homogeneous
            out.append((name, v @ T[:3, :3].T + T[:3, 3], f))
        return out

    # ------------------------------------------------------------------ self-collision

    def _prune_collision_pairs(self) -> None:
        gm, m = self.collision_model, self.model
        if len(gm.collisionPairs) == 0:
            gm.addAllCollisionPairs()
        geoms = gm.geometryObjects

        def adjacent(a: int, b: int) -> bool:
            return a == b or m.parents[a] == b or m.parents[b] == a

        # Copy the pairs as plain index tuples first: the vector's elements are references that shift on removal.
        pairs = [(int(cp.first), int(cp.second)) for cp in gm.collisionPairs]
        drop = {p for p in pairs if adjacent(geoms[p[0]].parentJoint, geoms[p[1]].parentJoint)}
        self._remove_pairs(drop)
        pairs = [(int(cp.first), int(cp.second)) for cp in gm.collisionPairs]
        gd = gm.createData()
        pin.computeCollisions(m, self._data, gm, gd, self.q_home, False)
        self._remove_pairs({p for k, p in enumerate(pairs) if gd.collisionResults[k].isCollision()})
        pairs = [(int(cp.first), int(cp.second)) for cp in gm.collisionPairs]
        gd = gm.createData()
        rng = np.random.default_rng(7)
        Q = rng.uniform(self.q_lower, self.q_upper, size=(400, self.nq))
        hits = np.zeros(len(pairs))
        for q in Q:
            pin.computeCollisions(m, self._data, gm, gd, q, False)
            hits += [gd.collisionResults[k].isCollision() for k in range(len(pairs))]
        self._remove_pairs({p for k, p in enumerate(pairs) if hits[k] >= 0.95 * len(Q)})
        self._geom_data = gm.createData()

    def _remove_pairs(self, pairs: set[tuple[int, int]]) -> None:
        for a, b in pairs:
            self.collision_model.removeCollisionPair(pin.CollisionPair(a, b))

    def self_collision(self, q) -> bool:
        """True if two non-adjacent links of the arm touch at ``q`` (purely geometric: limits are not checked)."""
        q = self._check_q(q)
        return bool(pin.computeCollisions(self.model, self._data, self.collision_model, self._geom_data, q, True))

    def self_collision_batch(self, Q) -> np.ndarray:
        """(N,) bool: :meth:`self_collision` for each row of ``Q``, on Pinocchio's parallel collision pool."""
        Q = self._check_Q(Q)
        if len(Q) == 0:
            return np.zeros(0, dtype=bool)
        if self._pool is None:
            self._pool = pin.GeometryPool(self.model, self.collision_model, self._threads)
        res = pin.computeCollisionsInParallel(self._threads, self._pool, np.asfortranarray(Q.T), True)
        return np.asarray(res, dtype=bool).reshape(len(Q))

    def within_limits(self, q, tol: float = 1e-9) -> bool:
        """``q`` (rad; m for a prismatic joint) lies within the joint limits, ``tol`` included."""
        q = self._check_q(q)
        return bool(np.all(q >= self.q_lower - tol) and np.all(q <= self.q_upper + tol))

    # ------------------------------------------------------------------ inverse kinematics

    def _targets_to_world(self, P: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Base-frame targets -> Pinocchio world frame (the identity for every catalog robot)."""
        Ro, to = self._oMb.rotation, self._oMb.translation
        return P @ Ro.T + to, Ro @ R

    def _certainly_unreachable(self, P_world: np.ndarray, R_world: np.ndarray) -> np.ndarray:
        """Targets whose last-joint origin cannot be placed at a reachable distance from the shoulder.

        At a fixed tool rotation the last joint's origin ``w`` is fixed by the target; the shoulder (second
        joint origin) sweeps a circle about axis 1 (limits on axis 1 ignored) and ``|w - shoulder|`` must lie in
        the sampled-and-refined range of that distance, widened by 1 cm and 1 %.
        """
        if not (self._chain_revolute[0] and self._chain_revolute[-1]):
            return np.zeros(len(P_world), dtype=bool)
        st = self._reach_stats
        w = P_world + np.einsum("...ij,j->...i", R_world, self._last_joint_in_tool)
        d = w - st["origin0"]
        h = d @ st["axis0"]
        r = np.linalg.norm(d - h[:, None] * st["axis0"], axis=1)
        near = np.sqrt((h - st["h1"]) ** 2 + (r - st["rho"]) ** 2)
        far = np.sqrt((h - st["h1"]) ** 2 + (r + st["rho"]) ** 2)
        lo = st["last_min"] * 0.99 - 0.01
        hi = st["last_max"] * 1.01 + 0.01
        return (near > hi) | (far < lo)

    def _random_q(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(self.q_lower, self.q_upper, size=(n, self.nq))

    def ik_position(
        self,
        target_xyz,
        target_rotation=None,
        q0=None,
        rng: Optional[np.random.Generator] = None,
        n_restarts: int = 20,
        tol: float = 1e-4,
        max_iter: int = 200,
        rot_tol: float = 1e-3,
        damping: float = 1e-6,
    ) -> tuple[np.ndarray, bool]:
        """Joint configuration putting tool0 at ``target_xyz`` (base frame) with ``target_rotation``
        (default :data:`DEFAULT_TOOL_ROTATION`).

        Damped least-squares closed-loop IK (Pinocchio's ``computeFrameJacobian`` in ``LOCAL_WORLD_ALIGNED``,
        orientation error ``log3``), each step clipped to the joint limits, warm-started from ``q0`` (default
        ``q_home``), then up to ``n_restarts`` restarts from uniform random seeds drawn from ``rng`` (default
        ``default_rng(0)``). Success: position error < ``tol`` m, orientation error < ``rot_tol`` rad, and no
        self-collision. On failure returns the best configuration found (lowest error) and False.
        """
        p_t, R_t = self._check_target(target_xyz, target_rotation)
        p_w, R_w = self._targets_to_world(p_t[None], R_t)
        p_w, R_w = p_w[0], R_w
        q_start = self.q_home.copy() if q0 is None else np.clip(self._check_q(q0, "q0"), self.q_lower, self.q_upper)
        if self._certainly_unreachable(p_w[None], R_w[None])[0]:
            return q_start, False
        rng = np.random.default_rng(0) if rng is None else rng
        m, d, fid = self.model, self._data, self._tool_fid
        best_q, best_err = q_start.copy(), np.inf
        eye6 = np.eye(6)
        for attempt in range(n_restarts + 1):
            q = q_start.copy() if attempt == 0 else self._random_q(rng, 1)[0]
            stall, prev = 0, np.inf
            for _ in range(max_iter):
                J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)  # also updates d.oMf[fid]
                oMf = d.oMf[fid]
                err = np.concatenate([p_w - oMf.translation, pin.log3(R_w @ oMf.rotation.T)])
                ep, er = np.linalg.norm(err[:3]), np.linalg.norm(err[3:])
                e = ep + er
                if e < best_err:
                    best_q, best_err = q.copy(), e
                if ep < 0.1 * tol and er < 0.1 * rot_tol:
                    break
                stall = stall + 1 if e > 0.99 * prev else 0
                if stall >= 10:
                    break
                prev = min(prev, e)
                dq = J.T @ np.linalg.solve(J @ J.T + damping * eye6, err)
                nrm = np.linalg.norm(dq)
                if nrm > 0.5:
                    dq *= 0.5 / nrm
                q = np.clip(q + dq, self.q_lower, self.q_upper)
            if ep < tol and er < rot_tol and not self.self_collision(q):
                return q, True
        return best_q, False

    def _check_target(self, target_xyz, target_rotation) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(target_xyz, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise BrrtInputError(f"target_xyz: expected 3 finite numbers, got {target_xyz!r}")
        return p, self._check_rotation(target_rotation, "target_rotation")

    def ik_batch(
        self,
        targets,
        rotation=None,
        q0s=None,
        rng: Optional[np.random.Generator] = None,
        n_restarts: int = 10,
        tol: float = 1e-4,
        max_iter: int = 100,
        rot_tol: float = 1e-3,
        damping: float = 1e-6,
        seeds_per_round: int = 4,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`ik_position` for many targets at once: ``targets`` (N, 3) base frame, one ``rotation`` (3x3,
        default :data:`DEFAULT_TOOL_ROTATION`) or one per target (N, 3, 3); ``q0s`` (N, nq) or (nq,) warm starts
        (default ``q_home``). Returns ``(Q (N, nq), ok (N,) bool)``; failed rows hold the last iterate from their
        warm start (the warm start itself for targets rejected by the reach test).

        The damped least-squares iteration runs vectorized over every unconverged target (NumPy FK and
        Jacobians). Targets that fail from their warm start are retried once from the solution of the nearest
        solved target, then from random seeds drawn from ``rng`` (default ``default_rng(0)``),
        ``seeds_per_round`` seeds per target at a time, ``n_restarts`` seeds in all. Targets outside the
        arm's reach shell (see ``_certainly_unreachable``) fail without iterating.
        """
        P = np.asarray(targets, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 3 or not np.all(np.isfinite(P)):
            raise BrrtInputError(f"targets: expected a finite (N, 3) array, got shape {P.shape}")
        n = len(P)
        if rotation is None:
            Rb = np.broadcast_to(DEFAULT_TOOL_ROTATION, (n, 3, 3))
        else:
            r = np.asarray(rotation, dtype=np.float64)
            if r.shape == (3, 3):
                Rb = np.broadcast_to(self._check_rotation(r), (n, 3, 3))
            elif r.shape == (n, 3, 3) and np.all(np.isfinite(r)):
                Rb = r
            else:
                raise BrrtInputError(f"rotation: expected (3, 3) or ({n}, 3, 3), got {r.shape}")
        if q0s is None:
            Q0 = np.broadcast_to(self.q_home, (n, self.nq)).copy()
        else:
            q0 = np.asarray(q0s, dtype=np.float64)
            if q0.shape == (self.nq,):
                q0 = np.broadcast_to(q0, (n, self.nq))
            Q0 = np.clip(self._check_Q(q0, "q0s"), self.q_lower, self.q_upper).copy()
            if len(Q0) != n:
                raise BrrtInputError(f"q0s: expected {n} rows, got {len(Q0)}")
        rng = np.random.default_rng(0) if rng is None else rng
        Pw, Rw = self._targets_to_world(P, Rb)

        Q = Q0
        ok = np.zeros(n, dtype=bool)
        todo = np.flatnonzero(~self._certainly_unreachable(Pw, Rw))

        def attempt(rows: np.ndarray, seeds: np.ndarray, keep_failed: bool = False) -> None:
            """Run DLS for (target row, seed) pairs; keep the first collision-free solution per target."""
            q_sol, conv = self._dls_batch(seeds, Pw[rows], Rw[rows], tol, rot_tol, max_iter, damping)
            good = np.flatnonzero(conv)
            if len(good):
                good = good[~self.self_collision_batch(q_sol[good])]
            targets, first = np.unique(rows[good], return_index=True)
            Q[targets] = q_sol[good[first]]
            ok[targets] = True
            if keep_failed:  # the warm-start round: failed targets keep their last iterate
                failed = np.setdiff1d(rows, targets)
                Q[failed] = q_sol[np.searchsorted(rows, failed)]

        if len(todo):
            attempt(todo, Q[todo], keep_failed=True)
        todo = todo[~ok[todo]]
        restarts_left = n_restarts
        if len(todo) and restarts_left > 0 and np.any(ok):
            # Seed from the solution of the nearest solved target (neighbouring targets in a sweep usually
            # share an IK branch), before falling back to random seeds.
            solved = np.flatnonzero(ok)
            from scipy.spatial import cKDTree  # lazy: scipy.spatial costs ~0.6 s at start-up

            _, nearest = cKDTree(Pw[solved]).query(Pw[todo])
            attempt(todo, Q[solved[nearest]])
            todo = todo[~ok[todo]]
            restarts_left -= 1
        while len(todo) and restarts_left > 0:
            # Several random seeds per target in one vectorized round.
            k = min(seeds_per_round, restarts_left)
            rows = np.repeat(todo, k)
            attempt(rows, self._random_q(rng, len(rows)))
            todo = todo[~ok[todo]]
            restarts_left -= k
        return Q, ok

    def _dls_batch(self, Q, P, R, tol, rot_tol, max_iter, damping) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized damped least squares. Returns (final Q, converged mask) for the given rows."""
        Q = Q.copy()
        n = len(Q)
        conv = np.zeros(n, dtype=bool)
        active = np.arange(n)
        prev = np.full(n, np.inf)
        stall = np.zeros(n, dtype=np.int64)
        lam = damping * np.eye(6)
        for it in range(max_iter + 1):
            if len(active) == 0:
                break
            q = Q[active]
            p, Rc, axes, origins = self._fk_chain(q)
            ep = P[active] - p
            er = _log3_batch(R[active] @ Rc.transpose(0, 2, 1))
            np_, nr = np.linalg.norm(ep, axis=1), np.linalg.norm(er, axis=1)
            done = (np_ < 0.1 * tol) & (nr < 0.1 * rot_tol)
            e = np_ + nr
            st = np.where(e > 0.99 * prev[active], stall[active] + 1, 0)
            stall[active] = st
            prev[active] = np.minimum(prev[active], e)
            conv[active[done]] = True
            keep = ~done & (st < 6)
            # Loose convergence for rows that stop by stalling or at the iteration limit.
            loose = (np_ < tol) & (nr < rot_tol)
            conv[active[~keep & loose]] = True
            if it == max_iter:
                conv[active[keep & loose]] = True
                break
            active, q, ep, er = active[keep], q[keep], ep[keep], er[keep]
            if len(active) == 0:
                break
            J = self._jacobian_chain(p[keep], axes[keep], origins[keep])
            err = np.concatenate([ep, er], axis=1)
            Jt = J.transpose(0, 2, 1)
            x = np.linalg.solve(J @ Jt + lam, err[:, :, None])
            dq = (Jt @ x)[:, :, 0]
            nrm = np.linalg.norm(dq, axis=1, keepdims=True)
            dq *= np.minimum(1.0, 0.5 / np.maximum(nrm, 1e-300))
            Q[active] = np.clip(q + dq, self.q_lower, self.q_upper)
        return Q, conv

    # ------------------------------------------------------------------ misc

    def __repr__(self) -> str:
        return f"RobotModel({self.name!r}, nq={self.nq}, tool_frame={self.tool_frame!r})"

    def __reduce__(self):
        from brrt.robots.catalog import load_robot

        return (load_robot, (self.source,))
