"""Nearest-neighbour index over a growing tree of 3D points, preallocated and vectorised.

Squared distances to a query q are ranked as ``|p|^2 - 2 p.q`` (one BLAS mat-vec over the whole tree with the
homogeneous query ``(q, 1)``, ``|p|^2`` cached per point), then the few winners' exact distances are recomputed.
This is a few microseconds for trees of thousands of vertices, far below a per-node Python loop, and below a
KD-tree's per-query Python overhead up to ~2e4 vertices (the planner's default iteration budget).
"""

from __future__ import annotations

import numpy as np


class NearestIndex:
    """Points appended one at a time into ``(capacity, 3)`` arrays, allocated small and doubled when full (a
    search that stops at its first path after a hundred vertices never pays for a 200k-vertex buffer);
    ``capacity`` is the hard limit.

    Each point ``p`` is also stored as the row ``(-2 p, |p|^2)`` of a ``(size, dim + 1)`` matrix, so that one
    mat-vec with the homogeneous query ``(q, 1)`` gives every score ``|p|^2 - 2 p.q`` (``|p - q|^2 - |q|^2``):
    one numpy call, not two, for what is at small tree sizes mostly call overhead. :meth:`nearest_h` and
    :meth:`k_nearest_h` take that homogeneous query directly.
    """

    def __init__(self, capacity: int, dim: int = 3) -> None:
        self.capacity = int(capacity)
        self._dim = int(dim)
        self.n = 0
        self._alloc(min(self.capacity, 1024))

    def _alloc(self, size: int) -> None:
        old_n, dim = self.n, self._dim
        points = np.empty((size, dim), dtype=np.float64)
        aug = np.empty((size, dim + 1), dtype=np.float64)
        if old_n:
            points[:old_n] = self.points[:old_n]
            aug[:old_n] = self._aug[:old_n]
        self.points, self._aug = points, aug
        self._scores = np.empty(size, dtype=np.float64)
        self._size = size

    def __len__(self) -> int:
        return self.n

    def add(self, p: np.ndarray) -> int:
        i = self.n
        if i >= self._size:
            if i >= self.capacity:
                raise IndexError("NearestIndex is full")
            self._alloc(min(self.capacity, 2 * self._size))
        if self._dim == 3:  # plain floats: no temporary arrays
            x, y, z = float(p[0]), float(p[1]), float(p[2])
            self.points[i] = (x, y, z)
            self._aug[i] = (-2.0 * x, -2.0 * y, -2.0 * z, x * x + y * y + z * z)
        else:
            self.points[i] = p
            row = self.points[i]
            self._aug[i, :-1] = row * -2.0
            self._aug[i, -1] = float(row @ row)
        self.n = i + 1
        return i

    def homogeneous(self, q: np.ndarray) -> np.ndarray:
        """``(q, 1)``: the query form of :meth:`nearest_h` / :meth:`k_nearest_h`."""
        return np.append(np.asarray(q, dtype=np.float64), 1.0)

    def _score_h(self, qh: np.ndarray) -> np.ndarray:
        n = self.n
        return np.matmul(self._aug[:n], qh, out=self._scores[:n])

    def nearest_h(self, qh: np.ndarray) -> int:
        """:meth:`nearest` of the homogeneous query ``qh = (q, 1)``."""
        return int(np.matmul(self._aug[:self.n], qh, out=self._scores[:self.n]).argmin())

    def k_nearest_h(self, qh: np.ndarray, k: int) -> list[int]:
        """:meth:`k_nearest` of the homogeneous query ``qh = (q, 1)``."""
        n = self.n
        if k >= n:
            return list(range(n))
        return self._k_best(self._score_h(qh), k)

    def nearest(self, q: np.ndarray) -> int:
        """Index of the point nearest to ``q`` (ties: lowest index)."""
        return self.nearest_h(self.homogeneous(q))

    def k_nearest(self, q: np.ndarray, k: int) -> list[int]:
        """Indices of the ``k`` nearest points to ``q``, nearest first (ties: lowest index); when ``k >= n``, every
        index in index order (the planner's rewiring visits all of them, and the order it visits them in is the
        tree's insertion order: no sort is paid for)."""
        return self.k_nearest_h(self.homogeneous(q), k)

    def k_nearest_last(self, k: int) -> list[int]:
        """:meth:`k_nearest` of the query of the last :meth:`nearest` call, reusing its scores (one pass over the
        tree instead of two when the planner's new point is the sample itself). Valid only until the next
        :meth:`add`, :meth:`nearest` or :meth:`k_nearest` call."""
        n = self.n
        if k >= n:
            return list(range(n))
        return self._k_best(self._scores[:n], k)

    @staticmethod
    def _k_best(s: np.ndarray, k: int) -> list[int]:
        if k <= 4:  # k tiny: repeated argmin beats argpartition (the scores are scratch)
            out = []
            for _ in range(k):
                i = int(s.argmin())
                out.append(i)
                s[i] = np.inf
            return out
        idx = np.argpartition(s, k - 1)[:k]
        return idx[np.argsort(s[idx], kind="stable")].tolist()
