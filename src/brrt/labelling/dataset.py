"""The expert label dataset (stage ``label_expert``): grids, start/goal inputs and bottleneck targets.

One directory per split (``data/labels/train/``, ``data/labels/eval/``), each holding

``labels.npz`` (a zip of ``.npy`` members with fixed timestamps: same content, same bytes)

=================  ==================  ===========================================================================
key                shape, dtype        content
=================  ==================  ===========================================================================
``grids``          (S, 32, 32, 32) f4  the sensed occupancy grid of each scene (synth_scenes' ``grid.npy``; axes
                                       x, y, z of the base frame), stored once per scene
``scene_ids``      (S,) str            the scene of each grid
``grid_index``     (N,) i8             row of ``grids`` for each problem (problems of a scene share its grid)
``inputs``         (N, 6) f4           start xyz, goal xyz, *normalized*
``targets``        (N, 3k) f4          the k bottleneck points (ordered start to goal) xyz..., *normalized*
``problem_ids``    (N,) str            problem ids (synth_scenes' ``problems.json``)
``families``       (N,) str            scene family of each problem
``label_clearance`` (N, k) f8          clearance (m) of each label on the expert path
``path_length``    (N,) f8             length (m) of the expert path that gave the labels
``tree_size``      (N,) i8             expert RRT* tree size at its first path
=================  ==================  ===========================================================================

``meta.json``: format/version, split, counts, the normalized frame, the labelling settings, failures.

Normalized frame: the grid's box mapped to [-1, 1]: ``x_n = (x - centre) / half_extent`` with ``centre`` the grid
box's centre and ``half_extent`` half its (largest) side, one scalar so directions and distance ratios are
preserved. Points outside the grid box map outside [-1, 1]. :meth:`LabelFrame.denormalize` maps predictions back
to metres in the base frame.
"""

from __future__ import annotations

import io
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from brrt.atomic import atomic_directory, atomic_write_bytes, atomic_write_json, read_json
from brrt.errors import BrrtInputError
from brrt.geometry.voxel_grid import GridSpec

FORMAT = "brrt-labels"
VERSION = 1
NPZ_NAME = "labels.npz"
META_NAME = "meta.json"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_KEYS = (
    "grids", "scene_ids", "grid_index", "inputs", "targets", "problem_ids", "families",
    "label_clearance", "path_length", "tree_size",
)  # fmt: skip
ARRAY_DOC = {
    "grids": "(S, X, Y, Z) float32 sensed occupancy grid per scene, in [-1, 1] (2p - 1, unknown 0); axes x, y, z",
    "scene_ids": "(S,) scene id of each grid",
    "grid_index": "(N,) int64 row of grids for each problem",
    "inputs": "(N, 6) float32 start xyz, goal xyz in the normalized frame",
    "targets": "(N, 3k) float32 bottleneck points ordered start to goal, xyz each, in the normalized frame",
    "problem_ids": "(N,) problem id",
    "families": "(N,) scene family",
    "label_clearance": "(N, k) float64 clearance (m) of each label on the expert path",
    "path_length": "(N,) float64 expert path length (m)",
    "tree_size": "(N,) int64 expert tree size at its first path",
}


# ------------------------------------------------------------------------------------------------ the frame
@dataclass(frozen=True)
class LabelFrame:
    """``x_n = (x - centre) / half_extent`` applied to every xyz triple of an array whose last axis is 3m."""

    centre: tuple[float, float, float]
    half_extent: float

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.centre)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise BrrtInputError(f"label frame centre: expected 3 finite numbers, got {self.centre!r}")
        h = float(self.half_extent)
        if not (math.isfinite(h) and h > 0):
            raise BrrtInputError(f"label frame half_extent: must be positive, got {self.half_extent!r}")
        object.__setattr__(self, "centre", c)
        object.__setattr__(self, "half_extent", h)

    @classmethod
    def from_grid_spec(cls, spec: GridSpec) -> "LabelFrame":
        lo, hi = spec.lo, spec.hi
        return cls(tuple((0.5 * (lo + hi)).tolist()), float(0.5 * np.max(hi - lo)))

    def _xyz(self, points: Any) -> tuple[np.ndarray, tuple[int, ...]]:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] % 3 != 0 or p.shape[-1] == 0:
            raise BrrtInputError(f"label frame: last axis must hold xyz triples (a multiple of 3), got shape {p.shape}")
        return p.reshape(*p.shape[:-1], p.shape[-1] // 3, 3), p.shape

    def normalize(self, points_m: Any) -> np.ndarray:
        """Metres (base frame) to the normalized frame; float64, same shape."""
        q, shape = self._xyz(points_m)
        return ((q - np.asarray(self.centre)) / self.half_extent).reshape(shape)

    def denormalize(self, points_n: Any) -> np.ndarray:
        """The normalized frame back to metres (base frame); float64, same shape."""
        q, shape = self._xyz(points_n)
        return (q * self.half_extent + np.asarray(self.centre)).reshape(shape)

    def to_dict(self) -> dict[str, Any]:
        return {"centre": list(self.centre), "half_extent": self.half_extent}

    @classmethod
    def from_dict(cls, d: Any, where: str = "label frame") -> "LabelFrame":
        if not isinstance(d, Mapping) or "centre" not in d or "half_extent" not in d:
            raise BrrtInputError(f"{where}: expected an object with 'centre' and 'half_extent'")
        return cls(tuple(d["centre"]), d["half_extent"])


# ------------------------------------------------------------------------------------------------ dataset
@dataclass(frozen=True)
class LabelEntry:
    """One labelled problem, in metres (the writer normalizes)."""

    problem_id: str
    scene_id: str
    family: str
    start: Sequence[float]
    goal: Sequence[float]
    labels: np.ndarray  # (k, 3)
    label_clearance: np.ndarray  # (k,)
    path_length: float
    tree_size: int


@dataclass(frozen=True, eq=False)
class LabelDataset:
    """The arrays of ``labels.npz`` (see the module docstring), the frame and ``meta.json``."""

    grids: np.ndarray
    scene_ids: np.ndarray
    grid_index: np.ndarray
    inputs: np.ndarray
    targets: np.ndarray
    problem_ids: np.ndarray
    families: np.ndarray
    label_clearance: np.ndarray
    path_length: np.ndarray
    tree_size: np.ndarray
    frame: LabelFrame
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(len(self.inputs))

    @property
    def n_labels(self) -> int:
        return int(self.targets.shape[1] // 3)

    def normalize(self, points_m: Any) -> np.ndarray:
        return self.frame.normalize(points_m)

    def denormalize(self, points_n: Any) -> np.ndarray:
        return self.frame.denormalize(points_n)

    def grid(self, i: int) -> np.ndarray:
        """The grid of problem ``i``."""
        return self.grids[int(self.grid_index[i])]

    def starts_goals_m(self) -> np.ndarray:
        """(N, 2, 3) start and goal in metres."""
        return self.denormalize(self.inputs).reshape(-1, 2, 3)

    def labels_m(self) -> np.ndarray:
        """(N, k, 3) bottleneck labels in metres, ordered start to goal."""
        return self.denormalize(self.targets).reshape(len(self), self.n_labels, 3)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in _KEYS}


def build_label_dataset(
    entries: Sequence[LabelEntry],
    grids: Mapping[str, np.ndarray],
    spec: GridSpec,
    n_labels: int,
    meta: Mapping[str, Any] | None = None,
) -> LabelDataset:
    """Assemble a :class:`LabelDataset`, in the order of ``entries``; scenes in order of first use."""
    frame = LabelFrame.from_grid_spec(spec)
    k = int(n_labels)
    scene_ids: list[str] = []
    row: dict[str, int] = {}
    for e in entries:
        if e.scene_id not in row:
            if e.scene_id not in grids:
                raise BrrtInputError(f"label dataset: no grid for scene {e.scene_id!r}")
            row[e.scene_id] = len(scene_ids)
            scene_ids.append(e.scene_id)
    shape = tuple(spec.shape)
    G = np.zeros((len(scene_ids), *shape), dtype=np.float32)
    for i, sid in enumerate(scene_ids):
        g = np.asarray(grids[sid])
        if g.shape != shape:
            raise BrrtInputError(f"label dataset: grid of scene {sid!r} has shape {g.shape}, expected {shape}")
        G[i] = g
    n = len(entries)
    inputs = np.zeros((n, 6))
    targets = np.zeros((n, 3 * k))
    clear = np.zeros((n, k))
    for i, e in enumerate(entries):
        lab = np.asarray(e.labels, dtype=np.float64)
        if lab.shape != (k, 3):
            raise BrrtInputError(f"label dataset: problem {e.problem_id!r} has labels of shape {lab.shape}, "
                                 f"expected ({k}, 3)")
        inputs[i, :3], inputs[i, 3:] = e.start, e.goal
        targets[i] = lab.reshape(-1)
        clear[i] = np.asarray(e.label_clearance, dtype=np.float64)
    m = dict(meta or {})
    return LabelDataset(
        grids=G,
        scene_ids=np.array(scene_ids, dtype=str).reshape(-1),
        grid_index=np.array([row[e.scene_id] for e in entries], dtype=np.int64),
        inputs=frame.normalize(inputs).astype(np.float32),
        targets=frame.normalize(targets).astype(np.float32),
        problem_ids=np.array([e.problem_id for e in entries], dtype=str).reshape(-1),
        families=np.array([e.family for e in entries], dtype=str).reshape(-1),
        label_clearance=clear,
        path_length=np.array([float(e.path_length) for e in entries], dtype=np.float64),
        tree_size=np.array([int(e.tree_size) for e in entries], dtype=np.int64),
        frame=frame,
        meta={**m, "grid": spec.to_dict()},
    )


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """A ``.npz`` (deflated zip of ``.npy`` members) with fixed timestamps: same arrays, same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue(), compresslevel=6)
    return buf.getvalue()


def _meta_json(ds: LabelDataset) -> dict[str, Any]:
    return {
        **ds.meta,
        "format": FORMAT,
        "version": VERSION,
        "n_problems": len(ds),
        "n_scenes": int(len(ds.grids)),
        "n_labels": ds.n_labels,
        "frame": {**ds.frame.to_dict(), "rule": "x_n = (x - centre) / half_extent (metres, base frame)"},
        "arrays": ARRAY_DOC,
    }


def save_label_dataset(ds: LabelDataset, out_dir: str | Path, *, atomic: bool = True) -> Path:
    """Write ``labels.npz`` and ``meta.json`` into ``out_dir`` (replaced whole when ``atomic``)."""
    out_dir = Path(out_dir)
    if atomic:
        with atomic_directory(out_dir) as tmp:
            save_label_dataset(ds, tmp, atomic=False)
        return out_dir
    atomic_write_bytes(out_dir / NPZ_NAME, npz_bytes(ds.arrays()))
    atomic_write_json(out_dir / META_NAME, _meta_json(ds))
    return out_dir


def load_label_dataset(path: str | Path, split: str | None = None) -> LabelDataset:
    """Read a split directory written by :func:`save_label_dataset` (``path/split`` when ``split`` is given)."""
    d = Path(path) / split if split is not None else Path(path)
    npz, meta_path = d / NPZ_NAME, d / META_NAME
    if not npz.is_file() or not meta_path.is_file():
        raise BrrtInputError(f"{d}: not a label dataset (needs {NPZ_NAME} and {META_NAME}; run the label_expert stage)")
    meta = read_json(meta_path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise BrrtInputError(f"{meta_path}: not a {FORMAT} metadata file")
    if meta.get("version") != VERSION:
        raise BrrtInputError(f"{meta_path}: version {meta.get('version')!r}, this reader knows {VERSION}")
    frame = LabelFrame.from_dict(meta.get("frame"), where=f"{meta_path} key 'frame'")
    try:
        with np.load(npz, allow_pickle=False) as z:
            missing = [k for k in _KEYS if k not in z.files]
            if missing:
                raise BrrtInputError(f"{npz}: missing arrays {missing}")
            arrays = {k: z[k] for k in _KEYS}
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise BrrtInputError(f"{npz}: not a valid .npz ({exc})") from exc
    n = len(arrays["inputs"])
    if arrays["inputs"].shape != (n, 6) or len(arrays["targets"]) != n or arrays["targets"].shape[1] % 3:
        raise BrrtInputError(f"{npz}: inconsistent shapes inputs {arrays['inputs'].shape}, "
                             f"targets {arrays['targets'].shape}")
    gi = arrays["grid_index"]
    if len(gi) != n or (n and (gi.min() < 0 or gi.max() >= len(arrays["grids"]))):
        raise BrrtInputError(f"{npz}: grid_index out of range for {len(arrays['grids'])} grids")
    return LabelDataset(**arrays, frame=frame, meta=meta)
