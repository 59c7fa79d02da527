"""Shared entry point of the pipeline stages: a Hydra app over ``params.yaml``.

``python pipeline/<stage>.py key=value ...`` and ``-m`` multiruns work outside DVC too. The wrapper

* points Hydra at the repository's ``params.yaml`` (the composition of ``conf/``),
* keeps Hydra from creating timestamped run folders in the repository (run dir ``.``, no ``.hydra/``
  output subdir, multirun sweeps under the system temp dir),
* rejects an override of a key that does not exist with one line naming the key (exit 2),
* turns :class:`brrt.errors.BrrtInputError` into one line on stderr and exit code 2, no traceback,
* holds NumPy, OpenBLAS and PyTorch to their AVX2 code paths on x86-64 (:data:`PORTABLE_NUMERICS`), re-executing
  the stage once with them set, so a machine with AVX-512 gives the same outputs as one without (the same
  ``dvc.lock`` hashes); ``BRRT_NATIVE_SIMD=1`` leaves each library its own choice, and a variable already set is
  kept.
"""

from __future__ import annotations

import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import yaml

from brrt.errors import BrrtInputError

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / "params.yaml"

#: Each library's switch to its AVX2 kernels. On a machine with AVX-512 each of them otherwise takes kernels that
#: round differently (NumPy's AVX-512 loops, OpenBLAS's SkylakeX kernels, ATen's, oneDNN's and MKL's AVX-512
#: code), and RRT* turns a last-digit difference into other trees: other labels, another network. On a machine
#: without AVX-512 they change nothing. The NumPy feature names are those of the locked NumPy (2.4).
PORTABLE_NUMERICS = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
}
NATIVE_SWITCH = "BRRT_NATIVE_SIMD"
_LOADED_READERS = ("numpy", "scipy", "torch")  # modules that read the switches when they load


def portable_numerics(environ: dict[str, str] | os._Environ[str], machine: str | None = None) -> dict[str, str]:
    """The :data:`PORTABLE_NUMERICS` variables ``environ`` lacks: none off x86-64 or with ``BRRT_NATIVE_SIMD``
    set (to anything but ``0`` or nothing); a variable the user set keeps its value."""
    machine = platform.machine() if machine is None else machine
    if machine.lower() not in ("x86_64", "amd64") or environ.get(NATIVE_SWITCH, "") not in ("", "0"):
        return {}
    return {k: v for k, v in PORTABLE_NUMERICS.items() if k not in environ}


def ensure_portable_numerics() -> None:
    """Set the missing :data:`PORTABLE_NUMERICS` variables; if NumPy, SciPy or PyTorch has loaded already (a stage
    script imports the library first), run the process again from the start with them (``os.execv``, the same
    command line), so every library, and every worker process, reads them as it loads."""
    missing = portable_numerics(os.environ)
    if not missing:
        return
    os.environ.update(missing)
    if any(m in sys.modules for m in _LOADED_READERS):
        sys.stdout.flush()
        sys.stderr.flush()
        os.execv(sys.executable, [sys.executable, *sys.orig_argv[1:]])


def _known(params: dict, dotted: str) -> bool:
    node: Any = params
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def check_overrides(argv: list[str], params: dict) -> None:
    """Raise BrrtInputError for ``key=value`` overrides whose key is not in ``params``."""
    for arg in argv:
        if arg.startswith("-") or "=" not in arg:
            continue
        key = arg.split("=", 1)[0]
        if key.startswith(("+", "~", "hydra.", "hydra/")):
            continue
        if not _known(params, key):
            top = key.split(".")[0]
            where = sorted(params[top]) if isinstance(params.get(top), dict) and "." in key else sorted(params)
            raise BrrtInputError(f"unknown config key '{key}' (known here: {', '.join(map(str, where))})")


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
        check_overrides(sys.argv[1:], params)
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
            run(OmegaConf.to_container(cfg, resolve=True), REPO)  # type: ignore[arg-type]
        except BrrtInputError as exc:
            fail(str(exc))

    os.environ.setdefault("HYDRA_FULL_ERROR", "0")
    _app()
