"""``brrt``: the library for one scene at a time.

    brrt sense SCENE --out DIR [--seed N] [--robot NAME] [--camera-yaw DEG|auto] [--single-camera]
              [--unknown free|occupied]
    brrt plan SCENE --start X,Y,Z --goal X,Y,Z [--planner rrt_star|b_rrt_star] [--bottlenecks "X,Y,Z;..."]
              [--project-radius R] [--seed N] [--time-limit S] [--max-iterations N] [--step D] [--tool-radius R]
              [--world geometry|sensed] [--sensed-margin M|auto] [--single-camera] [--unknown free|occupied]
              [--camera-yaw DEG|auto] [--robot NAME] [--reach-map PATH] [--mcap FILE] [--rrd FILE] [--model CKPT]
              --out result.json
    brrt predict SCENE --start X,Y,Z --goal X,Y,Z --model CKPT [--seed N] [--robot NAME] [--camera-yaw DEG|auto]
              --out bottlenecks.json

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback, no partial output; a file that cannot be read
or written too), 3 no plan found.
A coordinate list that starts with a minus sign may follow its option directly (``--start -0.2,0.1,0.3``).
Heavy libraries (open3d, pinocchio, torch) are imported inside the subcommands, so ``brrt --help`` and the
planning path start fast.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from brrt.errors import BrrtInputError

EXIT_OK, EXIT_BAD_INPUT, EXIT_NO_PLAN = 0, 2, 3

#: The largest ``--max-iterations`` (a budget no search reaches; the C search counts in 64-bit integers)
MAX_ITERATIONS = 10**15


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


# options whose value is a comma-separated coordinate list, which argparse would take for an option when it starts
# with a minus sign ("-0.2,0.1,0.3" is not one of the negative numbers it knows)
_COORDINATE_OPTIONS = ("--start", "--goal", "--bottlenecks")


def _join_negative_coordinates(argv: Sequence[str]) -> list[str]:
    """``--start -0.2,0.1,0.3`` -> ``--start=-0.2,0.1,0.3``, for the coordinate options only."""
    out, args = [], list(argv)
    i = 0
    while i < len(args):
        a = args[i]
        nxt = args[i + 1] if i + 1 < len(args) else None
        if a in _COORDINATE_OPTIONS and nxt is not None and nxt[:1] == "-" and nxt[1:2] in tuple("0123456789."):
            out.append(f"{a}={nxt}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in one line (exit 2), as the subcommands' own: the usage is one ``--help`` away.
    Options are spelled whole (no ``--star`` for ``--start``): the negative-coordinate join knows whole names only."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # type: ignore[override]
        # "argument --seed: ..." as the CLI's own checks say it: "--seed: ..."
        message = re.sub(r"^argument (-[-\w]+(?:/-[-\w]+)*): ", r"\1: ", message)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _integer(text: str) -> int:
    """An argparse ``type``: an integer, written as one (``20000``) or as a float of integral value (``2e4``)."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not (math.isfinite(value) and value == int(value)):
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(value)


def parse_yaw(text: str) -> float | None:
    """``--camera-yaw``: ``auto`` (None: face the scene's obstacles) or a heading in degrees within one turn either
    way (a larger number is a typo more likely than a heading)."""
    if text == "auto":
        return None
    yaw = parse_number(text, "--camera-yaw")
    if not -360.0 <= yaw <= 360.0:
        raise BrrtInputError(f"--camera-yaw: a heading in degrees from -360 to 360, or auto; got {text!r}")
    return yaw


def _check_seed(seed: int) -> None:
    if seed < 0:
        raise BrrtInputError(f"--seed: must be >= 0, got {seed}")


def _check_parent(flag: str, out: Path) -> None:
    """The folder ``out`` goes in exists or can be made, and can be written: checked before any work."""
    folder = Path(os.path.realpath(out)).parent
    existing = folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise BrrtInputError(f"{flag} {out}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise BrrtInputError(f"{flag} {out}: cannot write in {existing} (permission denied)")


def _check_out_file(out: Path, flag: str = "--out", what: str = "the JSON file") -> None:
    """An output file to write: not an existing folder, device, FIFO or socket (a symbolic link is written through,
    to its target), in a folder that exists or can be made and can be written."""
    from brrt.atomic import file_target

    if out.is_dir():
        raise BrrtInputError(f"{flag} {out}: is a folder; give the name of {what} to write")
    try:
        file_target(out)  # the writer's own test
    except OSError as exc:
        raise BrrtInputError(f"{flag} {out}: {exc.strerror}; give the name of {what} to write") from None
    _check_parent(flag, out)


def _check_sense_out(out: Path) -> None:
    """``brrt sense --out``: a new folder, an empty one, or one an earlier ``brrt sense`` wrote. The folder is
    replaced whole, so one that holds anything else is refused rather than emptied."""
    from brrt.sensing.sense import SENSED_FILES

    if out.exists() and not out.is_dir():
        raise BrrtInputError(f"--out {out}: exists and is not a folder")
    _check_parent("--out", out)
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in SENSED_FILES)
        if foreign:
            more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
            raise BrrtInputError(f"--out {out}: the folder holds other files ({', '.join(foreign[:3])}{more}), which "
                                 "writing the sensed scene would delete; give a new or empty folder")  # fmt: skip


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
        model_defaults,
    )

    robot = load_robot(robot_name)
    sections = model_defaults(robot)
    return (
        robot,
        from_mapping(RobotSettings, sections["robot"], "robot"),
        from_mapping(SensorSettings, sections["sensor"], "sensor"),
        PreprocessSettings(),
        from_mapping(GridSettings, sections["grid"], "grid"),
        from_mapping(OctreeSettings, sections["octree"], "octree"),
    )


def _sense(args: argparse.Namespace, scene: Any, robot: Any, rs: Any, sensor: Any, pre: Any, grid: Any, octree: Any,
           yaw: float) -> tuple[Any, Any]:  # fmt: skip
    """Sense ``scene`` as the options ask (the rig turned to ``yaw``, ``--single-camera``, ``--unknown``) with the
    robot in its sensing configuration (``robot.home``, else the catalog's home). Returns ``(sensed, octree)``."""
    import dataclasses

    import numpy as np

    from brrt.sensing.sense import sense_scene

    sensor = dataclasses.replace(sensor, yaw_deg=yaw)
    if args.single_camera:
        sensor = dataclasses.replace(sensor, extra_views=())
    if args.unknown is not None:
        octree = dataclasses.replace(octree, unknown=args.unknown)
    q_sense = robot.q_home if rs.home is None else np.asarray(rs.home, dtype=float)
    return sense_scene(scene, robot, q_sense, sensor, pre, grid, octree, np.random.default_rng(args.seed)), octree


def cmd_sense(args: argparse.Namespace) -> int:
    from brrt.atomic import atomic_directory
    from brrt.geometry.scene_io import load_scene
    from brrt.sensing.sense import facing_yaw_deg, grid_spec, write_sensed

    _check_seed(args.seed)
    out = Path(args.out).absolute()  # absolute: "." has no name to put the temporary folder beside
    _check_sense_out(out)
    yaw = parse_yaw(args.camera_yaw)
    scene = load_scene(args.scene)
    robot, rs, sensor, pre, grid, octree = _robot_sections(args.robot)
    if yaw is None:
        yaw = facing_yaw_deg(scene, grid_spec(grid))
    sensed, _ = _sense(args, scene, robot, rs, sensor, pre, grid, octree, yaw)
    with atomic_directory(out) as tmp:
        write_sensed(sensed, tmp)
    m = sensed.self_filter
    print(
        f"{args.out}: {len(sensed.points)} points from {len(sensed.sensor_origins)} camera"
        f"{'s' if len(sensed.sensor_origins) != 1 else ''} (rig yaw {yaw:.0f} deg), grid {list(sensed.grid.shape)} "
        f"(occupied {float((sensed.grid > 0).mean()):.1%}); robot removal "
        f"kinematic P={m['kinematic']['precision']:.3f} R={m['kinematic']['recall']:.3f}, "
        f"colour P={m['colour']['precision']:.3f} R={m['colour']['recall']:.3f}"
    )
    return EXIT_OK


def _check_in_box(box: Any, robot: Any, start: Any, goal: Any) -> None:
    """The start and goal inside ``box``, ``robot``'s workspace box (``plan_scene``'s default domain), named by their
    options; the failing coordinate and bound are given unrounded (:meth:`BoxDomain.outside_reason`), so the message
    cannot look like a point inside."""
    import numpy as np

    for name, point in (("--start", start), ("--goal", goal)):
        why = box.outside_reason(point)
        if why is not None:
            raise BrrtInputError(
                f"{name} {np.asarray(point, dtype=np.float64).tolist()} is outside the workspace box of robot "
                f"{robot.name!r}: {why}; the box bounds the robot's reach sphere above its mounting plane, z >= 0, "
                "and is the default sampling domain")  # fmt: skip


def _warn_long_step(box: Any, robot: Any, step: float) -> None:
    """A warning on stderr when ``--step`` is longer than ``box``, ``robot``'s workspace box, is across (a reach map
    lies inside it): the plan still runs, but every extension then reaches its sample, which is rarely what was
    meant (a step in cm given as m, say)."""
    import numpy as np

    from brrt.planning.settings import RRTStarSettings

    diagonal = float(np.linalg.norm(box.hi - box.lo))
    if step > diagonal:
        print(f"brrt plan: warning: --step {step:g} m is longer than the workspace box of robot {robot.name!r} is "
              f"across ({diagonal:.2f} m): every extension goes straight to its sample, and every new vertex tries "
              f"the goal (the goal tolerance is the step; the default step is {RRTStarSettings().step:g} m)",
              file=sys.stderr)  # fmt: skip


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan one query; the geometry-world path imports neither open3d nor torch (the sensing chain only when
    ``--world sensed`` is asked for on a scene file, a point cloud only through its reader)."""
    from brrt.atomic import atomic_write_json
    from brrt.planning.pipeline import (
        PLANNERS,
        default_sensed_margin,
        geometry_world,
        parse_bottlenecks,
        plan_scene,
        sensed_world,
        workspace_domain,
    )

    # Cheap checks first, before any file or robot is loaded.
    scene_path = Path(args.scene)
    start = parse_point(args.start, "--start")
    goal = parse_point(args.goal, "--goal")
    _check_seed(args.seed)
    _check_out_file(Path(args.out))
    if args.planner not in PLANNERS:
        raise BrrtInputError(f"--planner: unknown planner {args.planner!r} (expected one of {', '.join(PLANNERS)})")
    bottlenecks = parse_bottlenecks(args.bottlenecks, "--bottlenecks") if args.bottlenecks is not None else None
    if bottlenecks is not None and args.planner != "b_rrt_star":
        raise BrrtInputError(f"--bottlenecks: only b_rrt_star samples bottleneck points (got --planner {args.planner})")
    model_path = Path(args.model) if args.model is not None else None
    if model_path is not None:
        if bottlenecks is not None:
            raise BrrtInputError("--model and --bottlenecks: give one (--bottlenecks plans with the points given, "
                                 "--model predicts them for the scene)")  # fmt: skip
        if args.planner != "b_rrt_star":
            raise BrrtInputError(f"--model: only b_rrt_star uses predicted bottlenecks (got --planner {args.planner})")
        if not model_path.is_file():
            raise BrrtInputError(f"{model_path}: checkpoint file not found (--model)")
    if args.planner == "b_rrt_star" and bottlenecks is None and model_path is None:
        raise BrrtInputError("--bottlenecks: b_rrt_star needs bottleneck points (--bottlenecks \"X,Y,Z;X,Y,Z;...\" "
                             "or --model CKPT to predict them)")  # fmt: skip
    use_model = model_path is not None and bottlenecks is None
    time_limit = parse_number(args.time_limit, "--time-limit")
    step = parse_number(args.step, "--step")
    for name, value in (("--time-limit", time_limit), ("--step", step)):
        if value <= 0:
            raise BrrtInputError(f"{name}: must be positive, got {value:g}")
    project = parse_number(args.project_radius, "--project-radius")
    if project < 0:
        raise BrrtInputError(f"--project-radius: must be >= 0, got {project:g}")
    if project > 0 and args.planner != "b_rrt_star":
        raise BrrtInputError(f"--project-radius: only b_rrt_star moves bottleneck points "
                             f"(got --planner {args.planner})")  # fmt: skip
    if args.max_iterations is not None and not 1 <= args.max_iterations <= MAX_ITERATIONS:
        raise BrrtInputError(f"--max-iterations: must be from 1 to {MAX_ITERATIONS:.0e}, got {args.max_iterations}")
    radius = None
    if args.tool_radius is not None:
        radius = parse_number(args.tool_radius, "--tool-radius")
        if radius <= 0:
            raise BrrtInputError(f"--tool-radius: must be positive, got {radius:g}")
    yaw = parse_yaw(args.camera_yaw)
    margin = None  # None: default_sensed_margin(resolution)
    if args.sensed_margin != "auto":
        margin = parse_number(args.sensed_margin, "--sensed-margin")
        if margin < 0:
            raise BrrtInputError(f"--sensed-margin: must be >= 0 or auto, got {margin:g}")
    suffix = scene_path.suffix.lower()
    cloud = suffix in (".ply", ".pcd")
    if not cloud and suffix not in (".json", ".yaml", ".yml"):
        raise BrrtInputError(f"{scene_path}: unknown file type {scene_path.suffix!r} (expected a scene .json/.yaml "
                             "or a point cloud .ply/.pcd)")  # fmt: skip
    kind = args.world or ("sensed" if cloud else "geometry")
    if cloud and kind == "geometry":
        raise BrrtInputError(f"--world geometry: {scene_path} is a point cloud, which is a sensed world")
    if kind == "geometry" and margin is not None:  # 0 too: an explicit margin asks for a sensed world
        raise BrrtInputError("--sensed-margin: the safety margin applies to a sensed world only "
                             "(the geometry is exact)")
    if kind == "geometry" and args.single_camera:
        raise BrrtInputError("--single-camera: only a sensed world is sensed with cameras")
    if args.unknown == "free" and kind == "geometry":
        raise BrrtInputError("--unknown free: only a sensed world has unseen space (the geometry is exact)")
    if args.unknown == "occupied" and kind == "geometry":
        raise BrrtInputError("--unknown occupied: only a sensed world has unseen space (the geometry is exact)")
    if args.unknown is not None and cloud:
        raise BrrtInputError(f"--unknown {args.unknown}: a point cloud is planned against its own points; it has no "
                             "depth images to tell seen-empty space from unseen space")  # fmt: skip
    if yaw is not None and (cloud or (kind == "geometry" and not use_model)):
        raise BrrtInputError("--camera-yaw: only a scene file that is sensed has cameras to turn (--world sensed, or "
                             "--model's grid)")  # fmt: skip
    if args.single_camera and cloud:
        raise BrrtInputError("--single-camera: a point cloud is planned as it is, not sensed with cameras")
    if use_model and cloud:
        raise BrrtInputError(f"--model: predicting needs a scene file to sense (got the point cloud {scene_path}); "
                             "pass --bottlenecks instead")  # fmt: skip
    if scene_path.is_dir():
        raise BrrtInputError(f"{scene_path}: is a folder, not a scene file")
    if not scene_path.is_file():
        raise BrrtInputError(f"{scene_path}: file does not exist")
    out = Path(args.out)
    _check_log_paths(args)

    domain = None
    if args.reach_map is not None:
        try:
            from brrt.reachability.reach_map import load_reach_map
        except ImportError:
            raise BrrtInputError("--reach-map: reach maps are not available in this installation "
                                 "(brrt.reachability.reach_map is missing)") from None  # fmt: skip
        domain = load_reach_map(args.reach_map)

    from brrt.robots.catalog import load_robot
    from brrt.settings import default_tool_radius, model_defaults

    robot = load_robot(args.robot)
    if domain is not None and domain.robot != robot.name:  # plan_scene refuses it too; here with the options' names
        raise BrrtInputError(f"--reach-map: {args.reach_map} is a reach map of robot {domain.robot!r}, but this plan "
                             f"is for --robot {args.robot} (make one with the reachability stage for that robot)")
    box = workspace_domain(robot)
    if domain is None:  # plan_scene refuses an endpoint outside the default box too; here before torch and sensing
        _check_in_box(box, robot, start, goal)
    _warn_long_step(box, robot, step)
    predictor = None
    if use_model:  # torch only here, and only when a model is asked for
        from brrt.learning.predict import load_predictor, robot_grid

        predictor = load_predictor(model_path)
        # the network knows the scene inside its grid only: the start and goal are checked before sensing
        query = predictor.check_query(start, goal, ("--start", "--goal"))
        predictor.check_spec(robot_grid(robot)[1])  # a checkpoint of another robot's grid: before sensing too
    if radius is None:
        radius = default_tool_radius(robot)
    sensed = None
    if cloud:
        from brrt.geometry.scene_io import read_point_cloud

        points, _ = read_point_cloud(scene_path)
        res = float(model_defaults(robot)["octree"]["resolution"])
        world = sensed_world(points, res, source=str(scene_path),
                             margin=default_sensed_margin(res) if margin is None else margin)  # fmt: skip
    else:
        from brrt.geometry.scene_io import load_scene

        scene = load_scene(scene_path)
        if kind == "geometry":
            world = geometry_world(scene, source=str(scene_path))
        else:
            from brrt.sensing.sense import facing_yaw_deg, grid_spec

            _, rs, sensor, pre, grid, octree = _robot_sections(args.robot)
            sensed, octree = _sense(args, scene, robot, rs, sensor, pre, grid, octree,
                                    facing_yaw_deg(scene, grid_spec(grid)) if yaw is None else yaw)  # fmt: skip
            world = sensed_world(sensed.points, octree.resolution, scene=scene, source=str(scene_path),
                                 octree=sensed.octree,
                                 margin=(default_sensed_margin(octree.resolution) if margin is None
                                         else margin))  # fmt: skip

    if predictor is not None:
        from brrt.learning.predict import sense_grid

        if sensed is not None:
            grid_values, spec = sensed.grid, sensed.spec
        else:
            grid_values, spec = sense_grid(scene, robot=robot, seed=args.seed, camera_yaw=yaw)
        bottlenecks = predictor.predict_on(grid_values, spec, *query, ("--start", "--goal"))

    want_logs = args.mcap is not None or args.rrd is not None
    result = plan_scene(
        world, start, goal, planner=args.planner, bottlenecks=bottlenecks, seed=args.seed, time_limit=time_limit,
        step=step, tool_radius=radius, robot=robot, domain=domain, keep_tree=want_logs,
        settings=None if args.max_iterations is None else {"max_iterations": args.max_iterations},
        sampler_settings={"project_radius": project} if args.planner == "b_rrt_star" else None,
        names=("--start", "--goal"),
    )  # fmt: skip
    tree = result.pop("tree", None)  # the search tree, for the logs only (not JSON)
    box = result["domain"]["type"] == "box"  # convex: the tree may leave it; the reach map's tree cannot
    for i, (blocked, point) in enumerate(zip(result["bottlenecks_blocked"], result["bottlenecks_given"])):
        if blocked:
            moved = result["bottlenecks_moved_m"][i]
            fate = (f"moved {moved:.3f} m to free space" if moved > 0 else "kept there: --project-radius 0"
                    if project == 0 else "kept there: no free space within --project-radius")  # fmt: skip
            print(f"brrt plan: warning: bottleneck {i + 1} {[round(v, 4) for v in point]} is inside an obstacle of "
                  f"the planner's map ({fate})", file=sys.stderr)  # fmt: skip
    for i, (outside, point) in enumerate(zip(result["bottlenecks_outside_domain"], result["bottlenecks_given"])):
        if outside:
            print(f"brrt plan: warning: bottleneck {i + 1} {[round(v, 4) for v in point]} is outside the sampling "
                  f"domain ({'the tree may leave the box to reach it' if box else 'the tree can only grow towards it'}"
                  ")", file=sys.stderr)  # fmt: skip
    if args.reach_map is not None:
        result["reach_map"] = str(args.reach_map)
    if predictor is not None:
        result["model"] = str(model_path)
    if want_logs:  # before the result, so that a failure leaves no result file behind
        logs = [Path(p) for p in (args.mcap, args.rrd) if p is not None]
        before = {p: _stamp(p) for p in logs}
        try:
            _write_plan_logs(args, result, robot, world, sensed, tree)
        except BaseException:
            for p in logs:  # nor a log written before the one that failed
                if _stamp(p) != before[p]:
                    p.unlink(missing_ok=True)
            raise
    atomic_write_json(out, result)
    if not result["solved"]:
        print(f"brrt plan: no path found ({result['message']}, {result['iterations']} iterations, "
              f"{_duration(result['planning_time_s'])}); wrote {out}", file=sys.stderr)  # fmt: skip
        return EXIT_NO_PLAN
    arm = result["arm_collision_free"]
    arm_text = {True: "arm collision-free", False: "ARM COLLIDES", None: "no joint path"}[arm]
    print(f"{out}: solved in {_duration(result['planning_time_s'])}, tree {result['tree_size']}, "
          f"length {result['path_length']:.3f} m, {len(result['waypoints'])} waypoints, {arm_text}")  # fmt: skip
    return EXIT_OK


def _stamp(path: Path) -> tuple[int, int] | None:
    """What tells a file this command wrote from the one that was there: its inode and change time."""
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_ctime_ns)


def _duration(seconds: float) -> str:
    """A planning time for people: milliseconds below a second (the C search often takes well under one)."""
    return f"{seconds * 1e3:.2f} ms" if seconds < 1 else f"{seconds:.2f} s"


def _check_outputs_not_inputs(outputs: dict[str, Any], inputs: dict[str, Any]) -> None:
    """No output file (flag -> path) is one of the inputs (name -> path; None: not given): writing it would destroy
    the scene, checkpoint or reach map it was computed from."""
    real_in = {name: Path(os.path.realpath(p)) for name, p in inputs.items() if p is not None}
    for flag, path in outputs.items():
        if path is None:
            continue
        same = next((name for name, p in real_in.items() if p == Path(os.path.realpath(path))), None)
        if same is not None:
            raise BrrtInputError(f"{flag} {path}: the same file as {same}, an input; give another file to write")


def _check_log_paths(args: argparse.Namespace) -> None:
    _check_outputs_not_inputs({"--out": args.out, "--mcap": args.mcap, "--rrd": args.rrd},
                              {"the scene": args.scene, "--model": args.model, "--reach-map": args.reach_map})
    names = {"--out": Path(os.path.realpath(args.out))}
    for flag, path, suffix in (("--mcap", args.mcap, ".mcap"), ("--rrd", args.rrd, ".rrd")):
        if path is None:
            continue
        if Path(path).suffix.lower() != suffix:
            raise BrrtInputError(f"{flag}: expected a {suffix} file name, got {path!r}")
        _check_out_file(Path(path), flag, f"the {suffix} file")
        real = Path(os.path.realpath(path))
        same = next((f for f, p in names.items() if p == real), None)
        if same is not None:
            raise BrrtInputError(f"{flag} {path}: the same file as {same}")
        names[flag] = real


def _write_plan_logs(args: argparse.Namespace, result: dict, robot, world, sensed, tree: dict | None) -> None:
    """``--mcap``/``--rrd``: the plan executed at 50 Hz within the joint velocity limits, logged like export_logs."""
    from brrt.logs.export import execute, run_log_from_result, write_logs

    t, Q = execute(result, robot, rate_hz=50.0)
    run = run_log_from_result(
        Path(args.out).stem, result, robot, t=t, Q=Q, scene=world.scene,
        tree_positions=None if tree is None else tree["positions"],
        tree_parents=None if tree is None else tree["parents"],
        cloud_points=world.points, cloud_colors=None if sensed is None else sensed.colors,
        grid=None if sensed is None else sensed.grid, grid_spec=None if sensed is None else sensed.spec,
        bottlenecks_predicted=result.get("bottlenecks") or None,
        metadata={"command": "brrt plan", "rate_hz": 50.0, "v_max": [float(v) for v in robot.v_max]},
    )  # fmt: skip
    rec = write_logs(run, robot, args.mcap, args.rrd, check=False)
    files = ", ".join(str(p) for p in (args.mcap, args.rrd) if p is not None)
    print(f"{files}: {rec['n_samples']} trajectory samples over {rec['duration_s']:.2f} s")


def cmd_predict(args: argparse.Namespace) -> int:
    """Sense the scene (the robot in its sensing configuration), run the fine-tuned network, write the points in
    metres (base frame)."""
    from brrt.atomic import atomic_write_json

    start = parse_point(args.start, "--start")
    goal = parse_point(args.goal, "--goal")
    _check_seed(args.seed)
    _check_out_file(Path(args.out))
    yaw = parse_yaw(args.camera_yaw)
    scene_path, model_path = Path(args.scene), Path(args.model)
    if scene_path.suffix.lower() not in (".json", ".yaml", ".yml"):  # before torch and the checkpoint load
        raise BrrtInputError(f"{scene_path}: unknown file type {scene_path.suffix!r} (expected a scene .json/.yaml; "
                             "the network senses the scene itself)")  # fmt: skip
    if scene_path.is_dir():
        raise BrrtInputError(f"{scene_path}: is a folder, not a scene file")
    if not scene_path.is_file():
        raise BrrtInputError(f"{scene_path}: file does not exist")
    if model_path.is_dir():
        raise BrrtInputError(f"{model_path}: is a folder, not a checkpoint file (--model)")
    if not model_path.is_file():
        raise BrrtInputError(f"{model_path}: checkpoint file not found (--model)")
    _check_outputs_not_inputs({"--out": args.out}, {"the scene": scene_path, "--model": model_path})

    from brrt.geometry.scene_io import load_scene
    from brrt.learning.predict import load_predictor, predict_scene

    names = ("--start", "--goal")  # the network knows the scene inside its grid only
    predictor = load_predictor(model_path)
    timings: dict[str, float] = {}  # predict_scene checks the start and goal before it senses the scene
    points = predict_scene(load_scene(scene_path), start, goal, predictor, robot=args.robot, seed=args.seed,
                           camera_yaw=yaw, names=names, timings=timings)  # fmt: skip
    dt = timings["inference_s"]
    out = Path(args.out)
    atomic_write_json(out, {
        "bottlenecks": [[round(float(v), 6) for v in p] for p in points],
        "start": list(start), "goal": list(goal), "scene": str(scene_path), "model": str(model_path),
        "frame": "robot base, metres",
    })  # fmt: skip
    print(f"{out}: {len(points)} bottleneck points predicted in {dt * 1000:.1f} ms")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="brrt", description="Bottleneck-guided RRT* for manipulators in clutter.")
    from brrt import __version__

    parser.add_argument("--version", action="version", version=f"brrt {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sense", help="simulate the RGB-D camera on a scene: cloud, 32³ grid, OctoMap")
    p.add_argument("scene", help="scene file: brrt .json or MoveIt planning-scene .yaml")
    p.add_argument("--out", required=True, help="output directory (cloud.ply, grid.npy, grid.json, octree.bt)")
    p.add_argument("--seed", type=_integer, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--robot", default="ur5", help="ur5 | abb_irb1410 | a URDF path (default ur5)")
    p.add_argument("--camera-yaw", default="auto", metavar="DEG|auto",
                   help="camera rig heading about the base z axis; auto (default) faces the scene's obstacles")
    p.add_argument("--single-camera", action="store_true",
                   help="sense with the paper's one camera only, not the fused rig of sensor.extra_views")
    p.add_argument("--unknown", default=None, choices=("free", "occupied"),
                   help="space no camera saw to be empty: occupied (the default, octree.unknown: added to octree.bt) "
                        "or free (the octree holds the cloud only, as in the paper)")  # fmt: skip
    p.set_defaults(func=cmd_sense, subparser=p)

    p = sub.add_parser("plan", help="plan a tool-sphere path (RRT* or b-RRT*), its joint trajectory and arm check")
    p.add_argument("scene", help="brrt scene .json or MoveIt .yaml (geometry world), or a point cloud .ply/.pcd "
                                 "(sensed world)")  # fmt: skip
    p.add_argument("--start", required=True, metavar="X,Y,Z", help="tool-sphere centre at the start (base frame, m)")
    p.add_argument("--goal", required=True, metavar="X,Y,Z", help="tool-sphere centre at the goal (base frame, m)")
    p.add_argument("--planner", default="rrt_star", metavar="rrt_star|b_rrt_star", help="default rrt_star")
    p.add_argument("--bottlenecks", default=None, metavar='"X,Y,Z;X,Y,Z;..."',
                   help="bottleneck points for b_rrt_star (required there unless --model predicts them)")
    p.add_argument("--project-radius", default="0", metavar="R",
                   help="b_rrt_star: move bottleneck points inside an obstacle to the nearest free point within R m "
                        "first (default 0: the points as given, the paper's algorithm)")  # fmt: skip
    p.add_argument("--seed", type=_integer, default=0,
                   help="planner seed, and sensor-noise seed for --world sensed and for --model's grid (default 0)")
    p.add_argument("--time-limit", default="10", metavar="S", help="search budget in seconds (default 10)")
    p.add_argument("--max-iterations", type=_integer, default=None, metavar="N",  # None: RRTStarSettings' default
                   help="sampling iterations budget (default 20000, the planner's); the search ends at whichever "
                        "budget binds first")  # fmt: skip
    p.add_argument("--step", default="0.05", metavar="D", help="RRT* extension step in m (default 0.05)")
    p.add_argument("--tool-radius", default=None, metavar="R", help="tool-sphere radius in m (default: the robot's)")
    p.add_argument("--world", default=None, choices=("geometry", "sensed"),
                   help="geometry (exact obstacles, default for scene files) or sensed (simulated camera -> "
                        "OctoMap; always for point clouds)")  # fmt: skip
    p.add_argument("--sensed-margin", default="auto", metavar="M|auto",
                   help="sensed world: plan with the tool sphere inflated by M m against the octree (auto, the "
                        "default: max(half an octree leaf, 1.5 depth-noise sigma), 1 cm for the UR5)")  # fmt: skip
    p.add_argument("--single-camera", action="store_true",
                   help="--world sensed on a scene file: sense with the paper's one camera only, not the fused rig")
    p.add_argument("--unknown", default=None, choices=("free", "occupied"),
                   help="--world sensed on a scene file: space no camera saw to be empty is occupied (the default: "
                        "the planner keeps to space the cameras have seen) or free (the paper's map)")  # fmt: skip
    p.add_argument("--camera-yaw", default="auto", metavar="DEG|auto",
                   help="--world sensed or --model on a scene file: the camera rig's heading about the base z axis, "
                        "as brrt sense and brrt predict take it; auto (default) faces the scene's obstacles")
    p.add_argument("--robot", default="ur5", help="ur5 | abb_irb1410 | a URDF path (default ur5)")
    p.add_argument("--reach-map", default=None, metavar="PATH", help="sample the reach map (.npz) instead of "
                                                                      "the workspace box")  # fmt: skip
    p.add_argument("--out", required=True, help="result JSON path (written atomically)")
    p.add_argument("--mcap", default=None, metavar="FILE", help="also write the run log as MCAP (Foxglove schemas)")
    p.add_argument("--rrd", default=None, metavar="FILE", help="also write the run log as a Rerun .rrd")
    p.add_argument("--model", default=None, metavar="CKPT",
                   help="fine-tuned checkpoint (data/finetune/model.pt): b_rrt_star samples the bottlenecks it "
                        "predicts for the sensed scene (when --bottlenecks is not given)")  # fmt: skip
    p.set_defaults(func=cmd_plan, subparser=p)

    p = sub.add_parser("predict", help="predict the bottleneck points of a query with a fine-tuned network")
    p.add_argument("scene",
                   help="scene file: brrt .json or MoveIt planning-scene .yaml (sensed with the robot in its sensing "
                        "configuration, robot.home)")
    p.add_argument("--start", required=True, metavar="X,Y,Z", help="tool-sphere centre at the start (base frame, m)")
    p.add_argument("--goal", required=True, metavar="X,Y,Z", help="tool-sphere centre at the goal (base frame, m)")
    p.add_argument("--model", required=True, metavar="CKPT", help="fine-tuned checkpoint (data/finetune/model.pt)")
    p.add_argument("--seed", type=_integer, default=0, help="sensor-noise seed (default 0)")
    p.add_argument("--robot", default="ur5", help="ur5 | abb_irb1410 | a URDF path (default ur5)")
    p.add_argument("--camera-yaw", default="auto", metavar="DEG|auto",
                   help="camera heading about the base z axis; auto (default) faces the scene's obstacles")
    p.add_argument("--out", required=True, help='output JSON {"bottlenecks": [[x,y,z], ...]} (written atomically)')
    p.set_defaults(func=cmd_predict, subparser=p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(_join_negative_coordinates(sys.argv[1:] if argv is None else argv))
    if extra:  # said by the subcommand's parser, as its other errors are: "brrt plan: error: ... brrt plan --help"
        getattr(args, "subparser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        for flag in ("out", "mcap", "rrd"):  # Path("") is ".", the current folder: name the option instead
            if getattr(args, flag, None) == "":
                raise BrrtInputError(f"--{flag}: empty; give the name of the file to write")
        return func(args)
    except BrrtInputError as exc:
        print(f"brrt {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file that could not be read or written, past the checks above (a full disk, /proc)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"brrt {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"brrt {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
