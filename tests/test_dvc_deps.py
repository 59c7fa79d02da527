"""dvc.yaml: every stage depends on all the code its command can import, so DVC's cache never hides a change.

The closure is static (every ``brrt`` import in the stage script, ``pipeline/_stage.py`` and, transitively, the
modules they import, function-level imports included, plus each package's ``__init__``): it over-approximates what
a run executes, which only ever costs an unneeded re-run."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
STAGES = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]


def _module_file(name: str) -> Path | None:
    p = SRC.joinpath(*name.split("."))
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return p.with_suffix(".py") if p.with_suffix(".py").is_file() else None


def _imports(path: Path) -> set[str]:
    pkg = path.relative_to(SRC).parent.parts if path.is_relative_to(SRC) else ()  # a.b for a/b/c.py and a/b/__init__
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] == "brrt")
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                base = list(pkg[: len(pkg) - node.level + 1])
                mod = ".".join(base + ([mod] if mod else []))
            if mod.split(".")[0] != "brrt":
                continue
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names if _module_file(f"{mod}.{a.name}"))
    return out


def import_closure(script: Path) -> set[Path]:
    """Every ``src/brrt`` file ``script`` (and ``pipeline/_stage.py``, which every stage uses) can import."""
    todo, files = [script, ROOT / "pipeline" / "_stage.py"], {ROOT / "pipeline" / "_stage.py"}
    while todo:
        for mod in _imports(todo.pop()):
            parts = mod.split(".")
            for i in range(1, len(parts) + 1):  # importing a.b.c runs a/__init__ and a/b/__init__ too
                f = _module_file(".".join(parts[:i]))
                if f is not None and f not in files:
                    files.add(f)
                    todo.append(f)
    return files


def test_closure_follows_imports():
    files = import_closure(ROOT / "pipeline" / "reachability.py")
    assert SRC / "brrt" / "reachability" / "reach_map.py" in files
    assert SRC / "brrt" / "__init__.py" in files and SRC / "brrt" / "errors.py" in files
    assert SRC / "brrt" / "learning" / "voxnet.py" not in files  # the reach map needs no network


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stage_depends_on_its_code(stage):
    st = STAGES[stage]
    script = ROOT / st["cmd"].split()[1]
    deps = [ROOT / d for d in st["deps"]]
    assert script in deps
    closure = import_closure(script)
    missing = sorted(str(f.relative_to(ROOT)) for f in closure
                     if not any(f == d or f.is_relative_to(d) for d in deps))  # fmt: skip
    assert not missing, f"stage {stage}: add to its deps in dvc.yaml: {missing}"
    # the robot models are data files beside the code: a stage that loads robots depends on the whole package
    if any(f.is_relative_to(SRC / "brrt" / "robots") for f in closure):
        assert SRC / "brrt" / "robots" in deps, f"stage {stage}: depend on src/brrt/robots (its URDFs)"


def test_bytecode_caches_are_not_part_of_any_dependency():
    """A directory dependency (src/brrt/planning, ...) must hash the sources only: a .pyc written by another Python
    version, or by a test run, would otherwise mark every stage that depends on the folder as changed."""
    from dvc.repo import Repo

    repo = Repo(str(ROOT))
    try:
        ignored = repo.dvcignore
        for d in ("planning", "learning"):
            folder = SRC / "brrt" / d
            assert not ignored.is_ignored(repo.fs, str(folder / "__init__.py"))
            assert ignored.is_ignored(repo.fs, str(folder / "__pycache__" / "__init__.cpython-311.pyc"))
    finally:
        repo.close()
