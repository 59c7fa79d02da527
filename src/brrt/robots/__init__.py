"""Robot models: URDF -> Pinocchio kinematics, self-collision, meshes and inverse kinematics."""

from brrt.robots.catalog import ROBOTS, load_robot
from brrt.robots.model import DEFAULT_TOOL_ROTATION, RobotModel

__all__ = ["DEFAULT_TOOL_ROTATION", "ROBOTS", "RobotModel", "load_robot"]
