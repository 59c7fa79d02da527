"""The synthetic object set: deterministic, well-formed, every class, held-out instances differ."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.learning.objects import CLASS_NAMES, ObjectScanConfig, make_object_dataset, object_parts, scan_object


def test_at_least_ten_classes_every_one_builds_and_is_seen():
    assert len(CLASS_NAMES) >= 10 and len(set(CLASS_NAMES)) == len(CLASS_NAMES)
    grids, labels, names = make_object_dataset(1, np.random.default_rng(0), views=1)
    assert names == CLASS_NAMES
    assert grids.shape == (len(CLASS_NAMES), 1, 32, 32, 32) and grids.dtype == np.float32
    assert labels.dtype == np.int64 and labels.tolist() == list(range(len(CLASS_NAMES)))
    assert float(grids.min()) >= -1.0 and float(grids.max()) <= 1.0
    for g, name in zip(grids, names):  # a partial scan: some occupied, some observed free, mostly unknown
        occ, free, unknown = (g > 0).sum(), (g < 0).sum(), (g == 0).sum()
        assert occ >= 20, name
        assert free > occ, name
        assert unknown > 0.5 * g.size, name


def test_same_seed_same_grids_and_views_differ():
    a = make_object_dataset(2, np.random.default_rng(5), views=2, classes=["chair", "ring"])
    b = make_object_dataset(2, np.random.default_rng(5), views=2, classes=["chair", "ring"])
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2] == ("chair", "ring")
    assert a[1].tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert not np.array_equal(a[0][0], a[0][1])  # two views (yaw + viewpoint) of one instance


def test_worker_processes_give_the_same_result():
    serial = make_object_dataset(2, np.random.default_rng(9), views=1, classes=["pole", "car"], workers=1)
    parallel = make_object_dataset(2, np.random.default_rng(9), views=1, classes=["pole", "car"], workers=2)
    assert np.array_equal(serial[0], parallel[0])


def test_test_instances_differ_from_training_instances():
    train_ss, test_ss = np.random.SeedSequence(0).spawn(2)
    classes = ["box", "barrel", "table"]
    xtr, _, _ = make_object_dataset(3, np.random.default_rng(train_ss), classes=classes)
    xte, _, _ = make_object_dataset(3, np.random.default_rng(test_ss), classes=classes)
    for g in xte:
        assert not any(np.array_equal(g, h) for h in xtr)
    # different instances, not only different views: the objects' geometry differs
    r1, r2 = np.random.default_rng(1), np.random.default_rng(2)
    v1 = np.concatenate([v for v, _ in object_parts("table", r1)])
    v2 = np.concatenate([v for v, _ in object_parts("table", r2)])
    assert v1.shape != v2.shape or not np.allclose(v1, v2)


def test_grid_is_fitted_to_the_object_size():
    small = object_parts("chair", np.random.default_rng(0))
    large = object_parts("tree", np.random.default_rng(0))
    cfg = ObjectScanConfig()
    _, spec_small = scan_object(small, np.random.default_rng(0), cfg)
    _, spec_large = scan_object(large, np.random.default_rng(0), cfg)
    assert spec_small.voxel_size < spec_large.voxel_size
    for parts, spec in ((small, spec_small), (large, spec_large)):
        height = np.ptp(np.concatenate([v for v, _ in parts])[:, 2])
        assert height <= spec.voxel_size * 32  # the whole object fits in the grid
        assert np.allclose(spec.lo + spec.hi, 0.0)  # centred on the object


def test_bad_arguments_are_clear_errors():
    with pytest.raises(BrrtInputError, match="unknown object class"):
        make_object_dataset(1, np.random.default_rng(0), classes=["pole", "unicorn"])
    with pytest.raises(BrrtInputError, match="Generator"):
        make_object_dataset(1, 0)  # type: ignore[arg-type]
    with pytest.raises(BrrtInputError, match="distance_factor"):
        ObjectScanConfig(distance_factor=(1.5, 2.0))
