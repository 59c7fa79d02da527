"""Reading ``synth_scenes``' ``manifest.json`` (written by :func:`brrt.synthesis.synthesize`), checked for what the
reader needs: the stages and benchmarks downstream of the scenes share this one check. It imports only the
standard library, :mod:`brrt.errors` and :mod:`brrt.atomic`, so a stage that reads the manifest does not depend on
the synthesis code."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

from brrt.atomic import read_json
from brrt.errors import BrrtInputError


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
    manifest = read_json(path, missing="missing; run the synth_scenes stage first", remedy="re-run synth_scenes")
    if not isinstance(manifest, dict):
        raise BrrtInputError(f"{path}: expected a JSON object, got {type(manifest).__name__}; re-run synth_scenes")
    older = "(written by an older synth_scenes); re-run synth_scenes"
    for key in require:
        if key not in manifest:
            raise BrrtInputError(f"{path}: no {key} {older}")
    if tool_radius is not None:
        robot = manifest.get("robot")
        made = robot.get("tool_radius") if isinstance(robot, dict) else None
        if made is None:
            raise BrrtInputError(f"{path}: no robot.tool_radius {older}")
        if isinstance(made, bool) or not isinstance(made, (int, float)):
            raise BrrtInputError(f"{path}: robot.tool_radius is {made!r}, not a number; re-run synth_scenes")
        if abs(float(made) - float(tool_radius)) > 1e-12:
            raise BrrtInputError(f"{radius_source} is {tool_radius} but {path} was made with {made}; "
                                 "re-run synth_scenes")  # fmt: skip
    return manifest
