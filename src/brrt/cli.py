"""``brrt``: the library for one scene at a time.

    brrt sense SCENE --out DIR [--seed N] [--robot NAME]

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback, no partial output), 3 no plan found.
Heavy libraries (open3d, pinocchio, torch) are imported inside the subcommands, so ``brrt --help`` and the
planning path start fast.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Callable, Sequence

from brrt.errors import BrrtInputError

EXIT_OK, EXIT_BAD_INPUT, EXIT_NO_PLAN = 0, 2, 3


def parse_point(text: str, what: str = "point") -> tuple[float, float, float]:
    """``"x,y,z"`` -> three finite floats."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise BrrtInputError(f"{what}: expected X,Y,Z numbers, got {text!r}") from None
    if len(values) != 3:
        raise BrrtInputError(f"{what}: expected 3 comma-separated numbers, got {len(values)} in {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise BrrtInputError(f"{what}: non-finite value in {text!r}")
    return values  # type: ignore[return-value]


def parse_number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BrrtInputError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise BrrtInputError(f"{what}: non-finite value {text!r}")
    return value


def _robot_sections(robot_name: str):
    """Typed robot-dependent settings for the CLI: the catalog's defaults (as in conf/robot/)."""
    from brrt.config import from_mapping
    from brrt.robots.catalog import load_robot
    from brrt.settings import (
        GridSettings,
        OctreeSettings,
        PreprocessSettings,
        RobotSettings,
        SensorSettings,
        robot_defaults,
    )

    robot = load_robot(robot_name)
    sections = robot_defaults(robot_name, reach=robot.reach_radius())
    return (
        robot,
        from_mapping(RobotSettings, sections["robot"], "robot"),
        from_mapping(SensorSettings, sections["sensor"], "sensor"),
        PreprocessSettings(),
        from_mapping(GridSettings, sections["grid"], "grid"),
        from_mapping(OctreeSettings, sections["octree"], "octree"),
    )


def cmd_sense(args: argparse.Namespace) -> int:
    import numpy as np

    from brrt.atomic import atomic_directory
    from brrt.geometry.scene_io import load_scene
    from brrt.sensing.sense import sense_scene, write_sensed

    import dataclasses

    from brrt.sensing.sense import facing_yaw_deg, grid_spec

    scene = load_scene(args.scene)
    robot, rs, sensor, pre, grid, octree = _robot_sections(args.robot)
    if args.camera_yaw == "auto":
        yaw = facing_yaw_deg(scene, grid_spec(grid))
    else:
        yaw = float(parse_number(args.camera_yaw, "--camera-yaw"))
    sensor = dataclasses.replace(sensor, yaw_deg=yaw)
    sensed = sense_scene(scene, robot, robot.q_home, sensor, pre, grid, octree, np.random.default_rng(args.seed))
    out = Path(args.out)
    with atomic_directory(out) as tmp:
        write_sensed(sensed, tmp)
    m = sensed.self_filter
    print(
        f"{out}: {len(sensed.points)} points (camera yaw {yaw:.0f} deg), grid {list(sensed.grid.shape)} "
        f"(occupied {float((sensed.grid > 0).mean()):.1%}); robot removal "
        f"kinematic P={m['kinematic']['precision']:.3f} R={m['kinematic']['recall']:.3f}, "
        f"colour P={m['colour']['precision']:.3f} R={m['colour']['recall']:.3f}"
    )
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="brrt", description="Bottleneck-guided RRT* for manipulators in clutter.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sense", help="simulate the RGB-D camera on a scene: cloud, 32³ grid, OctoMap")
    p.add_argument("scene", help="scene file: brrt .json or MoveIt planning-scene .yaml")
    p.add_argument("--out", required=True, help="output directory (cloud.ply, grid.npy, grid.json, octree.bt)")
    p.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--robot", default="ur5", help="ur5 | abb_irb1410 | a URDF path (default ur5)")
    p.add_argument("--camera-yaw", default="auto", metavar="DEG|auto",
                   help="camera heading about the base z axis; auto (default) faces the scene's obstacles")
    p.set_defaults(func=cmd_sense)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except BrrtInputError as exc:
        print(f"brrt {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"brrt {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
