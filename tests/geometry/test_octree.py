"""OctoMap .bt writer: header, node encoding (checked through python-fcl and coal), determinism."""

from __future__ import annotations

import coal
import fcl
import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.octree import (
    coal_octree,
    fcl_octree,
    octree_bytes,
    octree_leaves,
    parse_octree,
    write_octree,
)

RES = 0.05


def _plane(rng: np.random.Generator, n: int = 4000, z: float = 0.3013) -> np.ndarray:
    return np.c_[rng.uniform(-0.5, 0.5, (n, 2)), np.full(n, z)]


def _fcl_hits(tree, center, radius: float) -> bool:
    a = fcl.CollisionObject(tree, fcl.Transform())
    b = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(np.asarray(center, dtype=float)))
    return bool(fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()))


def _distinct_voxels(points: np.ndarray, res: float) -> np.ndarray:
    return np.unique(np.floor(points * (1.0 / res)).astype(np.int64), axis=0)


def test_plane_collides_with_a_near_sphere_not_a_far_one(tmp_path) -> None:
    pts = _plane(np.random.default_rng(0))
    path = write_octree(tmp_path / "cloud.bt", pts, RES)
    for tree in (fcl_octree(path), fcl_octree(path.read_bytes(), RES)):
        assert _fcl_hits(tree, [0.0, 0.0, 0.34], 0.05)  # plane voxels span z in [0.30, 0.35]
        assert _fcl_hits(tree, [0.2, -0.3, 0.27], 0.05)
        assert not _fcl_hits(tree, [0.0, 0.0, 0.5], 0.05)
        assert not _fcl_hits(tree, [0.0, 0.0, 0.1], 0.05)
        assert not _fcl_hits(tree, [0.7, 0.0, 0.32], 0.05)  # beside the plane's edge


def test_distance_to_a_point_cluster() -> None:
    rng = np.random.default_rng(1)
    res, radius = 0.02, 0.1
    cluster = np.array([0.21, 0.21, 0.21]) + rng.normal(0.0, 0.003, (300, 3))
    tree = fcl_octree(octree_bytes(cluster, res))
    sphere_at = cluster.mean(axis=0) + [0.3, 0.0, 0.0]
    a = fcl.CollisionObject(tree, fcl.Transform())
    b = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(sphere_at))
    result = fcl.DistanceResult()
    d = fcl.distance(a, b, fcl.DistanceRequest(), result)
    assert abs(d - (0.3 - radius)) <= res
    assert d < 0.3 - radius  # the voxels stick out of the cluster towards the sphere


def test_every_voxel_probe_agrees_with_the_point_set() -> None:
    """Exercises child order and bit layout: small spheres at occupied / empty voxel centres."""
    rng = np.random.default_rng(2)
    res = 0.1
    keys = rng.integers(-6, 6, (60, 3))
    block = np.stack(np.meshgrid(*[np.arange(4, 8)] * 3, indexing="ij"), -1).reshape(-1, 3)  # prunes to one leaf
    occ = np.unique(np.concatenate([keys, block]), axis=0)
    pts = (occ + rng.uniform(0.05, 0.95, occ.shape)) * res
    data = octree_bytes(pts, res)
    centers, sizes, occupied = octree_leaves(data)
    assert occupied.all() and sizes.max() == pytest.approx(0.4)  # the 4x4x4 block became one leaf
    tree = fcl_octree(data)
    occ_set = {tuple(k) for k in occ}
    probes = np.unique(np.concatenate([occ, rng.integers(-7, 9, (150, 3))]), axis=0)
    for k in probes:
        expect = tuple(k) in occ_set
        assert _fcl_hits(tree, (k + 0.5) * res, 0.2 * res) == expect, tuple(k)


def test_header_and_leaf_count_match_distinct_voxels_and_coal() -> None:
    pts = _plane(np.random.default_rng(3))
    data = octree_bytes(pts, RES, prune=False)
    assert data.startswith(b"# Octomap OcTree binary file\nid OcTree\nsize ")
    f = parse_octree(data)
    assert f.tree_id == "OcTree" and f.resolution == RES
    centers, sizes, occupied = octree_leaves(data)
    distinct = _distinct_voxels(pts, RES)
    assert len(centers) == len(distinct) == occupied.sum()
    assert np.allclose(sizes, RES)
    assert np.array_equal(np.unique(np.floor(centers / RES).astype(np.int64), axis=0), distinct)
    # coal.makeOctree (OctoMap inside, unpruned) builds the same tree
    ref = coal.makeOctree(pts, RES)
    assert f.size == ref.size()
    ref_boxes = np.array([np.asarray(b)[:3] for b in ref.toBoxes()])
    assert np.array_equal(
        np.unique(np.floor(ref_boxes / RES).astype(np.int64), axis=0), distinct
    )
    # pruning only merges full blocks; a thin plane has few of them but never more nodes
    assert parse_octree(octree_bytes(pts, RES)).size <= f.size


def test_bytes_are_deterministic_and_order_independent() -> None:
    rng = np.random.default_rng(4)
    pts = rng.uniform(-1.0, 1.0, (2000, 3))
    a = octree_bytes(pts, RES)
    assert a == octree_bytes(pts.copy(), RES)
    assert a == octree_bytes(np.concatenate([pts[rng.permutation(len(pts))], pts[:50]]), RES)
    assert a != octree_bytes(pts, 0.1)


def test_pruned_full_cube_is_one_leaf_and_coal_rebuild() -> None:
    res = 0.1
    g = (np.stack(np.meshgrid(*[np.arange(8)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * res
    data = octree_bytes(g, res)
    assert parse_octree(data).size == 1 + 12 + 1  # root, 12 inner levels, one depth-13 leaf
    centers, sizes, _ = octree_leaves(data)
    assert np.allclose(centers, [[0.4, 0.4, 0.4]]) and np.allclose(sizes, [0.8])
    tree = coal_octree(data)
    assert len(tree.toBoxes()) == 512
    req = coal.CollisionRequest()
    near = coal.collide(tree, coal.Transform3s(), coal.Sphere(0.05),
                        coal.Transform3s(np.eye(3), np.array([0.4, 0.4, 0.82])), req, coal.CollisionResult())
    far = coal.collide(tree, coal.Transform3s(), coal.Sphere(0.05),
                       coal.Transform3s(np.eye(3), np.array([0.4, 0.4, 0.9])), req, coal.CollisionResult())
    assert near and not far


def test_empty_cloud_collides_with_nothing() -> None:
    data = octree_bytes(np.zeros((0, 3)), RES)
    assert parse_octree(data).size == 0 and data.endswith(b"data\n")
    assert not _fcl_hits(fcl_octree(data), [0.0, 0.0, 0.0], 1.0)


def test_bad_inputs_raise(tmp_path) -> None:
    with pytest.raises(BrrtInputError, match="non-finite"):
        octree_bytes(np.array([[0.0, np.inf, 0.0]]), RES)
    with pytest.raises(BrrtInputError, match="within"):
        octree_bytes(np.array([[1e6, 0.0, 0.0]]), RES)
    with pytest.raises(BrrtInputError, match="resolution"):
        octree_bytes(np.zeros((1, 3)), 0.0)
    data = octree_bytes(np.zeros((1, 3)), RES)
    with pytest.raises(BrrtInputError, match="does not match"):
        fcl_octree(data, 0.1)
    with pytest.raises(BrrtInputError, match="not an OctoMap"):
        parse_octree(b"hello\n")
    with pytest.raises(BrrtInputError, match="nodes"):
        octree_leaves(data.replace(b"size 17", b"size 18"))
    with pytest.raises(BrrtInputError, match="truncated"):
        octree_leaves(data[:-2])
    with pytest.raises(BrrtInputError, match="not found"):
        fcl_octree(tmp_path / "missing.bt")
