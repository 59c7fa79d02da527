"""The label dataset: shapes, the normalized frame, deterministic bytes, the reader's checks."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.voxel_grid import GridSpec
from brrt.labelling.dataset import LabelEntry, LabelFrame, build_label_dataset, load_label_dataset, save_label_dataset

SPEC = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))


def _entries(rng: np.random.Generator) -> tuple[list[LabelEntry], dict[str, np.ndarray]]:
    grids = {sid: rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32) for sid in ("sA", "sB")}
    entries = []
    for i, sid in enumerate(["sA", "sA", "sB"]):
        entries.append(
            LabelEntry(
                problem_id=f"p{i}", scene_id=sid, family=["fam1", "fam1", "fam2"][i],
                start=rng.uniform(-0.5, 0.5, 3).tolist(), goal=rng.uniform(-0.5, 0.5, 3).tolist(),
                labels=rng.uniform(-0.5, 0.9, (3, 3)), label_clearance=rng.uniform(0, 0.05, 3),
                path_length=1.0 + i, tree_size=10 * (i + 1),
            )
        )  # fmt: skip
    return entries, grids


def test_shapes_grid_sharing_and_round_trip(tmp_path):
    entries, grids = _entries(np.random.default_rng(0))
    ds = build_label_dataset(entries, grids, SPEC, 3, {"split": "train"})
    save_label_dataset(ds, tmp_path / "train")
    back = load_label_dataset(tmp_path, split="train")
    assert back.grids.shape == (2, 32, 32, 32) and back.grids.dtype == np.float32
    assert back.grid_index.tolist() == [0, 0, 1] and back.scene_ids.tolist() == ["sA", "sB"]
    assert np.array_equal(back.grid(2), grids["sB"]) and np.array_equal(back.grid(1), grids["sA"])
    assert back.inputs.shape == (3, 6) and back.targets.shape == (3, 9) and back.inputs.dtype == np.float32
    assert back.problem_ids.tolist() == ["p0", "p1", "p2"] and back.families.tolist() == ["fam1", "fam1", "fam2"]
    assert back.n_labels == 3 and len(back) == 3 and back.meta["split"] == "train"
    assert back.tree_size.tolist() == [10, 20, 30] and back.path_length.tolist() == [1.0, 2.0, 3.0]
    # the metre values come back (float32 storage: well under a micrometre)
    assert np.allclose(back.labels_m(), np.stack([e.labels for e in entries]), atol=1e-6)
    sg = back.starts_goals_m()
    assert np.allclose(sg[:, 0], [e.start for e in entries], atol=1e-6)
    assert np.allclose(sg[:, 1], [e.goal for e in entries], atol=1e-6)
    assert np.allclose(back.label_clearance, np.stack([e.label_clearance for e in entries]))


def test_frame_maps_the_grid_box_to_unit_cube_and_round_trips():
    frame = LabelFrame.from_grid_spec(SPEC)
    assert frame.centre == pytest.approx((0.0, 0.0, 0.4)) and frame.half_extent == pytest.approx(0.96)
    corners = np.stack([SPEC.lo, SPEC.hi])
    assert np.allclose(frame.normalize(corners), [[-1, -1, -1], [1, 1, 1]])
    P = np.random.default_rng(1).uniform(-2, 2, (7, 9))  # three xyz triples per row
    assert np.allclose(frame.denormalize(frame.normalize(P)), P, atol=1e-12)
    assert np.allclose(frame.normalize(frame.denormalize(P)), P, atol=1e-12)
    assert np.allclose(frame.normalize(P)[:, 3:6], (P[:, 3:6] - [0, 0, 0.4]) / 0.96)
    with pytest.raises(BrrtInputError, match="multiple of 3"):
        frame.normalize(np.zeros((2, 4)))


def test_bytes_are_deterministic(tmp_path):
    entries, grids = _entries(np.random.default_rng(2))
    for name in ("a", "b"):
        save_label_dataset(build_label_dataset(entries, grids, SPEC, 3, {"split": "eval"}), tmp_path / name)
    for f in ("labels.npz", "meta.json"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    with zipfile.ZipFile(tmp_path / "a" / "labels.npz") as zf:  # no wall-clock timestamps inside
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_empty_split_and_reader_errors(tmp_path):
    ds = build_label_dataset([], {}, SPEC, 3)
    save_label_dataset(ds, tmp_path / "empty")
    back = load_label_dataset(tmp_path / "empty")
    assert len(back) == 0 and back.targets.shape == (0, 9) and back.grids.shape == (0, 32, 32, 32)
    with pytest.raises(BrrtInputError, match="not a label dataset"):
        load_label_dataset(tmp_path / "missing")
    (tmp_path / "empty" / "meta.json").write_text('{"format": "other"}')
    with pytest.raises(BrrtInputError, match="metadata"):
        load_label_dataset(tmp_path / "empty")
    entries, grids = _entries(np.random.default_rng(3))
    with pytest.raises(BrrtInputError, match="no grid for scene 'sB'"):
        build_label_dataset(entries, {"sA": grids["sA"]}, SPEC, 3)
