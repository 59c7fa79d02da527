"""OctoMap octrees of a (filtered) point cloud, for collision checking with python-fcl or coal.

:func:`octree_bytes` writes OctoMap's binary ``.bt`` format itself (vectorised with numpy, deterministic
bytes), because neither python-fcl nor coal can serialise one: ``coal.OcTree.tobytes()`` returns the leaf
boxes as raw doubles, not a ``.bt`` stream.

Format (OctoMap ``AbstractOccupancyOcTree::writeBinary`` / ``OccupancyOcTreeBase::writeBinaryNode``)::

    # Octomap OcTree binary file\\n
    id OcTree\\n
    size <number of nodes, root included>\\n
    res <resolution>\\n
    data\\n
    <binary tree>

The binary tree is written depth first (pre-order) from the root: each inner node writes 2 bytes holding
2 bits per child ``i`` (children 0-3 in the first byte, 4-7 in the second, child ``i % 4`` at bits
``2*(i % 4)`` and ``2*(i % 4) + 1``): bit pattern value 0 = unknown (no child), 1 = free leaf,
2 = occupied leaf, 3 = inner node; then the children that are inner nodes, in child order. Child ``i`` of a
node at level ``l`` (bit ``15 - l`` of the keys) has ``i = x_bit + 2*y_bit + 4*z_bit``. A point maps to the key
``floor(p / resolution) + 32768`` per axis (tree depth 16), so voxels are aligned to multiples of the
resolution around the world origin and the tree spans ``[-32768, 32768) * resolution`` on each axis.

Only occupied leaves are stored (no free space). Like OctoMap, nodes whose 8 children are all occupied
leaves are pruned into one occupied leaf (``prune=False`` keeps every depth-16 voxel, which is what
``coal.makeOctree`` builds).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np

from brrt.atomic import atomic_write_bytes
from brrt.errors import BrrtInputError

__all__ = [
    "TREE_DEPTH",
    "OctreeFile",
    "octree_bytes",
    "write_octree",
    "parse_octree",
    "octree_leaves",
    "fcl_octree",
    "coal_octree",
]

TREE_DEPTH = 16
_TREE_MAX_VAL = 1 << (TREE_DEPTH - 1)  # 32768
_FILE_HEADER = "# Octomap OcTree binary file"
_FREE, _OCCUPIED, _INNER = 1, 2, 3
# data of a tree whose root has 8 free children: fcl reads an empty data stream as garbage and a childless
# root as one occupied node covering all space, so an empty map is handed to fcl as "all free" instead.
_EMPTY_FCL_DATA = bytes([0x55, 0x55])

PathLike = Union[str, os.PathLike]


# ------------------------------------------------------------------------------------------ morton codes
def _spread3(v: np.ndarray) -> np.ndarray:
    """Spread the low 16 bits of ``v`` so that bit b moves to bit 3b."""
    x = v.astype(np.uint64) & np.uint64(0xFFFF)
    x = (x | (x << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x1249249249249249)
    return x


def _compact3(x: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_spread3`."""
    x = x.astype(np.uint64) & np.uint64(0x1249249249249249)
    x = (x | (x >> np.uint64(2))) & np.uint64(0x10C30C30C30C30C3)
    x = (x | (x >> np.uint64(4))) & np.uint64(0x100F00F00F00F00F)
    x = (x | (x >> np.uint64(8))) & np.uint64(0x1F0000FF0000FF)
    x = (x | (x >> np.uint64(16))) & np.uint64(0x1F00000000FFFF)
    x = (x | (x >> np.uint64(32))) & np.uint64(0xFFFF)
    return x.astype(np.int64)


def _morton(keys: np.ndarray) -> np.ndarray:
    """Morton code with x in the lowest bit of every triple, so the top triple is the root's child index."""
    return _spread3(keys[:, 0]) | (_spread3(keys[:, 1]) << np.uint64(1)) | (_spread3(keys[:, 2]) << np.uint64(2))


# ----------------------------------------------------------------------------------------------- writing
def _check_resolution(resolution: Any) -> float:
    try:
        r = float(resolution)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"octree resolution: expected a number, got {resolution!r}") from exc
    if not math.isfinite(r) or r <= 0.0:
        raise BrrtInputError(f"octree resolution: must be positive and finite, got {resolution!r}")
    return r


def _point_keys(points: Any, resolution: float) -> np.ndarray:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError("octree points: expected an (N, 3) array of numbers") from exc
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"octree points: expected shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise BrrtInputError("octree points: contains non-finite values")
    # OctoMap's coordToKey: (int) floor(resolution_factor * coordinate) + tree_max_val
    k = np.floor(p * (1.0 / resolution)) + _TREE_MAX_VAL
    if p.shape[0] and (k.min() < 0 or k.max() >= 2 * _TREE_MAX_VAL):
        raise BrrtInputError(
            f"octree points: coordinates must lie within ±{_TREE_MAX_VAL * resolution:g} m at resolution {resolution:g}"
        )
    return k.astype(np.int64)


def _tree_data(codes: np.ndarray, prune: bool) -> tuple[bytes, int]:
    """Binary tree data and node count for the occupied depth-16 voxels with unique Morton ``codes``."""
    # Bottom-up: per depth the kept nodes (codes at that depth) and their types.
    level_codes: list[np.ndarray] = [np.empty(0, np.uint64)] * (TREE_DEPTH + 1)
    level_types: list[np.ndarray] = [np.empty(0, np.uint8)] * (TREE_DEPTH + 1)
    cur_codes = codes
    cur_types = np.full(codes.size, _OCCUPIED, dtype=np.uint8)
    three = np.uint64(3)
    for depth in range(TREE_DEPTH, 0, -1):
        parents, inverse, counts = np.unique(cur_codes >> three, return_inverse=True, return_counts=True)
        if prune and depth > 1:
            n_occ = np.bincount(inverse, weights=(cur_types == _OCCUPIED), minlength=parents.size)
            collapse = (counts == 8) & (n_occ == 8)
        else:
            collapse = np.zeros(parents.size, dtype=bool)
        keep_child = ~collapse[inverse]
        level_codes[depth] = cur_codes[keep_child]
        level_types[depth] = cur_types[keep_child]
        cur_codes = parents
        cur_types = np.where(collapse, _OCCUPIED, _INNER).astype(np.uint8)
    # depth 0: the root, always an inner node (cur_codes == [0])

    # Child-field bytes of every inner node: sum of type << 2*(child % 4), split by child < 4.
    inner_depth, inner_code, inner_bytes = [], [], []
    for depth in range(0, TREE_DEPTH):
        ch_codes, ch_types = level_codes[depth + 1], level_types[depth + 1]
        parent = ch_codes >> three
        child = (ch_codes & np.uint64(7)).astype(np.int64)
        parents, inverse = np.unique(parent, return_inverse=True)
        field = ch_types.astype(np.int64) << (2 * (child % 4))
        lo_byte = np.bincount(inverse, weights=np.where(child < 4, field, 0), minlength=parents.size)
        hi_byte = np.bincount(inverse, weights=np.where(child >= 4, field, 0), minlength=parents.size)
        inner_depth.append(np.full(parents.size, depth, dtype=np.int64))
        inner_code.append(parents << np.uint64(3 * (TREE_DEPTH - depth)))  # pad to a depth-16 prefix
        inner_bytes.append(np.stack([lo_byte, hi_byte], axis=1).astype(np.uint8))
    depth_a = np.concatenate(inner_depth)
    code_a = np.concatenate(inner_code)
    bytes_a = np.concatenate(inner_bytes)
    # pre-order = sort by padded path code, ancestors (smaller depth) first on ties
    order = np.lexsort((depth_a, code_a))
    data = bytes_a[order].tobytes()
    n_nodes = 1 + sum(int(c.size) for c in level_codes[1:])
    return data, n_nodes


def _format_res(resolution: float) -> str:
    return repr(float(resolution))


def octree_bytes(points: Any, resolution: float, *, prune: bool = True) -> bytes:
    """OctoMap binary (``.bt``) content of the occupied voxels of ``points`` at ``resolution`` (m).

    Every voxel containing at least one point is an occupied leaf; nothing else is stored. Deterministic:
    the same points (in any order, any duplicates) and resolution give the same bytes. An empty cloud
    gives a header with ``size 0`` and no data, as OctoMap writes an empty tree.
    """
    r = _check_resolution(resolution)
    keys = _point_keys(points, r)
    header = f"{_FILE_HEADER}\nid OcTree\n"
    if keys.shape[0] == 0:
        return (header + f"size 0\nres {_format_res(r)}\ndata\n").encode("ascii")
    codes = np.unique(_morton(keys))
    data, n_nodes = _tree_data(codes, prune)
    return (header + f"size {n_nodes}\nres {_format_res(r)}\ndata\n").encode("ascii") + data


def write_octree(path: PathLike, points: Any, resolution: float, *, prune: bool = True) -> Path:
    """Write :func:`octree_bytes` to ``path`` atomically (temporary file + rename). Returns the path."""
    data = octree_bytes(points, resolution, prune=prune)
    return atomic_write_bytes(path, data)


# ----------------------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class OctreeFile:
    """A parsed ``.bt`` file: header fields and the raw binary tree data."""

    tree_id: str
    size: int
    resolution: float
    data: bytes


def _source_bytes(source: Any) -> tuple[bytes, str]:
    if isinstance(source, (bytes, bytearray, memoryview)):
        return bytes(source), "octree bytes"
    path = Path(source)
    try:
        return path.read_bytes(), str(path)
    except FileNotFoundError as exc:
        raise BrrtInputError(f"{path}: file not found") from exc


def parse_octree(source: Any) -> OctreeFile:
    """Parse the header of a ``.bt`` file (path or bytes), as OctoMap's ``readBinaryFileHeader`` does."""
    raw, where = _source_bytes(source)
    pos = 0

    def next_line() -> str:
        nonlocal pos
        end = raw.find(b"\n", pos)
        if end < 0:
            raise BrrtInputError(f"{where}: truncated OctoMap header")
        line = raw[pos:end]
        pos = end + 1
        try:
            return line.decode("ascii").rstrip("\r")
        except UnicodeDecodeError as exc:
            raise BrrtInputError(f"{where}: malformed OctoMap header") from exc

    first = next_line()
    if not first.startswith(_FILE_HEADER):
        raise BrrtInputError(f"{where}: not an OctoMap binary file (first line {first[:40]!r})")
    fields: dict[str, str] = {}
    while True:
        line = next_line()
        if line.startswith("#") or not line.strip():
            continue
        tok, _, value = line.partition(" ")
        if tok == "data":
            break
        if tok not in ("id", "size", "res"):
            raise BrrtInputError(f"{where}: unknown OctoMap header key {tok!r}")
        fields[tok] = value.strip()
    missing = [k for k in ("id", "size", "res") if k not in fields]
    if missing:
        raise BrrtInputError(f"{where}: OctoMap header lacks {missing}")
    if fields["id"] != "OcTree":
        raise BrrtInputError(f"{where}: tree id {fields['id']!r} is not 'OcTree'")
    try:
        size, res = int(fields["size"]), float(fields["res"])
    except ValueError as exc:
        raise BrrtInputError(f"{where}: bad 'size' or 'res' in OctoMap header") from exc
    if size < 0 or not math.isfinite(res) or res <= 0.0:
        raise BrrtInputError(f"{where}: bad 'size' {size} or 'res' {res} in OctoMap header")
    data = raw[pos:]
    if size == 0 and data:
        raise BrrtInputError(f"{where}: 'size 0' but {len(data)} data bytes")
    if size > 0 and len(data) < 2:
        raise BrrtInputError(f"{where}: 'size {size}' but no tree data")
    return OctreeFile(fields["id"], size, res, data)


def octree_leaves(source: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode the leaves of a ``.bt`` tree: ``(centers (M, 3), sizes (M,), occupied (M,) bool)``.

    Free leaves are returned too (``occupied`` False). Raises ``BrrtInputError`` on a truncated or
    inconsistent tree (node count different from the header's ``size``, trailing bytes).
    """
    f = parse_octree(source)
    where = "octree data"
    data = f.data
    leaf_code: list[int] = []
    leaf_depth: list[int] = []
    leaf_occ: list[bool] = []
    n_nodes = 0
    pos = 0
    if f.size:
        n_nodes = 1
        stack = [(0, 0)]  # (depth, code) of inner nodes still to read, in pre-order
        while stack:
            depth, code = stack.pop()
            if pos + 2 > len(data):
                raise BrrtInputError(f"{where}: truncated tree data")
            if depth >= TREE_DEPTH:
                raise BrrtInputError(f"{where}: tree deeper than {TREE_DEPTH}")
            bits = data[pos] | (data[pos + 1] << 8)
            pos += 2
            inner = []
            for i in range(8):
                t = (bits >> (2 * i)) & 3
                if t == 0:
                    continue
                n_nodes += 1
                c = (code << 3) | i
                if t == _INNER:
                    inner.append((depth + 1, c))
                else:
                    leaf_code.append(c)
                    leaf_depth.append(depth + 1)
                    leaf_occ.append(t == _OCCUPIED)
            stack.extend(reversed(inner))
    if pos != len(data):
        raise BrrtInputError(f"{where}: {len(data) - pos} trailing bytes after the tree")
    if n_nodes != f.size:
        raise BrrtInputError(f"{where}: header says {f.size} nodes, the tree has {n_nodes}")
    codes = np.asarray(leaf_code, dtype=np.uint64)
    depth = np.asarray(leaf_depth, dtype=np.int64)
    prefix = (np.stack([_compact3(codes >> np.uint64(a)) for a in range(3)], axis=1) if codes.size
              else np.zeros((0, 3), np.int64))
    sizes = f.resolution * np.exp2(TREE_DEPTH - depth)
    # OctoMap keyToCoord at depth d: (floor(key_offset / 2^(16-d)) + 0.5) * node_size, key_offset = key - 32768
    centers = (prefix - np.exp2(depth - 1)[:, None] + 0.5) * sizes[:, None]
    return centers.reshape(-1, 3), sizes, np.asarray(leaf_occ, dtype=bool)


def fcl_octree(source: Any, resolution: float | None = None):
    """A ``fcl.OcTree`` from a ``.bt`` file path or its bytes.

    ``resolution`` defaults to the header's; when given it must match it. python-fcl's ``OcTree(r, data)``
    reads only the tree data (OctoMap's ``readBinaryData``), so the header is parsed and stripped here. An
    empty map becomes a tree whose root has 8 free children (nothing collides with it).
    """
    import fcl

    f = parse_octree(source)
    if resolution is not None:
        r = _check_resolution(resolution)
        if not math.isclose(r, f.resolution, rel_tol=1e-9, abs_tol=0.0):
            raise BrrtInputError(f"octree resolution {r:g} does not match the file's {f.resolution:g}")
    data = f.data if f.size else _EMPTY_FCL_DATA
    # python-fcl converts ``data`` to a C++ vector<char> item by item, and ``char`` is signed: bytes above
    # 127 overflow, so the data goes in as a list of signed 8-bit ints.
    return fcl.OcTree(f.resolution, np.frombuffer(data, dtype=np.int8).tolist())


def coal_octree(source: Any):
    """A ``coal.OcTree`` holding the same occupied voxels as a ``.bt`` file path or bytes.

    coal cannot read ``.bt`` data, so the occupied leaves are decoded, pruned leaves expanded into their
    resolution-sized voxels, and the tree rebuilt with ``coal.makeOctree`` (which does not prune).
    """
    import coal

    f = parse_octree(source)
    centers, sizes, occupied = octree_leaves(source)
    centers, sizes = centers[occupied], sizes[occupied]
    res = f.resolution
    voxels = [centers[sizes <= res * 1.5]]
    for size in np.unique(sizes[sizes > res * 1.5]):
        sel = centers[sizes == size]
        n = int(round(size / res))
        offs = (np.arange(n) - (n - 1) / 2.0) * res
        grid = np.stack(np.meshgrid(offs, offs, offs, indexing="ij"), axis=-1).reshape(-1, 3)
        voxels.append((sel[:, None, :] + grid[None, :, :]).reshape(-1, 3))
    pts = np.concatenate(voxels, axis=0) if voxels else np.zeros((0, 3))
    return coal.makeOctree(np.ascontiguousarray(pts, dtype=np.float64), res)
