"""The order-free matching metric and the three baselines, on hand-computed examples."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.learning.metrics import (
    as_points,
    baseline_errors,
    even_fractions,
    matched_error,
    mean_label_baseline,
    midpoint_baseline,
    segment_baseline,
    test_error_m,
)


@pytest.fixture
def labels() -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.uniform(-1, 1, size=(7, 3, 3))


def test_every_permutation_of_the_labels_has_zero_error(labels):
    for perm in itertools.permutations(range(3)):
        assert np.allclose(matched_error(labels[:, list(perm)], labels), 0.0)


def test_a_known_offset_gives_that_offset_and_flat_arrays_are_accepted(labels):
    shifted = labels + np.array([0.03, 0.04, 0.0])  # |offset| = 0.05
    err = matched_error(shifted.reshape(7, 9), labels)
    assert err.shape == (7,)
    assert np.allclose(err, 0.05)
    assert test_error_m(shifted, labels.reshape(7, 9)) == pytest.approx(0.05)


def test_matching_takes_the_best_permutation_not_the_given_order():
    target = np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0]]], dtype=float)
    # reversed order, and the middle point 0.3 off: the best matching pairs 0<->0, 1<->1, 2<->2
    pred = np.array([[[2, 0, 0], [1, 0.3, 0], [0, 0, 0]]], dtype=float)
    assert matched_error(pred, target)[0] == pytest.approx(0.1)
    in_order = np.linalg.norm(pred - target, axis=-1).mean()
    assert in_order > 1.0  # what an order-bound metric would say


def test_baselines_on_a_hand_example():
    # start (0,0,0), goal (1,0,0); labels exactly at 1/4, 1/2, 3/4 of the segment
    sg = np.array([[[0, 0, 0], [1, 0, 0]]], dtype=float)
    lab = np.array([[[0.25, 0, 0], [0.5, 0, 0], [0.75, 0, 0]]])
    assert np.allclose(even_fractions(3), [0.25, 0.5, 0.75])
    assert np.allclose(segment_baseline(sg, even_fractions(3)), lab)
    assert np.allclose(midpoint_baseline(sg), [[[0.5, 0, 0]] * 3])
    train = np.array([[[0, 1, 0], [0, 1, 0], [0, 1, 0]], [[0, -1, 0], [0, -1, 0], [0, -1, 0]]], dtype=float)
    assert np.allclose(mean_label_baseline(train, 2), 0.0)  # the mean of (0,1,0) and (0,-1,0)
    err = baseline_errors(train, sg, lab)
    assert set(err) == {"mean_train_label", "midpoint", "segment_even"}
    assert err["segment_even"] == pytest.approx(0.0)
    assert err["midpoint"] == pytest.approx((0.25 + 0.0 + 0.25) / 3)
    assert err["mean_train_label"] == pytest.approx(0.5)  # the origin vs 0.25, 0.5, 0.75


def test_bad_shapes_and_values_are_input_errors(labels):
    with pytest.raises(BrrtInputError):
        matched_error(labels[:, :2], labels)  # 2 points vs 3
    with pytest.raises(BrrtInputError):
        as_points(np.zeros((4, 8)))
    bad = labels.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(BrrtInputError, match="non-finite"):
        matched_error(bad, labels)
    with pytest.raises(BrrtInputError):
        baseline_errors(labels, np.zeros((3, 2, 3)), labels)  # 3 queries, 7 labels
