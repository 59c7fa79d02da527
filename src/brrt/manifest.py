"""Reading ``synth_scenes``' JSON outputs, checked for what the readers need: ``manifest.json`` (written by
:func:`brrt.synthesis.synthesize`) and ``problems.json``. The stages and benchmarks downstream of the scenes share
these checks: a missing file says to run synth_scenes, any other fault to re-run it. At import it needs only the
standard library, :mod:`brrt.errors` and :mod:`brrt.atomic`; :func:`read_problems` imports
:func:`brrt.planning.problem.as_point` (and so :mod:`brrt.planning`) to check a problem's points, and
:func:`read_scene_grid` :mod:`brrt.geometry.voxel_grid`. A stage that reads them does not depend on the synthesis
code."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Sequence

from brrt.atomic import read_json
from brrt.errors import BrrtInputError


SYNTH_MISSING = "missing; run the synth_scenes stage first"
SYNTH_REMEDY = "re-run synth_scenes"


def read_synth_json(synth_dir: Path, name: str) -> Any:
    """The JSON document ``name`` (``"manifest.json"``, ``"problems.json"``) of the ``synth_scenes`` output folder
    ``synth_dir``, read by :func:`brrt.atomic.read_json`: a missing file says to run synth_scenes first, a malformed
    one to re-run it. Its shape is the caller's to check."""
    return read_json(Path(synth_dir) / name, missing=SYNTH_MISSING, remedy=SYNTH_REMEDY)


def read_scene_grid(scene_dir: Path) -> tuple[Any, Any]:
    """A synth_scenes scene's ``grid.npy`` and ``grid.json`` (``scenes/<id>/``) as ``(grid, GridSpec)``, read by
    :func:`brrt.geometry.voxel_grid.load_grid` with this module's wording: a missing file says to run synth_scenes
    first, any other fault to re-run it."""
    from brrt.geometry.voxel_grid import load_grid

    return load_grid(scene_dir, missing=SYNTH_MISSING, remedy=SYNTH_REMEDY)


PROBLEM_KEYS = ("id", "family", "scene", "start", "goal")


def read_problems(synth_dir: Path, splits: Sequence[str]) -> dict[str, list[dict[str, Any]]]:
    """``synth_dir``'s ``problems.json``, the lists of ``splits`` (``("eval",)``, ``("train", "eval")``), checked:
    an object with a list for each split, each problem an object with an ``id`` (distinct over the splits read), a
    ``family`` and a ``scene`` (non-empty strings) and a ``start`` and ``goal`` of three finite numbers. Anything
    else is one :class:`BrrtInputError` naming the file, the split and the problem's index, ending ``; re-run
    synth_scenes``."""
    from brrt.planning.problem import as_point

    if isinstance(splits, str) or not splits:
        raise BrrtInputError(f"read_problems: splits is a sequence of split names, got {splits!r}")
    path = Path(synth_dir) / "problems.json"
    doc = read_synth_json(synth_dir, "problems.json")
    if not isinstance(doc, dict) or any(not isinstance(doc.get(k), list) for k in splits):
        lists = f"an {splits[0]!r} list" if len(splits) == 1 else (
            ", ".join(repr(k) for k in splits[:-1]) + f" and {splits[-1]!r} lists")  # fmt: skip
        raise BrrtInputError(f"{path}: expected an object with {lists}; {SYNTH_REMEDY}")
    seen: set[str] = set()
    for split in splits:
        for i, p in enumerate(doc[split]):
            where = f"{path}: {split} problem {i}"
            if not isinstance(p, dict):
                raise BrrtInputError(f"{where} is {p!r}, not an object; {SYNTH_REMEDY}")
            for key in PROBLEM_KEYS:
                if key not in p:
                    raise BrrtInputError(f"{where} has no {key!r}; {SYNTH_REMEDY}")
            for key in ("id", "family", "scene"):
                if not (isinstance(p[key], str) and p[key]):
                    raise BrrtInputError(f"{where} has {key!r} {p[key]!r}, not a non-empty string; {SYNTH_REMEDY}")
            for key in ("start", "goal"):
                try:
                    as_point(p[key], f"{where} ({p['id']!r}) {key}")
                except BrrtInputError as exc:
                    raise BrrtInputError(f"{exc}; {SYNTH_REMEDY}") from exc
            if p["id"] in seen:
                raise BrrtInputError(f"{where}: id {p['id']!r} given twice; {SYNTH_REMEDY}")
            seen.add(p["id"])
    return {split: doc[split] for split in splits}


def read_manifest(
    synth_dir: Path,
    *,
    require: Iterable[str] = (),
    tool_radius: float | None = None,
    radius_source: str = "config key 'robot.tool_radius'",
) -> dict[str, Any]:
    """``synth_dir``'s ``manifest.json`` (written by :func:`brrt.synthesis.synthesize`), checked.

    ``require`` names top-level keys that must be present (``"octree_resolution"``, ``"grid"``, ...). With
    ``tool_radius`` the manifest must record ``robot.tool_radius`` and it must equal ``tool_radius``: the
    problems were drawn for that sphere, so labels or runs made with another would not be the dataset's.
    ``radius_source`` names where the caller's radius came from, for the message. A missing, unreadable or
    incomplete manifest raises :class:`BrrtInputError` naming the file and saying to re-run synth_scenes."""
    if isinstance(require, str):
        raise BrrtInputError(f"read_manifest: require is a sequence of key names, got the string {require!r}")
    path = Path(synth_dir) / "manifest.json"
    manifest = read_synth_json(synth_dir, "manifest.json")
    if not isinstance(manifest, dict):
        raise BrrtInputError(f"{path}: expected a JSON object, got {type(manifest).__name__}; {SYNTH_REMEDY}")
    older = f"(written by an older synth_scenes); {SYNTH_REMEDY}"
    for key in require:
        if key not in manifest:
            raise BrrtInputError(f"{path}: no {key} {older}")
    if tool_radius is not None:
        robot = manifest.get("robot")
        made = robot.get("tool_radius") if isinstance(robot, dict) else None
        if made is None:
            raise BrrtInputError(f"{path}: no robot.tool_radius {older}")
        if isinstance(made, bool) or not isinstance(made, (int, float)):
            raise BrrtInputError(f"{path}: robot.tool_radius is {made!r}, not a number; {SYNTH_REMEDY}")
        if abs(float(made) - float(tool_radius)) > 1e-12:
            raise BrrtInputError(f"{radius_source} is {tool_radius} but {path} was made with {made}; {SYNTH_REMEDY}")
    return manifest
