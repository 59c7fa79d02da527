"""Small hand-made scenes for the planning tests (metres, base frame); imported by conftest and tests."""

from __future__ import annotations

import numpy as np
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Sphere
from brrt.planning.problem import BoxDomain

TOOL_R = 0.02
HOLE_CENTRE = (0.0, 0.2, 0.1)


def wall_with_hole(hole: float = 0.1, t: float = 0.02, ext: float = 0.5) -> Scene:
    """A wall x in [-t/2, t/2] spanning the whole domain in y, z, with a square hole at HOLE_CENTRE."""
    _, cy, cz = HOLE_CENTRE
    h = hole / 2
    obs = []

    def box(name: str, y0: float, y1: float, z0: float, z1: float) -> None:
        obs.append(Obstacle(name, Box((t, y1 - y0, z1 - z0)), Pose((0.0, (y0 + y1) / 2, (z0 + z1) / 2))))

    box("bottom", -ext, ext, -ext, cz - h)
    box("top", -ext, ext, cz + h, ext)
    box("left", -ext, cy - h, cz - h, cz + h)
    box("right", cy + h, ext, cz - h, cz + h)
    return Scene(tuple(obs), name="wall_with_hole")


def box_with_slot() -> Scene:
    """Two slabs leaving a horizontal slot at z = 0 (8 cm high), plus a rotated box and a cylinder in the way."""
    q = (0.0, 0.0, float(np.sin(np.pi / 8)), float(np.cos(np.pi / 8)))
    return Scene(
        (
            Obstacle("lower", Box((0.1, 1.0, 0.46)), Pose((0.0, 0.0, -0.27))),
            Obstacle("upper", Box((0.1, 1.0, 0.46)), Pose((0.0, 0.0, 0.27))),
            Obstacle("rotated", Box((0.1, 0.2, 0.3)), Pose((-0.25, 0.1, 0.0), q)),
            Obstacle("post", Cylinder(0.05, 0.6), Pose((0.25, -0.1, 0.0))),
        ),
        name="box_with_slot",
    )


def tetra(scale: float = 0.2) -> Mesh:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float) * scale
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return Mesh(v, f)


def mixed_primitives() -> Scene:
    """One of each shape type (a capsule tilted 45 degrees, a mesh tetrahedron)."""
    qx = (float(np.sin(np.pi / 8)), 0.0, 0.0, float(np.cos(np.pi / 8)))
    return Scene(
        (
            Obstacle("ball", Sphere(0.12), Pose((0.0, 0.0, 0.0))),
            Obstacle("pillar", Cylinder(0.06, 0.8), Pose((-0.2, 0.2, 0.0))),
            Obstacle("rod", Capsule(0.04, 0.5), Pose((0.2, -0.15, 0.05), qx)),
            Obstacle("tet", tetra(), Pose((0.15, 0.15, -0.2))),
            Obstacle("crate", Box((0.15, 0.15, 0.15)), Pose((-0.2, -0.2, -0.2), qx)),
        ),
        name="mixed",
    )


DOMAIN = BoxDomain([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5])


SCENES_AND_PROBLEMS = [
    ("wall_with_hole", wall_with_hole, ([-0.4, -0.3, -0.2], [0.4, -0.3, -0.2])),
    ("box_with_slot", box_with_slot, ([-0.4, 0.0, 0.3], [0.4, 0.0, -0.3])),
    ("mixed", mixed_primitives, ([-0.4, 0.0, 0.0], [0.4, 0.0, 0.0])),
]
