import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Pose
from brrt.sensing.camera import CameraConfig, RGBDCamera
from brrt.sensing.preprocess import (
    ProcessedCloud,
    passthrough,
    preprocess,
    to_camera_frame,
    to_robot_frame,
    voxel_downsample,
    voxel_keys,
)


def random_transform(rng):
    q = rng.normal(size=4)
    return Pose(tuple(rng.uniform(-2, 2, 3)), tuple(q)).matrix


def test_frame_change_round_trips_and_moves_the_origin():
    rng = np.random.default_rng(0)
    t = random_transform(rng)
    p = rng.uniform(-3, 3, (200, 3))
    base = to_robot_frame(p, t)
    np.testing.assert_allclose(to_camera_frame(base, t), p, atol=1e-12)
    np.testing.assert_allclose(to_robot_frame(np.zeros((1, 3)), t)[0], t[:3, 3])
    # distances are preserved, and a known point maps where the matrix says
    np.testing.assert_allclose(np.linalg.norm(base[1:] - base[:-1], axis=1), np.linalg.norm(p[1:] - p[:-1], axis=1))
    np.testing.assert_allclose(base[5], (t @ np.append(p[5], 1.0))[:3])
    with pytest.raises(BrrtInputError, match="base_T_cam"):
        to_robot_frame(p, np.eye(3))


def test_passthrough_is_an_inclusive_box():
    p = np.array([[0, 0, 0], [1, 1, 1], [1.0001, 0.5, 0.5], [0.5, -0.1, 0.5], [0.5, 0.5, 0.5]], dtype=float)
    np.testing.assert_array_equal(passthrough(p, (0, 0, 0), (1, 1, 1)), [True, True, False, False, True])
    with pytest.raises(BrrtInputError, match="lo < hi"):
        passthrough(p, (0, 0, 1), (1, 1, 1))


def test_voxel_downsample_hand_example():
    size = 0.1
    p = np.array([[0.01, 0.01, 0.01], [0.03, 0.05, 0.07], [0.09, 0.09, 0.09], [0.15, 0.0, 0.0], [-0.05, 0, 0]])
    c = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [0.5, 0.5, 0.5]], dtype=float)
    lab = np.array([1, 0, 1, 0, 1], dtype=np.int8)
    op, oc, ol = voxel_downsample(p, c, lab, size)
    # voxels sorted lexicographically: (-1,0,0), (0,0,0), (1,0,0)
    np.testing.assert_allclose(op, [[-0.05, 0, 0], [13 / 300, 0.05, 17 / 300], [0.15, 0, 0]])
    np.testing.assert_allclose(oc, [[0.5, 0.5, 0.5], [1 / 3, 1 / 3, 1 / 3], [1, 1, 1]])
    np.testing.assert_array_equal(ol, [1, 1, 0])  # majority of (1, 0, 1) is 1
    assert ol.dtype == np.int8
    # a tie goes to the smaller label
    _, _, tie = voxel_downsample(p[:2], None, np.array([1, 0]), size)
    np.testing.assert_array_equal(tie, [0])


def test_voxel_downsample_is_deterministic_and_one_point_per_voxel():
    rng = np.random.default_rng(5)
    p = rng.uniform(-1, 1, (20_000, 3)) * [1.0, 0.5, 0.3]
    c = rng.uniform(0, 1, p.shape)
    lab = (rng.uniform(size=len(p)) < 0.3).astype(np.int8)
    size = 0.05
    a = voxel_downsample(p, c, lab, size)
    b = voxel_downsample(p.copy(), c.copy(), lab.copy(), size)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    op, oc, ol = a
    keys = voxel_keys(op, size)
    assert len(np.unique(keys, axis=0)) == len(op)  # no two outputs share a voxel
    assert len(op) == len(np.unique(voxel_keys(p, size), axis=0))  # every occupied voxel is kept
    # sorted by voxel index, hence independent of the input order
    assert np.all(np.diff(np.ravel_multi_index((keys - keys.min(0)).T, tuple(np.ptp(keys, axis=0) + 1))) > 0)
    perm = rng.permutation(len(p))
    pp, pc, pl = voxel_downsample(p[perm], c[perm], lab[perm], size)
    np.testing.assert_allclose(pp, op, atol=1e-12)
    np.testing.assert_allclose(pc, oc, atol=1e-12)
    np.testing.assert_array_equal(pl, ol)
    with pytest.raises(BrrtInputError, match="voxel_size"):
        voxel_downsample(p, c, lab, 0.0)


def test_preprocess_crops_downsamples_and_rejects_an_empty_crop(link_scene):
    boxes, link = link_scene
    cloud = RGBDCamera(CameraConfig()).capture(boxes, link, np.random.default_rng(0))
    lo, hi = (0.0, -0.6, 0.02), (1.6, 0.6, 1.0)  # above the table top: only the link and the boxes
    out = preprocess(cloud, lo, hi, 0.01)
    assert isinstance(out, ProcessedCloud)
    assert 0 < len(out) < len(cloud)
    assert np.all(passthrough(out.points, lo, hi))
    assert len(np.unique(voxel_keys(out.points, 0.01), axis=0)) == len(out)
    assert out.labels.dtype == np.int8 and set(np.unique(out.labels)) == {0, 1}
    np.testing.assert_allclose(out.sensor_origin, CameraConfig().position)
    robot = out.points[out.labels == 1]
    assert np.all(np.hypot(robot[:, 0] - 0.8, robot[:, 1]) < 0.06 + 0.03)  # robot points sit on the cylinder
    kept = out.subset(out.labels == 0)
    assert len(kept) == int(np.sum(out.labels == 0)) and not np.any(kept.labels)
    with pytest.raises(BrrtInputError, match="empty after cropping"):
        preprocess(cloud, (5, 5, 5), (6, 6, 6), 0.01)
