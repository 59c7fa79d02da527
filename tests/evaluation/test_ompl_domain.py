"""OMPL in the evaluate stage: states outside the reach map are invalid, the problem's own start and goal are not."""

import numpy as np

from brrt.evaluation.benchmark import _InDomain
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.planning.collision import SceneChecker
from brrt.reachability.reach_map import ReachMap


def test_endpoints_are_valid_outside_the_reach_maps_voxels():
    reach = np.ones((4, 4, 4), dtype=bool)
    reach[3, 3, 3] = False  # a voxel the sweep missed, where IK found the start
    m = ReachMap(origin=np.zeros(3), resolution=0.1, reachable=reach, rotation=np.eye(3), robot="toy",
                 q=np.zeros((int(reach.sum()), 6), dtype=np.float32))  # fmt: skip
    scene = Scene((Obstacle("b", Box((0.05, 0.05, 0.05)), Pose((0.15, 0.15, 0.15))),))
    start, elsewhere, goal = [0.35, 0.35, 0.35], [0.36, 0.34, 0.33], [0.05, 0.05, 0.35]
    c = _InDomain(SceneChecker(scene, 0.02), m, (start, goal))
    assert not m.contains(np.array([start]))[0]
    assert c.point_free(start) and c.point_free(np.array(goal))
    assert not c.point_free(elsewhere)  # the same voxel, not an endpoint: outside the domain
    assert not c.point_free([0.15, 0.15, 0.15])  # inside the domain, in collision
