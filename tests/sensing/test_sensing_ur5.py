"""End to end on the real robot model: the UR5 at its home configuration among a few boxes."""

import numpy as np
import pytest

from brrt.sensing.camera import CameraConfig, RGBDCamera
from brrt.sensing.preprocess import preprocess
from brrt.sensing.self_filter import colour_self_filter, kinematic_self_filter, removal_metrics

from brrt.geometry import meshing
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.robots import catalog


@pytest.fixture(scope="module")
def ur5_frame():
    robot = catalog.load_robot("ur5")
    links = robot.link_meshes(robot.q_home)
    scene = Scene(
        (
            Obstacle("floor", Box((2.0, 2.0, 0.05)), Pose((0.3, 0.0, -0.025))),
            Obstacle("crate", Box((0.2, 0.3, 0.3)), Pose((0.6, -0.4, 0.15))),
            Obstacle("shelf", Box((0.3, 0.1, 0.6)), Pose((-0.2, 0.55, 0.3))),
            Obstacle("block", Box((0.15, 0.15, 0.15)), Pose((0.55, 0.45, 0.075))),
        ),
        name="ur5_boxes",
    )
    cam = RGBDCamera(CameraConfig())
    raw = cam.capture(meshing.scene_meshes(scene), links, np.random.default_rng(11))
    cloud = preprocess(raw, (-1.0, -1.0, -0.1), (1.2, 1.0, 1.2), 0.01)
    return raw, cloud, links


def test_ur5_is_seen_and_both_filters_find_it(ur5_frame):
    raw, cloud, links = ur5_frame
    truth = cloud.labels == 1
    assert truth.sum() > 500  # the arm is in view
    assert len({raw.names[s] for s in np.unique(raw.segments[raw.labels == 1])}) >= 4  # several links seen
    by_colour = removal_metrics(colour_self_filter(cloud.points, cloud.colors), truth)
    by_kin = removal_metrics(kinematic_self_filter(cloud.points, links, padding=0.02), truth)
    for m in (by_colour, by_kin):
        assert m["precision"] > 0.9, m
        assert m["recall"] > 0.9, m
    # what remains after removing the robot is (almost) all scene
    kept = cloud.subset(~kinematic_self_filter(cloud.points, links, padding=0.02))
    assert kept.labels.mean() < 0.01
