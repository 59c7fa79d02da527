"""Stage ``check_params``: every stage's settings built from ``params.yaml`` before any stage runs.

    python pipeline/check_params.py                   # check params.yaml; exit 2 with one line on a bad value
    python pipeline/check_params.py --params P.yaml --out check.json

DVC removes a stage's outputs before it runs the stage, so a bad value that reached a stage through ``dvc exp run
-S`` or a hand edit of ``params.yaml`` would leave that stage's data and reports deleted when the stage refuses it.
This stage depends on the whole of ``params.yaml`` and every other stage depends on its output, so ``dvc repro``
runs it first whenever a parameter changes: a bad value fails here, in one line naming its key, before DVC touches
any stage's outputs. Its output, ``data/params_check.json``, is a fixed constant (:data:`OUTPUT`): it changes with
neither the values nor the sections checked, so a parameter change (or a new check here) still re-runs only the
stages that declare the key.
"""

from __future__ import annotations

import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"
OUT = REPO / "data" / "params_check.json"
# What the stage writes when params.yaml passes: a constant, so that no change of a value or of this script's checks
# changes the file every other stage depends on (DVC would re-run them all)
OUTPUT = {"params.yaml": "checked"}

sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "pipeline"))

from _stage import check_top_level  # noqa: E402  (pipeline/_stage.py)

from brrt.config import from_mapping  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402


def validate(cfg: dict) -> None:
    """Build every stage's settings from ``cfg`` as the stage does; :class:`brrt.errors.BrrtInputError` naming the
    key of the first bad value."""
    from label_expert import LabelExpertSettings  # pipeline/label_expert.py

    from brrt.evaluation.benchmark import EvaluateSettings
    from brrt.learning.finetune import FinetuneSettings
    from brrt.learning.train import PretrainSettings, resolve_device
    from brrt.logs.export import ExportSettings
    from brrt.reachability import ReachSettings
    from brrt.robots.catalog import load_robot
    from brrt.synthesis import SynthSettings

    check_top_level(cfg)
    SynthSettings.from_config(cfg)  # scene, robot, grid, octree, sensor, preprocess and the top-level seed
    try:
        load_robot(cfg["robot"]["name"])  # every stage loads it: an unknown name or a missing URDF fails here
    except BrrtInputError as exc:
        raise BrrtInputError(f"config key 'robot.name': {exc}") from None
    for key, cls in (("reachability", ReachSettings), ("label_expert", LabelExpertSettings),
                     ("pretrain", PretrainSettings), ("finetune", FinetuneSettings),
                     ("evaluate", EvaluateSettings)):  # fmt: skip
        s = from_mapping(cls, cfg[key], key)  # the stage refuses a missing section too (KeyError: main says so)
        if key in ("pretrain", "finetune"):
            resolve_device(s.device, f"{key}.device")  # cuda asked for on a machine without it
    from_mapping(ExportSettings, cfg.get("export_logs"), "export_logs")  # the one section a stage may miss


def main(argv: list[str] | None = None) -> int:
    import argparse

    from brrt.atomic import atomic_write_json

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--params", type=Path, default=PARAMS, help="the composed config to check (params.yaml)")
    parser.add_argument("--out", type=Path, default=OUT, help="the stage's output (data/params_check.json)")
    args = parser.parse_args(argv)
    if not args.params.is_file():
        print(f"error: {args.params}: missing; compose it with `make params`", file=sys.stderr)
        return 2
    try:
        validate(yaml.safe_load(args.params.read_text()) or {})
    except BrrtInputError as exc:
        print(f"error: {exc} (in {args.params.name}; no stage was run)", file=sys.stderr)
        return 2
    except KeyError as exc:
        print(f"error: config section {exc} is missing from {args.params.name}; compose it with `make params`",
              file=sys.stderr)
        return 2
    atomic_write_json(args.out, OUTPUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
