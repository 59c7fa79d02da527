"""Atomic file output: write to a temporary file beside the target, then rename over it; and :func:`read_json`,
the checked reader of the JSON files the stages write.

A reader (or an interrupted run) never sees a half-written file; a failed write leaves no partial output. A target
that is a symbolic link is written through: the file it points to is replaced and the link stays. A target that
exists and is not a regular file (a device, FIFO or socket; a folder, for a file) is refused, never replaced.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from brrt.errors import BrrtInputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


def _target(path: str | os.PathLike) -> Path:
    """The path a write replaces: a symbolic link's target (the link itself stays), else the path itself."""
    p = Path(path)
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def file_target(path: str | os.PathLike) -> Path:
    """The file a write of ``path`` by renaming replaces: a symbolic link's target, else ``path``; ``OSError``
    (EEXIST) where that exists and is not a regular file."""
    target = _target(path)
    if target.exists() and not target.is_file():
        what = "a folder" if target.is_dir() else "not a regular file (a device, FIFO or socket)"
        raise OSError(errno.EEXIST, f"exists and is {what}, so it is not replaced", str(path))
    return target


def raise_naming(exc: OSError, given: Path) -> None:
    """Raise ``exc`` again as naming the file asked for, not the hidden temporary (a full disk names none); an
    error without an errno is left as it is."""
    if exc.errno is not None:
        raise OSError(exc.errno, exc.strerror, str(given)) from exc


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path`` as given."""
    given = Path(path)
    path = file_target(given)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the file the usual permissions
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise_naming(exc, given)
        raise
    return given


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def dumps_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, two-space indent, trailing newline."""
    return json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n"


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, dumps_json(obj))


def read_json(path: str | os.PathLike, *, missing: str = "file not found", remedy: str | None = None) -> Any:
    """The JSON document in ``path``, or :class:`~brrt.errors.BrrtInputError` naming the file: a missing file says
    ``"{path}: {missing}"``; a folder, ``"{path}: is a folder, not a JSON file"``; a file that is not UTF-8 JSON,
    ``"{path}: not valid JSON (why)"``; a path through a file, ``"{path}: {file} is a file, not a folder"``; any
    other error of the OS (a file this user may not read, a loop of links), ``"{path}: cannot be read (the OS's
    reason)"``. Each but the missing file's then ends ``"; {remedy}"`` when one is given. The document's shape is
    the caller's to check."""
    path = Path(path)
    tail = f"; {remedy}" if remedy else ""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise BrrtInputError(f"{path}: {missing}") from exc
    except IsADirectoryError as exc:
        raise BrrtInputError(f"{path}: is a folder, not a JSON file{tail}") from exc
    except NotADirectoryError as exc:
        plain = next((a for a in reversed(path.parents) if a.is_file()), None)
        raise BrrtInputError(f"{path}: {plain or 'a part of the path'} is a file, not a folder{tail}") from exc
    except OSError as exc:
        raise BrrtInputError(f"{path}: cannot be read ({exc.strerror or exc}){tail}") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise BrrtInputError(f"{path}: not valid JSON ({exc}){tail}") from exc


@contextmanager
def atomic_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary directory next to ``path``; on success it replaces ``path`` whole, on error it goes."""
    given = Path(path)
    path = _target(given)
    if path.exists() and not path.is_dir():
        raise OSError(errno.EEXIST, "exists and is not a folder, so it is not replaced", str(given))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if path.exists():
        old = path.with_name(f".{path.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(path, old)
        os.replace(tmp, path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, path)
