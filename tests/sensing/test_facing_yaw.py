"""facing_yaw_deg, the `--camera-yaw auto` of `brrt sense`, `plan` and `predict`: the heading of the obstacles'
centroid about the base z axis, from those centred inside the grid when there are any."""

from __future__ import annotations

import pytest

from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.geometry.voxel_grid import GridSpec
from brrt.sensing.sense import facing_yaw_deg

SPEC = GridSpec.centered((0.0, 0.0, 0.5), 0.06)  # 1.92 m box about the base axis


def _scene(*centres) -> Scene:
    return Scene(tuple(Obstacle(f"b{i}", Box((0.1, 0.1, 0.1)), Pose(tuple(c))) for i, c in enumerate(centres)))


@pytest.mark.parametrize("centre,yaw", [((0.6, 0.0, 0.3), 0.0), ((0.0, 0.6, 0.3), 90.0), ((0.5, 0.5, 0.3), 45.0),
                                        ((-0.6, 0.0, 0.3), 180.0), ((0.0, -0.6, 0.9), -90.0)])
def test_one_obstacle_is_faced(centre, yaw):
    assert facing_yaw_deg(_scene(centre), SPEC) == pytest.approx(yaw)


def test_the_centroid_of_several_is_faced():
    assert facing_yaw_deg(_scene((0.6, 0.0, 0.3), (0.0, 0.6, 0.3)), SPEC) == pytest.approx(45.0)


def test_obstacles_outside_the_grid_count_only_when_none_is_inside():
    assert SPEC.contains([[0.6, 0.0, 0.3]]).all() and not SPEC.contains([[0.0, 5.0, 0.3]]).any()
    assert facing_yaw_deg(_scene((0.6, 0.0, 0.3), (0.0, 5.0, 0.3)), SPEC) == pytest.approx(0.0)
    assert facing_yaw_deg(_scene((0.0, 5.0, 0.3), (0.0, 3.0, 0.3)), SPEC) == pytest.approx(90.0)


def test_no_heading_to_face_gives_the_default_yaw():
    assert facing_yaw_deg(Scene(()), SPEC) == 0.0
    assert facing_yaw_deg(_scene((0.0, 0.0, 0.3)), SPEC) == 0.0  # on the base axis
    assert facing_yaw_deg(_scene((0.6, 0.0, 0.3), (-0.6, 0.0, 0.3)), SPEC) == 0.0  # the centroid on the axis
