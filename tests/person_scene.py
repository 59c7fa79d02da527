"""The test scene of the multi-camera tests: one person-sized cylinder between the robot and the primary camera."""

from __future__ import annotations

import numpy as np

from brrt.geometry.scene import Box, Cylinder, Obstacle, Pose, Scene

PERSON_C, PERSON_R = np.array([0.6, 0.0]), 0.2


def person_scene() -> Scene:
    """A person-sized cylinder in front of the robot (between it and the primary camera) on a floor."""
    return Scene(
        (
            Obstacle("person", Cylinder(radius=PERSON_R, height=1.6), Pose((PERSON_C[0], PERSON_C[1], 0.8))),
            Obstacle("floor", Box(size=(1.6, 1.6, 0.04)), Pose((0.4, 0.0, -0.02))),
        ),
        name="person",
    )


def sense_person(robot, seed: int):
    """The person scene sensed by the paper's single camera and by the default rig (same seed): ``(one, rig)``."""
    from brrt.sensing.sense import sense_scene
    from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, SensorSettings

    args = (PreprocessSettings(), GridSettings(), OctreeSettings())
    one = sense_scene(person_scene(), robot, robot.q_home, SensorSettings(extra_views=()), *args,
                      np.random.default_rng(seed))  # fmt: skip
    rig = sense_scene(person_scene(), robot, robot.q_home, SensorSettings(), *args, np.random.default_rng(seed))
    return one, rig
