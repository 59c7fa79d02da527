"""benchmarks/finetune_problems.py: the augmented dataset keeps the stage's problems as they were and gives each
new problem its own scene's grid and its medoid run's labels in the stage's frame."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.geometry.voxel_grid import GridSpec
from brrt.labelling.dataset import LabelEntry, build_label_dataset

SPEC = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))


@pytest.fixture(scope="module")
def fp(benchmark_module):
    return benchmark_module("finetune_problems")


def _stage(rng: np.random.Generator):
    grids = {sid: rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32) for sid in ("train-a-0000", "train-b-0000")}
    entries = [
        LabelEntry(problem_id=f"{sid}-00{i}", scene_id=sid, family=sid.split("-")[1],
                   start=rng.uniform(-0.5, 0.5, 3).tolist(), goal=rng.uniform(-0.5, 0.5, 3).tolist(),
                   labels=rng.uniform(-0.5, 0.9, (3, 3)), label_clearance=rng.uniform(0, 0.05, 3),
                   path_length=1.0, tree_size=10)
        for sid in grids for i in range(2)
    ]  # fmt: skip
    return build_label_dataset(entries, grids, SPEC, 3), grids


def _record(rng: np.random.Generator, solved: bool) -> dict:
    runs = [{"run": r, "labels": rng.uniform(-0.5, 0.9, (3, 3)).tolist(), "clearance": [0.01, 0.02, 0.03],
             "s": [0.1, 0.3, 0.5], "path_length": 1.5 + r} for r in range(3)] if solved else []  # fmt: skip
    return {"runs": {"raw": runs}, "raw": runs[1]["labels"] if solved else None}


def test_augmented_appends_new_problems_in_old_and_new_scenes(fp):
    rng = np.random.default_rng(0)
    ds, grids = _stage(rng)
    new_grid = rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32)
    problems = [
        {"id": "train-b-0000-x000", "scene": "train-b-0000", "family": "b", "start": [0.1, 0.2, 0.3],
         "goal": [0.3, -0.2, 0.5]},
        {"id": "train-a-0000-x000", "scene": "train-a-0000", "family": "a", "start": [0.0, 0.1, 0.2],
         "goal": [0.2, 0.1, 0.6]},  # no run solved it: left out
        {"id": "s11:train-a-0000-000", "scene": "train-a-0000", "key_scene": "s11:train-a-0000", "family": "a",
         "start": [-0.1, 0.0, 0.4], "goal": [0.2, 0.3, 0.4]},  # a new scene of the same name as a stage scene
    ]  # fmt: skip
    rec = {problems[0]["id"]: _record(rng, True), problems[1]["id"]: _record(rng, False),
           problems[2]["id"]: _record(rng, True)}  # fmt: skip
    big, kept = fp.augmented(ds, problems, rec, SPEC, {"s11:train-a-0000": new_grid})
    assert [p["id"] for p in kept] == [problems[0]["id"], problems[2]["id"]]
    assert len(big) == len(ds) + 2
    # the stage's problems are untouched
    for k in ("inputs", "targets", "grid_index", "problem_ids", "families"):
        assert np.array_equal(getattr(big, k)[: len(ds)], getattr(ds, k)), k
    assert np.array_equal(big.grids[: len(ds.grids)], ds.grids)
    # a new problem in a stage scene shares that scene's grid; one in a new scene gets a grid row of its own
    assert np.array_equal(big.grid(len(ds)), grids["train-b-0000"])
    assert big.scene_ids.tolist() == [*ds.scene_ids.tolist(), "s11:train-a-0000"]
    assert np.array_equal(big.grid(len(ds) + 1), new_grid)
    # the medoid run's labels and the problem's ends, in the stage's normalized frame
    assert np.allclose(big.labels_m()[len(ds)], rec[problems[0]["id"]]["raw"], atol=1e-6)
    assert np.allclose(big.starts_goals_m()[len(ds) + 1], [problems[2]["start"], problems[2]["goal"]], atol=1e-6)
    assert big.problem_ids.tolist()[-2:] == [problems[0]["id"], problems[2]["id"]]  # ids are not truncated
    assert big.label_clearance[len(ds)].tolist() == pytest.approx([0.01, 0.02, 0.03])
