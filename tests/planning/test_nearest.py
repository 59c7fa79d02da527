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
    assert idx.k_nearest(pts[0], 1000) == list(range(400))
