import math

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.sensing.camera import ROBOT_RGB, CameraConfig, RGBDCamera, camera_pose
from brrt.sensing.self_filter import rgb_to_hsv

from .conftest import box_mesh

# A level camera at (0, 0, 1) looking along +x: camera z = base x, camera x = -base y, camera y = -base z.
LEVEL = CameraConfig(position=(0.0, 0.0, 1.0), look_at=(1.0, 0.0, 1.0), tilt_deg=0.0)


def wall(x_front, y=0.0, width=4.0, name="wall"):
    """A box whose front face is the plane x = x_front, wide enough to fill the level camera's view."""
    return (name, *box_mesh((x_front + 0.5, y, 1.0), (1.0, width, width)))


def test_camera_pose_is_a_proper_optical_frame():
    cfg = CameraConfig()
    t = camera_pose(cfg)
    r = t[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(t[:3, 3], cfg.position)
    z, x, y = r[:, 2], r[:, 0], r[:, 1]
    # pitched down by tilt, heading towards look_at (the base, from +x)
    assert math.degrees(math.asin(-z[2])) == pytest.approx(cfg.tilt_deg)
    assert z[0] < 0 and abs(z[1]) < 1e-12
    assert abs(x[2]) < 1e-12  # no roll: image x stays horizontal
    assert y[2] < 0  # image y points down

    aimed = camera_pose(CameraConfig(tilt_deg=None, look_at=(0.3, 0.2, 0.4)))
    to_target = np.array([0.3, 0.2, 0.4]) - aimed[:3, 3]
    np.testing.assert_allclose(aimed[:3, 2], to_target / np.linalg.norm(to_target), atol=1e-12)


def test_wall_two_metres_ahead_gives_analytic_depth():
    cam = RGBDCamera(LEVEL)
    meshes = [wall(2.0)]
    clean = cam.render_depth(meshes)
    assert clean.shape == (424, 512)
    np.testing.assert_allclose(clean, 2.0, atol=1e-5)  # every pixel sees the wall

    cloud = cam.capture(meshes, [], np.random.default_rng(1))
    assert len(cloud) == 424 * 512
    sigma = LEVEL.depth_sigma(2.0)
    assert sigma == pytest.approx(0.0012 + 0.0019 * 1.6**2)
    err = cloud.depth.astype(np.float64) - 2.0
    assert np.abs(err).max() < 6 * sigma
    assert abs(err.mean()) < 5 * sigma / math.sqrt(err.size)
    assert np.std(err) == pytest.approx(sigma, rel=0.03)
    # points in the base frame lie on the plane x = 2 up to the depth noise
    np.testing.assert_allclose(cloud.points_base[:, 0], 2.0 + err.reshape(-1)[cloud.pixels], atol=1e-5)
    np.testing.assert_allclose(cloud.sensor_origin, LEVEL.position)


def test_nothing_returned_outside_the_range():
    cam = RGBDCamera(LEVEL)
    for x_front in (0.3, 4.8):  # nearer than 0.5 m, farther than 4.5 m
        cloud = cam.capture([wall(x_front)], [], np.random.default_rng(0))
        assert len(cloud) == 0
        assert not np.any(cloud.depth)
    assert len(cam.capture([], [], np.random.default_rng(0))) == 0


def test_points_within_range_and_field_of_view(link_scene):
    boxes, link = link_scene
    cfg = CameraConfig()
    cam = RGBDCamera(cfg)
    cloud = cam.capture(boxes, link, np.random.default_rng(3))
    assert len(cloud) > 10_000
    p = cloud.points_cam
    assert np.all((p[:, 2] >= cfg.min_range) & (p[:, 2] <= cfg.max_range))
    u = cfg.fx * p[:, 0] / p[:, 2] + cfg.cx
    v = cfg.fy * p[:, 1] / p[:, 2] + cfg.cy
    assert np.all((u >= 0) & (u < cfg.width) & (v >= 0) & (v < cfg.height))
    # each point projects back into the pixel it was cast through, and the depth image agrees
    np.testing.assert_array_equal(np.floor(v).astype(int) * cfg.width + np.floor(u).astype(int), cloud.pixels)
    np.testing.assert_allclose(cloud.depth.reshape(-1)[cloud.pixels], p[:, 2], rtol=1e-6)
    assert np.count_nonzero(cloud.depth) == len(cloud)
    assert cloud.colors.min() >= 0.0 and cloud.colors.max() <= 1.0


def test_labels_and_colours_follow_the_robot_tag():
    cam = RGBDCamera(LEVEL)
    robot = [("link", *box_mesh((2.5, 0.6, 1.0), (1.0, 1.0, 1.0)))]  # image left (base +y)
    obstacle = [wall(2.0, y=-0.6, width=1.0, name="crate")]  # image right (base -y)
    cloud = cam.capture(obstacle, robot, np.random.default_rng(0))
    y = cloud.points_base[:, 1]
    assert cloud.labels.dtype == np.int8
    assert set(np.unique(cloud.labels)) == {0, 1}
    np.testing.assert_array_equal(cloud.labels == 1, y > 0)
    assert cloud.names == ("crate", "link")
    np.testing.assert_array_equal(cloud.segments, cloud.labels)
    hsv = rgb_to_hsv(cloud.colors)
    orange_hue = rgb_to_hsv(np.array(ROBOT_RGB))[0]
    robot_pts = cloud.labels == 1
    assert np.all(np.abs(hsv[robot_pts, 0] - orange_hue) < 0.05)
    assert np.all(hsv[robot_pts, 1] > 0.7)  # grazing faces are dark, so noise desaturates a little
    assert np.quantile(hsv[~robot_pts, 1], 0.99) < 0.3  # the first palette colour is grey
    assert not np.any((np.abs(hsv[~robot_pts, 0] - orange_hue) < 0.05) & (hsv[~robot_pts, 1] > 0.5))


def test_capture_is_deterministic_for_a_seed(link_scene):
    boxes, link = link_scene
    cam = RGBDCamera()
    a = cam.capture(boxes, link, np.random.default_rng(42))
    b = RGBDCamera().capture(boxes, link, np.random.default_rng(42))
    c = cam.capture(boxes, link, np.random.default_rng(43))
    for name in ("points_cam", "colors", "labels", "depth", "pixels", "segments", "camera_pose"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not np.array_equal(a.depth, c.depth)


def test_noise_free_configuration_matches_render_depth(link_scene):
    boxes, link = link_scene
    cam = RGBDCamera(CameraConfig(noise_a=0.0, noise_b=0.0))
    cloud = cam.capture(boxes, link, np.random.default_rng(0))
    np.testing.assert_array_equal(cloud.depth, cam.render_depth(boxes, link))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"width": 0},
        {"hfov_deg": 180.0},
        {"min_range": 2.0, "max_range": 1.0},
        {"noise_a": -1.0},
        {"tilt_deg": 90.0},
        {"position": (0.0, 0.0, 1.0), "look_at": (0.0, 0.0, 1.0)},
        {"position": (0.0, float("nan"), 1.0)},
    ],
)
def test_bad_config_raises(kwargs):
    with pytest.raises(BrrtInputError):
        CameraConfig(**kwargs)


def test_bad_meshes_and_rng_raise():
    cam = RGBDCamera(LEVEL)
    v, f = box_mesh((2.5, 0, 1), (1, 1, 1))
    with pytest.raises(BrrtInputError, match="crate"):
        cam.capture([("crate", v, f + 100)], [], np.random.default_rng(0))
    with pytest.raises(BrrtInputError, match="rng"):
        cam.capture([("crate", v, f)], [], 0)
