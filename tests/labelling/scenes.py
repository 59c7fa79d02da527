"""Hand-made scenes for the labelling tests (metres, base frame)."""

from __future__ import annotations

from brrt.geometry.scene import Box, Obstacle, Pose, Scene

WORKSPACE = [[0.2, -0.4, 0.0], [0.8, 0.4, 0.6]]
WALL_X = 0.5
HOLE_CENTRE = (WALL_X, 0.0, 0.3)
HOLE = 0.16  # square hole side, m
TOOL_R = 0.05


def wall_with_hole(name: str = "wall", hole: float = HOLE, t: float = 0.02, metadata: dict | None = None) -> Scene:
    """A wall at x = WALL_X across the workspace with a square hole of side ``hole`` at HOLE_CENTRE."""
    _, cy, cz = HOLE_CENTRE
    h = hole / 2
    (_, y0, z0), (_, y1, z1) = WORKSPACE
    y0, y1, z0, z1 = y0 - 0.3, y1 + 0.3, z0 - 0.3, z1 + 0.3  # beyond the domain: no way round
    obs = []

    def box(nm: str, ya: float, yb: float, za: float, zb: float) -> None:
        obs.append(Obstacle(nm, Box((t, yb - ya, zb - za)), Pose((WALL_X, (ya + yb) / 2, (za + zb) / 2))))

    box("bottom", y0, y1, z0, cz - h)
    box("top", y0, y1, cz + h, z1)
    box("left", y0, cy - h, cz - h, cz + h)
    box("right", cy + h, y1, cz - h, cz + h)
    md = {"family": "narrow_circular", "workspace": WORKSPACE, "passages": [list(HOLE_CENTRE)], "tool_radius": TOOL_R}
    return Scene(tuple(obs), name=name, metadata={**md, **(metadata or {})})


def cage(centre: tuple[float, float, float], inner: float = 0.14, t: float = 0.02) -> list[Obstacle]:
    """Six boxes enclosing a free cube of side ``inner`` round ``centre`` (a goal there is unreachable)."""
    cx, cy, cz = centre
    o = inner / 2 + t / 2
    full = inner + 2 * t
    out = []
    for axis in range(3):
        for sgn in (-1, 1):
            size = [full, full, full]
            size[axis] = t
            pos = [cx, cy, cz]
            pos[axis] += sgn * o
            out.append(Obstacle(f"cage{axis}{'pm'[sgn > 0]}", Box(tuple(size)), Pose(tuple(pos))))
    return out
