"""Shared entry point of the pipeline stages: a Hydra app over ``params.yaml``.

``python pipeline/<stage>.py key=value ...`` and ``-m`` multiruns work outside DVC too. The wrapper

* points Hydra at the repository's ``params.yaml`` (the composition of ``conf/``),
* keeps Hydra from creating timestamped run folders in the repository (run dir ``.``, no ``.hydra/``
  output subdir, multirun sweeps under the system temp dir),
* rejects an override of a key that does not exist with one line naming the key (exit 2), also when it is added
  with ``+``/``++``; a ``~key`` deletion, which would fall back to the library's default rather than the profile's;
  and a config group switch (``finetune=heatmap``), which only a composition of ``conf/`` can make, with one line
  saying how,
* checks the top-level ``workers`` (an integer >= 1),
* turns :class:`brrt.errors.BrrtInputError` into one line on stderr and exit code 2, no traceback,
* holds NumPy, OpenBLAS and PyTorch to their AVX2 code paths on x86-64 (:mod:`brrt.numerics`), re-executing
  the stage once with them set, so a machine with AVX-512 gives the same outputs as one without (the same
  ``dvc.lock`` hashes); ``BRRT_NATIVE_SIMD=1`` leaves each library its own choice, and a variable already set is
  kept.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import yaml

from brrt.errors import BrrtInputError
from brrt.numerics import ensure_portable_numerics

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"


def _known(params: dict, dotted: str) -> bool:
    node: Any = params
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _group_switch(key: str, value: str, conf: Path, params: dict) -> None:
    """Raise BrrtInputError for ``group=option`` (a config group of ``conf/``): params.yaml is composed already."""
    options = sorted(p.stem for p in (conf / key).glob("*.yaml"))
    bad = [v for v in value.split(",") if v not in options]
    if bad:
        raise BrrtInputError(f"'{bad[0]}' is not an option of the config group '{key}' (options: "
                             f"{', '.join(options)}); and a stage script cannot switch groups anyway")  # fmt: skip
    if "," in value:
        raise BrrtInputError(f"'{key}={value}' sweeps the config group '{key}', which a stage script cannot do (it "
                             f"reads params.yaml, composed already): run `.venv/bin/dvc exp run -S {key}=OPTION` "
                             "once per option")  # fmt: skip
    profile = params.get("profile_name", "default")
    switch = f"{key}={value}" + (f" profile={profile}" if profile != "default" and key != "profile" else "")
    raise BrrtInputError(
        f"'{key}={value}' switches the config group '{key}', which a stage script cannot do: it reads params.yaml, "
        f"composed already. Compose it with the switch (`.venv/bin/python pipeline/compose_params.py {switch}`, "
        f"then run the script; `make params` restores the default), or use "
        f"`.venv/bin/dvc exp run {' '.join('-S ' + w for w in switch.split())}`"
    )


def check_overrides(argv: list[str], params: dict, conf: Path | None = None) -> None:
    """Raise BrrtInputError for ``key=value`` overrides whose key is not in ``params``, and for config group
    switches (``key`` a folder of ``conf``)."""
    for arg in argv:
        if arg.startswith("~") and not arg.startswith(("~hydra.", "~hydra/")):
            key = arg[1:].split("=", 1)[0]
            raise BrrtInputError(
                f"'{arg}' deletes the config key '{key}', which a stage cannot do: the stage would fall back to the "
                f"library's default, not the profile's. Set it instead (`{key}=VALUE`)"
            )
        if arg.startswith("-") or "=" not in arg:
            continue
        key, value = arg.split("=", 1)
        plus = len(key) - len(key.lstrip("+"))
        key = key.lstrip("+")  # `+key=v` adds a key and `++key=v` adds or sets one: only known keys are read
        if key.startswith(("hydra.", "hydra/")):
            continue
        if conf is not None and key and "." not in key and "/" not in key and (conf / key).is_dir():
            _group_switch(key, value, conf, params)
        if plus == 1 and _known(params, key):  # Hydra would fail with "Could not append to config"
            raise BrrtInputError(f"'{arg}' adds the config key '{key}', which is already set: set it instead "
                                 f"(`{key}={value}`)")  # fmt: skip
        if not _known(params, key):
            top = key.split(".")[0]
            where = sorted(params[top]) if isinstance(params.get(top), dict) and "." in key else sorted(params)
            raise BrrtInputError(f"unknown config key '{key}' (known here: {', '.join(map(str, where))})")


def check_top_level(cfg: dict) -> None:
    """The keys of params.yaml's top level that the stages read themselves (``seed`` is synth_scenes')."""
    workers = cfg.get("workers", 2)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BrrtInputError(f"config key 'workers' must be an integer >= 1, got {workers!r}")


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def stage_main(run: Callable[[dict, Path], None], name: str) -> None:
    """Run ``run(cfg_dict, repo_root)`` as a Hydra app over params.yaml (after
    :func:`ensure_portable_numerics`)."""
    ensure_portable_numerics()
    import hydra
    from omegaconf import OmegaConf

    if not PARAMS.exists():
        fail(f"{PARAMS}: missing; compose it with `make params`")
    params = yaml.safe_load(PARAMS.read_text()) or {}
    try:
        check_overrides(sys.argv[1:], params, REPO / "conf")
    except BrrtInputError as exc:
        fail(str(exc))
    sweep_dir = Path(tempfile.gettempdir()) / "brrt-multirun" / name
    sys.argv += [  # appended: argparse cannot take positionals on both sides of -m
        "hydra.run.dir=.",
        "hydra.output_subdir=null",
        f"hydra.sweep.dir={sweep_dir}",
        "hydra/job_logging=stdout",
        "hydra/hydra_logging=none",
    ]

    @hydra.main(config_path=str(REPO), config_name="params", version_base=None)
    def _app(cfg: Any) -> None:
        try:
            plain = OmegaConf.to_container(cfg, resolve=True)
            check_top_level(plain)  # type: ignore[arg-type]
            run(plain, REPO)  # type: ignore[arg-type]
        except BrrtInputError as exc:
            fail(str(exc))

    os.environ.setdefault("HYDRA_FULL_ERROR", "0")
    _app()
