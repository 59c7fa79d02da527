"""The stages' floating point for the study benchmarks: :mod:`brrt.numerics`' AVX2 switches.

A study (``finetune_*``, ``label_*``, ``dense_failures``, ``unknown_world``) run as a script calls :func:`ensure`
before its ``main``, so on a machine with AVX-512 its figures are those of a machine without it, the committed
draw's, as the stages' outputs are. ``BRRT_NATIVE_SIMD=1`` runs it with each library's own kernels. The timing
benchmarks (``bench_*``) stay native: they measure what the library costs as it is used.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Any, Callable, Iterator

_SRC = Path(__file__).resolve().parents[1] / "src"


def ensure() -> None:
    """:func:`brrt.numerics.ensure_portable_numerics`: set the switches; re-run the process with them if NumPy,
    SciPy or PyTorch has loaded already."""
    if str(_SRC) not in sys.path:
        sys.path.insert(0, str(_SRC))
    from brrt.numerics import ensure_portable_numerics

    ensure_portable_numerics()


def read_output(path: Path, key: str | None = None, remedy: str = "make run writes it again") -> Any:
    """A pipeline output's JSON document (a label split's ``meta.json``, a run file); with ``key``, an
    object that holds it. A missing, malformed or other-shaped file is a :class:`~brrt.errors.BrrtInputError`
    naming it (then ``remedy``), which :func:`one_line_errors` prints as one line."""
    if str(_SRC) not in sys.path:
        sys.path.insert(0, str(_SRC))
    from brrt.atomic import read_json  # the standard library and brrt.errors only
    from brrt.errors import BrrtInputError

    doc = read_json(path, missing="not found (the pipeline's outputs: make run)", remedy=remedy)
    if key is not None and (not isinstance(doc, dict) or key not in doc):
        raise BrrtInputError(f"{path}: expected an object with {key!r}; {remedy}")
    return doc


def problems_by_id(data: Path, ids: Any, split: str = "train") -> dict[str, dict[str, Any]]:
    """The ``split`` problems of ``data/synth_scenes/problems.json`` that ``ids`` name (a label dataset's problem
    ids), by id, read and checked by :func:`brrt.manifest.read_problems`. An id that is not among them (labels made
    from other problems) is a :class:`~brrt.errors.BrrtInputError` naming it, not a ``KeyError``."""
    if str(_SRC) not in sys.path:
        sys.path.insert(0, str(_SRC))
    from brrt.errors import BrrtInputError
    from brrt.manifest import read_problems

    synth = Path(data) / "synth_scenes"
    by_id = {p["id"]: p for p in read_problems(synth, (split,))[split]}
    ids = [str(i) for i in ids]
    lost = [i for i in ids if i not in by_id]
    if lost:
        raise BrrtInputError(f"{synth / 'problems.json'} lacks {len(lost)} of the labels' {split} problems "
                             f"({lost[0]!r} first); re-run `dvc repro label_expert`")  # fmt: skip
    return {i: by_id[i] for i in ids}


@contextlib.contextmanager
def one_line_errors() -> Iterator[None]:
    """A study's bad input or missing data (its ``data/`` not built) as one line on stderr and exit code 2, as the
    CLI and the stages report them, instead of a traceback."""
    from brrt.errors import BrrtInputError  # ConfigError is one too

    try:
        yield
    except BrrtInputError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    except FileNotFoundError as exc:
        print(f"{Path(sys.argv[0]).name}: error: {exc.filename or exc}: not found (the pipeline's outputs: make run)",
              file=sys.stderr)  # fmt: skip
        raise SystemExit(2) from None


def at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``minimum``, else argparse's one line naming the option."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    return parse


def positive(text: str) -> float:
    """An argparse ``type``: a finite number > 0, else argparse's one line naming the option."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def in_range(lo: float, hi: float = math.inf) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in ``[lo, hi]``, else argparse's one line naming the option."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"a number, got {text!r}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            where = f">= {lo:g}" if hi == math.inf else f"in [{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"must be a finite number {where}, got {text!r}")
        return value

    return parse


def number_list(ap: argparse.ArgumentParser, text: str, option: str, kind: Callable[[str], float] = int) -> list:
    """A comma-separated option (``--scenes 0,162,486``) as numbers of ``kind``; a bad one is ``ap.error``, before
    any work."""
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        ap.error(f"{option}: comma-separated numbers, got {text!r}")


def labels_tool_radius(ds, where: Path) -> float:
    """The tool radius a label dataset was made with (its metadata's, which label_expert writes), so a study's
    clearances and fields are those of its labels, not of whatever ``params.yaml`` says now; an older dataset
    without it is a :class:`~brrt.errors.BrrtInputError` rather than a guess."""
    from brrt.errors import BrrtInputError

    r = (getattr(ds, "meta", None) or {}).get("tool_radius")
    if r is None:
        raise BrrtInputError(f"{where}: no tool_radius in the labels' metadata (an older label_expert); re-run it "
                             "(dvc repro label_expert)")  # fmt: skip
    r = float(r)
    if not (math.isfinite(r) and r >= 0):
        raise BrrtInputError(f"{where}: the labels' tool_radius is {r!r}, not a radius")
    return r


def save_figure(fig, path: Path, dpi: int = 120) -> None:
    """Write a matplotlib figure as PNG atomically (:mod:`brrt.atomic`): a killed run leaves the committed figure
    whole, not a truncated one; the folder is made if missing."""
    import io

    if str(_SRC) not in sys.path:
        sys.path.insert(0, str(_SRC))
    from brrt.atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    atomic_write_bytes(path, buf.getvalue())
