"""The multi-camera rig: extra fixed views, fused into the cloud and the octree; the network grid from the primary."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from brrt.config import from_mapping
from brrt.errors import ConfigError
from brrt.geometry.octree import octree_leaves
from brrt.settings import (
    CameraView,
    GridSettings,
    OctreeSettings,
    PreprocessSettings,
    SensorSettings,
)
from brrt.sensing.sense import _fuse_grids, camera_config, camera_configs, sense_scene, view_config
from tests.person_scene import PERSON_C, PERSON_R, person_scene, sense_person


@pytest.fixture(scope="module")
def sensed(ur5):
    return sense_person(ur5, 3)


def test_an_extra_view_swings_the_primary_round_its_look_at_point():
    s = SensorSettings()
    primary = camera_config(s)
    v = view_config(s, CameraView(azimuth_deg=120.0))
    target = np.asarray(s.look_at)
    d0, d1 = np.asarray(primary.position) - target, np.asarray(v.position) - target
    assert np.isclose(np.hypot(d0[0], d0[1]), np.hypot(d1[0], d1[1]))  # same horizontal distance
    assert np.isclose(d0[2], d1[2]) and v.tilt_deg == primary.tilt_deg  # same height and tilt
    assert np.isclose(np.degrees(np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0])), 120.0)
    # explicit fields win over the primary's, and sensor.yaw_deg turns the whole rig
    w = view_config(s, CameraView(position=(0.0, 2.0, 1.0), tilt_deg=10.0))
    assert w.position == (0.0, 2.0, 1.0) and w.tilt_deg == 10.0
    turned = camera_configs(dataclasses.replace(s, yaw_deg=90.0))
    assert len(turned) == 1 + len(s.extra_views)
    rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(turned[0].position, (0.0, 1.9, 1.6))
    assert np.allclose(turned[1].position, rz90 @ np.asarray(view_config(s, s.extra_views[0]).position))
    assert np.allclose(turned[1].look_at, rz90 @ target)


def test_extra_views_come_from_the_config_and_bad_values_name_the_key():
    s = from_mapping(SensorSettings, {"extra_views": [{"azimuth_deg": 90}, {"position": [0, 2, 1.5]}]}, "sensor")
    assert s.extra_views == (CameraView(azimuth_deg=90.0), CameraView(position=(0.0, 2.0, 1.5)))
    assert from_mapping(SensorSettings, {"extra_views": []}, "sensor").extra_views == ()
    with pytest.raises(ConfigError, match="sensor.extra_views"):
        from_mapping(SensorSettings, {"extra_views": [{"azimut_deg": 90}]}, "sensor")
    with pytest.raises(ConfigError, match="grid_views"):
        SensorSettings(grid_views="some")


def _back_fraction(points: np.ndarray) -> float:
    """Fraction of the person's side that faces the robot (x < centre) that has a sensed point within 2 cm."""
    th = np.linspace(np.pi / 2 + 0.2, 3 * np.pi / 2 - 0.2, 40)
    z = np.linspace(0.2, 1.2, 11)
    T, Z = np.meshgrid(th, z)
    surf = np.stack([PERSON_C[0] + PERSON_R * np.cos(T), PERSON_C[1] + PERSON_R * np.sin(T), Z], -1).reshape(-1, 3)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(points).query(surf)
    return float(np.mean(d < 0.02))


def test_the_rig_sees_the_back_of_a_person_the_primary_camera_cannot(sensed):
    one, rig = sensed
    assert len(one.sensor_origins) == 1 and len(rig.sensor_origins) == 1 + len(SensorSettings().extra_views) == 5
    assert np.allclose(rig.sensor_origins[0], one.sensor_origin)
    assert _back_fraction(one.points) < 0.1  # a single camera sees the front half only
    assert _back_fraction(rig.points) > 0.9
    # the fused cloud is down-sampled once more: no two points in one 1 cm leaf
    keys = np.floor(rig.points / PreprocessSettings().voxel_size).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(rig.points)
    # and the octree holds the fused points: more occupied leaves than the single view's
    assert len(octree_leaves(rig.octree)[0]) > 1.3 * len(octree_leaves(one.octree)[0])
    # the primary camera's frame is the single camera's (the views draw their noise after it)
    assert rig.n_points_per_view[0] == len(one.points)


def test_the_network_grid_is_the_primary_cameras_unless_asked_for_all(sensed, ur5):
    one, rig = sensed
    assert np.array_equal(one.grid, rig.grid)  # grid_views: primary
    args = (PreprocessSettings(), GridSettings(), OctreeSettings())
    every = sense_scene(person_scene(), ur5, ur5.q_home, SensorSettings(grid_views="all"), *args,
                        np.random.default_rng(3))  # fmt: skip
    assert np.array_equal(every.points, rig.points)
    assert np.mean(every.grid == 0) < np.mean(rig.grid == 0) - 0.05  # far less space left unknown
    assert every.grid.min() >= -1 and every.grid.max() <= 1


def test_fused_grids_integrate_like_successive_scans():
    occ, free = np.float32(np.tanh(0.5 * np.log(0.7 / 0.3))), np.float32(np.tanh(0.5 * np.log(0.4 / 0.6)))
    a = np.array([occ, 0.0, free, 0.0], dtype=np.float32)
    b = np.array([free, 0.0, free, occ], dtype=np.float32)
    g = _fuse_grids([a, b])
    assert g[1] == 0.0  # seen by neither view: unknown
    assert np.isclose(g[3], occ)  # seen by one view only: that view's value
    assert g[2] < free < 0  # free in both: more confidently free
    assert np.isclose(g[0], np.tanh(0.5 * (np.log(0.7 / 0.3) + np.log(0.4 / 0.6))), atol=1e-6)


def test_same_seed_same_bytes_with_the_rig(sensed, ur5):
    _, rig = sensed
    args = (PreprocessSettings(), GridSettings(), OctreeSettings())
    again = sense_scene(person_scene(), ur5, ur5.q_home, SensorSettings(), *args, np.random.default_rng(3))
    assert again.octree == rig.octree and np.array_equal(again.points, rig.points)
