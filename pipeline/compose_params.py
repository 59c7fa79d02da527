"""Compose ``conf/`` into ``params.yaml`` exactly as ``dvc exp run`` does (DVC's own Hydra composer).

    python pipeline/compose_params.py                 # the default profile
    python pipeline/compose_params.py profile=tiny    # any Hydra overrides
    python pipeline/compose_params.py --check         # exit 1 if params.yaml is stale

Every stage's settings are built from the composition before it is written, so a bad value fails here (one line,
exit 2, params.yaml left as it was), not under ``dvc repro`` after it has removed a stage's outputs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def compose(overrides: list[str], output: Path) -> None:
    from dvc.utils.hydra import compose_and_dump

    compose_and_dump(output, str(REPO / "conf"), None, "config", str(REPO), overrides)


def _compose_checked(overrides: list[str], output: Path) -> None:
    """Compose into ``output`` (written atomically), after the composition and every stage's settings check."""
    import os

    import yaml
    from hydra.errors import HydraException, MissingConfigException

    sys.path.insert(0, str(REPO / "src"))
    sys.path.insert(0, str(REPO / "pipeline"))
    from check_params import validate  # the pipeline's first stage: every stage's settings built as the stage does

    from brrt.atomic import atomic_write_text
    from brrt.errors import BrrtInputError

    name = Path(sys.argv[0]).name
    folder = output.parent if str(output.parent) else Path(".")
    if not folder.is_dir():
        raise SystemExit(f"{name}: error: --output {output}: the folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(suffix=output.suffix or ".yaml")  # DVC's dumper goes by the suffix
    os.close(fd)
    try:
        try:
            compose(overrides, Path(tmp))
        except (HydraException, MissingConfigException) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            print(f"{name}: error: {first}", file=sys.stderr)
            raise SystemExit(2) from None
        try:
            validate(yaml.safe_load(Path(tmp).read_text()))
        except BrrtInputError as exc:
            print(f"{name}: error: {exc} ({output} left as it was)", file=sys.stderr)
            raise SystemExit(2) from None
        atomic_write_text(output, Path(tmp).read_text())
    finally:
        Path(tmp).unlink(missing_ok=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=tiny scene.n_train=50")
    parser.add_argument("--output", type=Path, default=REPO / "params.yaml")
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args()
    if not args.check:
        _compose_checked(args.overrides, args.output)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp) / "params.yaml"
        _compose_checked(args.overrides, fresh)
        if fresh.read_text() != args.output.read_text():
            print(f"{args.output} differs from the composition of conf/; run `make params`", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
