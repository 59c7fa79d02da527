"""benchmarks/label_sensed.py: the expert runs against the sensed OctoMap when asked, and the medoid predictions
take the first n runs only."""

from __future__ import annotations

import numpy as np

from brrt.geometry.octree import octree_bytes
from brrt.geometry.scene_io import save_scene
from brrt.planning.problem import BoxDomain
from tests.labelling.scenes import HOLE_CENTRE, TOOL_R, WORKSPACE, wall_with_hole

LE = {"step": 0.05, "max_iterations": 4000, "time_limit_s": 20.0, "p_goal": 0.1, "n_labels": 3, "min_separation": 0.1,
      "clearance_spacing": 0.005, "runs_per_problem": 2, "seed": 0}  # fmt: skip


def test_label_runs_plan_and_label_against_the_sensed_octree(benchmark_module, tmp_path, monkeypatch):
    ls = benchmark_module("label_shortcut")
    scene = wall_with_hole()
    save_scene(scene, tmp_path / "scene.json")
    # the sensed map: the wall's surface, every 1 cm, in a 2 cm OctoMap beside scene.json
    rng = np.random.default_rng(0)
    pts = [np.asarray(o.pose.position) - np.asarray(o.shape.size) / 2
           + rng.random((int(np.prod(np.maximum(np.asarray(o.shape.size) / 0.01, 1))), 3)) * np.asarray(o.shape.size)
           for o in scene.obstacles]  # fmt: skip
    (tmp_path / "octree.bt").write_bytes(octree_bytes(np.concatenate(pts), 0.02))
    monkeypatch.setitem(ls._CACHE, "reach", BoxDomain(np.asarray(WORKSPACE[0]), np.asarray(WORKSPACE[1])))
    problem = {"id": "p0", "scene": "wall", "start": [0.3, 0.0, 0.3], "goal": [0.7, 0.0, 0.3]}
    job = {"problem": problem, "label_expert": LE, "tool_radius": TOOL_R, "scene_path": str(tmp_path / "scene.json"),
           "reach_map": str(tmp_path / "none.npz"), "seed": 1000, "kinds": ["raw"]}  # fmt: skip
    out = {w: ls.label_runs({**job, "world": w}) for w in ("sensed", "geometry")}
    assert ls.label_runs(job)["raw"] == out["geometry"]["raw"]  # the default world is the exact geometry
    for w, r in out.items():
        assert len(r["runs"]["raw"]) == 2, w  # both runs solve, through the hole
        assert np.min(np.linalg.norm(np.asarray(r["raw"]) - HOLE_CENTRE, axis=1)) < 0.12, w
    # the same seeds, other worlds: other clearances (the octree's voxels are not the wall's boxes)
    cs = [np.asarray(out[w]["runs"]["raw"][0]["clearance"]) for w in ("sensed", "geometry")]
    assert not np.allclose(cs[0], cs[1])


def test_medoid_predictions_take_the_first_n_runs(benchmark_module):
    mod = benchmark_module("label_sensed")
    lab = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.4, 0.0, 0.0]]
    far = [[1.0, 1.0, 1.0], [1.2, 1.0, 1.0], [1.4, 1.0, 1.0]]
    run = {"clearance": [0.01] * 3, "s": [0.1, 0.3, 0.5], "path_length": 0.6}
    rec = {"a": {"runs": {"raw": [{"run": 0, "labels": lab, **run}, {"run": 3, "labels": far, **run}]}},
           "b": {"runs": {"raw": [{"run": 2, "labels": far, **run}]}}}  # fmt: skip
    one = mod.medoid_predictions(rec, ["a", "b"], np.array([0, 1]), 1, 3, 0.1)
    assert list(one) == [0] and np.allclose(one[0], lab)  # b's only run is its third: not among the first one
    four = mod.medoid_predictions(rec, ["a", "b"], np.array([0, 1]), 4, 3, 0.1)
    assert sorted(four) == [0, 1] and np.allclose(four[1], far)


def test_grid_octree_tiles_the_occupied_voxels(benchmark_module):
    ls = benchmark_module("label_shortcut")
    from brrt.planning.collision import OctreeChecker

    origin, v = np.array([-0.96, -0.96, -0.56]), 0.06
    grid = np.full((8, 8, 8), -1.0, dtype=np.float32)
    grid[3, 4, 5] = 1.0  # occupied
    grid[0, 0, 0] = 0.0  # unknown: free
    boxes = np.array([np.asarray(b) for b in ls.grid_octree(grid, origin, v).toBoxes()]).reshape(-1, 6)
    assert len(boxes) == 27 and np.allclose(boxes[:, 3], 0.02)
    lo, hi = origin + np.array([3, 4, 5]) * v, origin + np.array([4, 5, 6]) * v
    assert np.allclose(boxes[:, :3].min(0) - 0.01, lo) and np.allclose(boxes[:, :3].max(0) + 0.01, hi)
    checker = OctreeChecker(ls.grid_octree(grid, origin, v), 0.01)
    centre = 0.5 * (lo + hi)
    assert not checker.point_free(centre) and checker.point_free(origin + 0.5 * v)  # the unknown voxel is free
    # 0.13 m above the centre: 0.10 m above the voxel, less the 0.01 m tool radius
    assert abs(checker.clearance(centre + np.array([0.0, 0.0, 0.13])) - 0.09) < 0.005
    try:
        ls.grid_octree(grid, origin + 0.005, v)
    except ValueError as e:
        assert "leaf lattice" in str(e)
    else:
        raise AssertionError("an origin off the leaf lattice must raise")
