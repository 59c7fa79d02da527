"""Small hand-made meshes for the sensing tests (independent of brrt.geometry.meshing)."""

from __future__ import annotations

import numpy as np
import pytest

_BOX_FACES = np.array(
    [[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
     [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]],
    dtype=np.int64,
)  # fmt: skip


def box_mesh(center, size):
    """Axis-aligned closed box: (V (8, 3), F (12, 3))."""
    idx = np.arange(8)
    bits = np.stack([idx & 1, (idx >> 1) & 1, (idx >> 2) & 1], axis=1).astype(np.float64)
    v = (bits - 0.5) * np.asarray(size, dtype=np.float64) + np.asarray(center, dtype=np.float64)
    return v, _BOX_FACES.copy()


def cylinder_mesh(center, radius, height, segments=32):
    """Closed cylinder with its axis along z: (V, F)."""
    th = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack([radius * np.cos(th), radius * np.sin(th)], axis=1)
    top = np.column_stack([ring, np.full(segments, 0.5 * height)])
    bot = np.column_stack([ring, np.full(segments, -0.5 * height)])
    v = np.vstack([top, bot, [[0, 0, 0.5 * height], [0, 0, -0.5 * height]]]) + np.asarray(center, float)
    j = np.arange(segments)
    jn = (j + 1) % segments
    ct, cb = 2 * segments, 2 * segments + 1
    faces = np.concatenate(
        [
            np.stack([j, segments + j, segments + jn], 1),
            np.stack([j, segments + jn, jn], 1),
            np.stack([np.full(segments, ct), j, jn], 1),
            np.stack([np.full(segments, cb), segments + jn, segments + j], 1),
        ]
    )
    return v, faces.astype(np.int64)


@pytest.fixture(scope="session")
def link_scene():
    """An orange-tagged cylinder 'robot link' among grey/blue boxes, about 1.6 m from the camera, standing on
    the table (so link and table touch).

    The default camera sits at (2, 0, 1.2) pitched down 45 deg, so its axis hits the ground near x = 0.8.
    """
    link = [("link", *cylinder_mesh((0.8, 0.0, 0.25), 0.06, 0.5))]
    boxes = [
        ("table", *box_mesh((0.8, 0.0, -0.05), (1.2, 1.4, 0.1))),
        ("box_left", *box_mesh((0.75, 0.25, 0.15), (0.2, 0.2, 0.3))),
        ("box_right", *box_mesh((0.85, -0.22, 0.1), (0.15, 0.25, 0.2))),
        ("box_back", *box_mesh((0.5, 0.0, 0.2), (0.1, 0.5, 0.4))),
    ]
    return boxes, link
