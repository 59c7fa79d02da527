"""A synthetic run on the real UR5: 60 samples at 50 Hz, 4 obstacles, a 500-point cloud, an 8^3 grid, a 30-node tree."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brrt.geometry.scene import Box, Capsule, Cylinder, Obstacle, Pose, Scene
from brrt.geometry.voxel_grid import GridSpec
from brrt.logs.run_log import RunLog

N_SAMPLES = 60
N_CLOUD = 500
N_TREE = 30


def make_run(robot, name: str = "demo/run 1") -> RunLog:
    rng = np.random.default_rng(7)
    q0 = np.asarray(robot.q_home)
    q1 = q0 + np.array([0.6, -0.3, 0.4, 0.2, -0.5, 0.8])
    t = np.arange(N_SAMPLES) / 50.0
    s = (t / t[-1])[:, None]
    Q = q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)
    scene = Scene(
        (
            Obstacle("table", Box((0.8, 0.8, 0.05)), Pose((0.5, 0.0, -0.05))),
            Obstacle("shelf", Box((0.2, 0.5, 0.3)), Pose((0.6, 0.3, 0.3), (0.0, 0.0, 0.3826834, 0.9238795))),
            Obstacle("post", Cylinder(0.05, 0.6), Pose((0.4, -0.3, 0.3))),
            Obstacle("bar", Capsule(0.03, 0.4), Pose((0.5, 0.0, 0.6), (0.7071068, 0.0, 0.0, 0.7071068))),
        ),
        name="tiny",
    )
    cloud = rng.uniform([0.2, -0.5, 0.0], [0.9, 0.5, 0.7], (N_CLOUD, 3))
    colors = rng.uniform(0.0, 1.0, (N_CLOUD, 3))
    spec = GridSpec((0.1, -0.5, -0.1), 0.05, (8, 8, 8))
    grid = rng.uniform(-1.0, 1.0, spec.shape).astype(np.float32)
    tree = rng.uniform([0.2, -0.4, 0.1], [0.8, 0.4, 0.7], (N_TREE, 3))
    parents = np.array([-1] + [int(rng.integers(0, i)) for i in range(1, N_TREE)])
    return RunLog(
        name=name,
        robot=robot.name,
        scene=scene,
        cloud_points=cloud,
        cloud_colors=colors,
        grid=grid,
        grid_spec=spec,
        tree_positions=tree,
        tree_parents=parents,
        path=tree[[0, 3, 7, 12]],
        path_smoothed=tree[[0, 7, 12]],
        bottlenecks_predicted=tree[:5],
        bottlenecks_expert=tree[5:8],
        t=t,
        Q=Q,
        start=tree[0],
        goal=tree[12],
        tool_radius=0.04,
        metadata={"planner": "b-rrt*", "seed": np.int64(3), "metrics": {"path_length": 1.25}},
    )


@pytest.fixture(scope="session")
def demo_run(ur5) -> RunLog:
    return make_run(ur5)


def rerun_cli() -> str:
    exe = Path(sys.executable).with_name("rerun")
    found = str(exe) if exe.exists() else shutil.which("rerun")
    if found is None:
        pytest.fail("the rerun CLI (from rerun-sdk, the 'logs' extras) is not installed")
    return found


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_cli(), *args], capture_output=True, text=True, timeout=120)
