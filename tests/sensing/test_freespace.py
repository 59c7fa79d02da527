"""Unknown space as occupied: which leaves the cameras saw to be empty (brrt.sensing.freespace)."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.octree import fcl_octree, octree_bytes, octree_leaves
from brrt.planning.collision import OctreeChecker, SceneChecker
from brrt.sensing.freespace import DepthView, leaf_centres, robot_volume, seen_free, unknown_voxels
from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, SensorSettings
from tests.person_scene import PERSON_C, PERSON_R, person_scene


def _view(depth: np.ndarray, **kw) -> DepthView:
    """A camera at the origin looking along +z (base frame = optical frame), 10 x 10 pixels, f = 10."""
    return DepthView(depth=depth.astype(np.float32), base_T_cam=np.eye(4), fx=10.0, fy=10.0, cx=5.0, cy=5.0,
                     min_range=0.5, max_range=4.0, **kw)  # fmt: skip


def test_leaf_centres_lie_on_the_octree_key_grid():
    c = leaf_centres((-0.05, 0.0, 0.01), (0.05, 0.04, 0.05), 0.02)
    assert len(c) == 6 * 2 * 3  # x: [-0.06, 0.06), y: [0, 0.04), z: [0, 0.06)
    centres, sizes, _ = octree_leaves(octree_bytes(c, 0.02, prune=False))
    assert len(centres) == len(c) and np.allclose(sizes, 0.02)
    assert np.allclose(np.sort(centres, axis=0), np.sort(c, axis=0))
    with pytest.raises(BrrtInputError):
        leaf_centres((0, 0, 0), (0, 1, 1), 0.02)


def test_a_leaf_is_free_in_front_of_the_measured_surface_only():
    depth = np.full((10, 10), 2.0)
    depth[:, 7:] = 0.0  # no return on the right-hand columns
    v = _view(depth)
    pts = np.array([
        [0.0, 0.0, 1.5],    # in front of the surface at 2 m: free
        [0.0, 0.0, 2.5],    # behind it: unknown
        [0.0, 0.0, 0.3],    # closer than min_range: unknown
        [0.75, 0.0, 3.0],   # column 7, no return, within max range: free
        [1.0, 0.0, 4.2],    # no return but beyond max range: unknown
        [2.0, 0.0, 1.0],    # outside the image: unknown
        [0.0, 0.0, -1.0],   # behind the camera: unknown
    ])  # fmt: skip
    assert seen_free(pts, v, 0.02).tolist() == [True, False, False, True, False, False, False]
    # depth noise: a leaf just in front of the measured depth is not freed (2 sigma)
    noisy = _view(np.full((10, 10), 2.0), noise_a=0.01)
    near = np.array([[0.0, 0.0, 1.985], [0.0, 0.0, 1.97]])
    assert seen_free(near, v, 0.02).tolist() == [True, True]
    assert seen_free(near, noisy, 0.02).tolist() == [False, True]


def test_any_camera_frees_a_leaf_and_the_robots_own_volume_is_free():
    front = _view(np.full((10, 10), 2.0))
    # a second camera at z = 4 looking back along -z, seeing a surface 1 m away (at z = 3)
    back_T = np.diag([-1.0, 1.0, -1.0, 1.0])
    back_T[2, 3] = 4.0
    back = DepthView(depth=np.full((10, 10), 1.0, np.float32), base_T_cam=back_T, fx=10.0, fy=10.0, cx=5.0, cy=5.0,
                     min_range=0.5, max_range=4.0)  # fmt: skip
    lo, hi = (-0.02, -0.02, 1.0), (0.02, 0.02, 3.4)
    only_front = unknown_voxels(lo, hi, 0.02, [front])
    both = unknown_voxels(lo, hi, 0.02, [front, back])
    assert only_front[:, 2].min() > 2.0  # everything behind the surface at z = 2
    assert (set(np.round(both[:, 2], 2))
            == set(np.round(only_front[(only_front[:, 2] > 2.0) & (only_front[:, 2] < 3.0), 2], 2)))
    # a "link" (a closed cube) around z = 2.5: its inside and its padding are the robot's, not unknown
    v = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (2.4, 2.6)])
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])  # fmt: skip
    link = [("link", v, f)]
    assert robot_volume(np.array([[0.0, 0.0, 2.5], [0.0, 0.0, 2.61], [0.0, 0.0, 2.7]]), link, 0.02).tolist() == [
        True, True, False]
    with_robot = unknown_voxels(lo, hi, 0.02, [front], link, padding=0.02)
    assert not np.any((with_robot[:, 2] > 2.4) & (with_robot[:, 2] < 2.6))
    assert len(with_robot) < len(only_front)


@pytest.fixture(scope="module")
def person_maps(ur5):
    """The person scene by the paper's single camera: the octree of the cloud, and with unknown space occupied."""
    from brrt.sensing.sense import sense_scene

    args = (SensorSettings(extra_views=()), PreprocessSettings(), GridSettings())
    free = sense_scene(person_scene(), ur5, ur5.q_home, *args, OctreeSettings(), np.random.default_rng(5))
    occ = sense_scene(person_scene(), ur5, ur5.q_home, *args, OctreeSettings(unknown="occupied"),
                      np.random.default_rng(5))  # fmt: skip
    return free, occ


def test_unknown_occupied_blocks_the_unseen_back_of_the_person(person_maps):
    free, occ = person_maps
    assert free.n_unknown == 0 and occ.n_unknown > 1000
    assert np.array_equal(free.points, occ.points) and np.array_equal(free.grid, occ.grid)  # only the octree differs
    r = 0.05
    # the robot-side face of the person: the camera (at +x) never sees it
    behind = np.array([PERSON_C[0] - PERSON_R - r - 0.005, PERSON_C[1], 0.6])
    assert SceneChecker(person_scene(), r).point_free(behind)
    assert OctreeChecker(fcl_octree(free.octree), r).point_free(behind)  # the paper's map: free
    assert not OctreeChecker(fcl_octree(occ.octree), r).point_free(behind)  # unknown: occupied
    # space the camera does see stays free: between the camera and the person
    seen = np.array([PERSON_C[0] + PERSON_R + 0.15, 0.0, 0.6])
    assert OctreeChecker(fcl_octree(occ.octree), r).point_free(seen)


def test_every_true_surface_point_is_in_an_occupied_or_unknown_leaf(person_maps):
    free, occ = person_maps
    # sample the person's side surface inside the crop box, all round
    a = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    z = np.linspace(0.1, 1.3, 25)
    A, Z = np.meshgrid(a, z)
    pts = np.stack([PERSON_C[0] + PERSON_R * np.cos(A).ravel(), PERSON_C[1] + PERSON_R * np.sin(A).ravel(),
                    Z.ravel()], axis=1)  # fmt: skip
    hit_free = ~OctreeChecker(fcl_octree(free.octree), 1e-4).points_free(pts)
    hit_occ = ~OctreeChecker(fcl_octree(occ.octree), 1e-4).points_free(pts)
    assert hit_free.mean() < 0.7  # one camera: the far half of the person is missing from the cloud's map
    assert hit_occ.mean() >= 0.99
    assert np.all(hit_occ | ~hit_free)  # the conservative map contains the cloud's


def test_octree_unknown_setting_is_checked():
    from brrt.errors import ConfigError

    with pytest.raises(ConfigError, match="octree.unknown"):
        OctreeSettings(unknown="maybe")
