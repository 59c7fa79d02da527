import colorsys

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.sensing.camera import CameraConfig, RGBDCamera
from brrt.sensing.preprocess import preprocess
from brrt.sensing.self_filter import (
    colour_self_filter,
    kinematic_self_filter,
    link_distance,
    removal_metrics,
    rgb_to_hsv,
)

from .conftest import box_mesh

CROP = ((-0.2, -0.8, -0.2), (1.6, 0.8, 1.2))


@pytest.fixture(scope="module")
def link_frames(link_scene):
    boxes, link = link_scene
    raw = RGBDCamera(CameraConfig()).capture(boxes, link, np.random.default_rng(7))
    return raw, preprocess(raw, *CROP, 0.01), link


def test_removal_metrics_hand_example():
    pred = np.array([1, 1, 1, 0, 0, 0, 0, 1], dtype=bool)
    true = np.array([1, 0, 0, 1, 0, 0, 0, 1], dtype=bool)
    m = removal_metrics(pred, true)
    assert m["n_removed"] == 4 and m["n_robot_true"] == 3 and m["n_true_removed"] == 2
    assert m["precision"] == pytest.approx(2 / 4)
    assert m["recall"] == pytest.approx(2 / 3)
    none = removal_metrics(np.zeros(3, bool), np.array([1, 0, 0], bool))
    assert none["precision"] == 1.0 and none["recall"] == 0.0
    with pytest.raises(BrrtInputError):
        removal_metrics(pred, true[:-1])


def test_rgb_to_hsv_matches_colorsys():
    rgb = np.random.default_rng(0).uniform(0, 1, (500, 3))
    rgb[:5] = [[0, 0, 0], [1, 1, 1], [0.5, 0.5, 0.5], [1, 0.5, 0], [0, 0, 1]]
    expected = np.array([colorsys.rgb_to_hsv(*c) for c in rgb])
    np.testing.assert_allclose(rgb_to_hsv(rgb), expected, atol=1e-12)


@pytest.mark.parametrize("which", ["raw", "downsampled"])
def test_colour_filter_finds_the_orange_link(link_frames, which):
    raw, down, _ = link_frames
    if which == "raw":
        points, colors, labels = raw.points_base, raw.colors, raw.labels
    else:
        points, colors, labels = down.points, down.colors, down.labels
    assert 0 < labels.sum() < len(labels)
    m = removal_metrics(colour_self_filter(points, colors), labels == 1)
    assert m["precision"] > 0.95
    assert m["recall"] > 0.95


def test_kinematic_filter_removes_the_link(link_frames):
    raw, down, link = link_frames
    for points, labels in ((raw.points_base, raw.labels), (down.points, down.labels)):
        m = removal_metrics(kinematic_self_filter(points, link, padding=0.02), labels == 1)
        assert m["recall"] > 0.98
        assert m["precision"] > 0.9  # the table top within 2 cm of the link's foot is removed too
    # with no padding, noisy surface points are missed: the padding is what buys recall
    tight = removal_metrics(kinematic_self_filter(down.points, link, padding=0.0), down.labels == 1)
    assert tight["recall"] < 0.5


def test_kinematic_filter_thresholds_exact_distance():
    link = [("cube", *box_mesh((0, 0, 0), (1, 1, 1)))]
    pts = np.array([[0.51, 0, 0], [0.53, 0, 0], [0, 0, -0.519], [0.6, 0.6, 0.5], [0.49, 0, 0]])
    np.testing.assert_allclose(
        link_distance(pts, link), [0.01, 0.03, 0.019, np.hypot(0.1, 0.1), 0.01], atol=1e-6
    )
    np.testing.assert_array_equal(kinematic_self_filter(pts, link, padding=0.02), [True, False, True, False, True])
    assert not kinematic_self_filter(pts, [], padding=0.02).any()
    with pytest.raises(BrrtInputError, match="padding"):
        kinematic_self_filter(pts, link, padding=-1.0)


def test_colour_filter_needs_seeds_similar_neighbours_and_size():
    rng = np.random.default_rng(1)
    orange = np.array([0.9, 0.45, 0.02])
    # a 20 x 20 orange patch (1 cm grid), a lone 3 x 3 orange speck far away, and a brownish patch
    # (hue like orange but desaturated, so growable yet never a seed) touching nothing orange
    g = np.stack(np.meshgrid(np.arange(20), np.arange(20)), -1).reshape(-1, 2) * 0.01
    patch = np.column_stack([g, np.zeros(len(g))])
    speck = np.column_stack([g[:9] % 0.03 + 1.0, np.zeros(9)])
    brown = patch + [0.0, 0.5, 0.0]
    pts = np.vstack([patch, speck, brown])
    col = np.vstack([np.tile(orange, (len(patch) + 9, 1)), np.tile([0.6, 0.5, 0.39], (len(brown), 1))])
    col = np.clip(col + 0.01 * rng.standard_normal(col.shape), 0, 1)
    mask = colour_self_filter(pts, col, radius=0.015, min_region_size=10)
    assert mask[: len(patch)].all()
    assert not mask[len(patch) : len(patch) + 9].any()  # too small a region
    assert not mask[len(patch) + 9 :].any()  # no seed in it
    assert colour_self_filter(pts, col, radius=0.015, min_region_size=5)[len(patch) : len(patch) + 9].all()
    assert colour_self_filter(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)
    with pytest.raises(BrrtInputError, match="colors"):
        colour_self_filter(pts, col[:-1])
