import numpy as np

from brrt.planning.nearest import NearestIndex


def test_nearest_and_k_nearest_match_brute_force_and_reuse_scores():
    rng = np.random.default_rng(0)
    idx = NearestIndex(500)
    pts = rng.uniform(-1, 1, (400, 3))
    for p in pts[:5]:
        idx.add(tuple(p))  # tuples and arrays both accepted
    for p in pts[5:]:
        idx.add(p)
    assert len(idx) == 400 and np.array_equal(idx.points[:400], pts)
    for q in rng.uniform(-1, 1, (50, 3)):
        d = np.linalg.norm(pts - q, axis=1)
        order = np.argsort(d, kind="stable")
        assert idx.nearest(q) == order[0]
        for k in (1, 3, 7):
            assert idx.k_nearest(q, k) == order[:k].tolist()
        idx.nearest(q)
        assert idx.k_nearest_last(3) == order[:3].tolist()
    assert idx.k_nearest(pts[0], 1000) == list(range(400))  # k >= n: every index, in index order
    idx.nearest(pts[0])
    assert idx.k_nearest_last(1000) == idx.k_nearest_last(400) == list(range(400))


def test_index_grows_past_its_first_block_and_stops_at_capacity():
    import pytest

    rng = np.random.default_rng(1)
    idx = NearestIndex(3000)
    pts = rng.uniform(-1, 1, (3000, 3))
    for p in pts:
        idx.add(p)
    assert idx._size >= 3000 and np.array_equal(idx.points[:3000], pts)  # grown from 1024 by doubling
    for q in rng.uniform(-1, 1, (20, 3)):
        order = np.argsort(np.linalg.norm(pts - q, axis=1), kind="stable")
        assert idx.nearest(q) == order[0]
        assert idx.nearest_h(np.append(q, 1.0)) == order[0]
        assert idx.k_nearest(q, 3) == order[:3].tolist()
    with pytest.raises(IndexError):
        idx.add(pts[0])
