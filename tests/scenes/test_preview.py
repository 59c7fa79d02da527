from __future__ import annotations

import numpy as np

from brrt.geometry.scene import Capsule, Obstacle, Pose, Scene, Sphere
from brrt.planning.collision import SceneChecker
from brrt.scenes.families import generate_scene
from brrt.scenes.preview import preview_scene_png, shape_triangles
from brrt.scenes.problems import sample_problems


def test_preview_writes_a_non_blank_png(tmp_path, params, reachable):
    import matplotlib.image as mpimg

    sc = generate_scene("narrow_circular", np.random.default_rng(0), params)
    probs = sample_problems(sc, 3, np.random.default_rng(0), checker=SceneChecker(sc, 0.05), reachable=reachable,
                            tool_radius=0.05)
    out = preview_scene_png(sc, tmp_path / "sub" / "scene.png", probs, dpi=40)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(out)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert img[..., :3].std() > 0.05  # something drawn, not a blank canvas
    red = (img[..., 0] > 0.8) & (img[..., 1] < 0.2) & (img[..., 2] < 0.2)
    assert red.sum() > 20  # the passage stars


def test_shape_triangles_cover_the_shape():
    cap = Obstacle("c", Capsule(0.1, 0.4), Pose((1.0, 2.0, 3.0)))
    V, F = shape_triangles(cap)
    assert F.max() < len(V)
    np.testing.assert_allclose(V.min(axis=0), [0.9, 1.9, 2.7], atol=2e-3)
    np.testing.assert_allclose(V.max(axis=0), [1.1, 2.1, 3.3], atol=2e-3)
    V, _ = shape_triangles(Obstacle("s", Sphere(0.2)))
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 0.2, atol=1e-5)
    Scene((cap,))  # a valid scene of what was drawn
