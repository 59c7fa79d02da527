"""Compose ``conf/`` into ``params.yaml`` exactly as ``dvc exp run`` does (DVC's own Hydra composer).

    python pipeline/compose_params.py                 # the default profile
    python pipeline/compose_params.py profile=tiny    # any Hydra overrides
    python pipeline/compose_params.py --check         # exit 1 if params.yaml is stale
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. profile=tiny scene.n_train=50")
    parser.add_argument("--output", type=Path, default=REPO / "params.yaml")
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args()
    if not args.check:
        compose(args.overrides, args.output)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp) / "params.yaml"
        compose(args.overrides, fresh)
        if fresh.read_text() != args.output.read_text():
            print(f"{args.output} differs from the composition of conf/; run `make params`", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
