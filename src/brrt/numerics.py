"""The same floating point on every x86-64 machine: each numerics library held to its AVX2 kernels.

On a machine with AVX-512, NumPy, OpenBLAS and PyTorch (ATen, oneDNN, MKL) otherwise take AVX-512 kernels that
round differently, and RRT* turns a last-digit difference into other trees: other labels, another network. The
pipeline's stages (``pipeline/_stage.py``) and the study benchmarks (``benchmarks/_portable.py``) call
:func:`ensure_portable_numerics` first, so their outputs do not depend on whether the machine has AVX-512. The
library itself never calls it: the CLI and the timing benchmarks run with each library's own choice.

This module imports nothing but the standard library, so a script can call it before NumPy or PyTorch loads.
"""

from __future__ import annotations

import os
import platform
import sys

#: Each library's switch to its AVX2 kernels. On a machine with AVX-512 each otherwise takes kernels that round
#: differently (NumPy's AVX-512 loops, OpenBLAS's SkylakeX kernels, ATen's, oneDNN's and MKL's AVX-512 code). On
#: a machine without AVX-512 they name the kernels the libraries take there anyway (OpenBLAS's Zen kernels give
#: the same bytes as its Haswell ones, measured on the pipeline's outputs). The NumPy feature names are those of
#: the locked NumPy (2.4).
PORTABLE_NUMERICS = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
}
#: Set to anything but ``0`` or nothing, it leaves every library its own choice.
NATIVE_SWITCH = "BRRT_NATIVE_SIMD"
#: Every variable that picks the kernels: the :data:`PORTABLE_NUMERICS` ones and :data:`NATIVE_SWITCH`.
NUMERICS_SWITCHES = (*PORTABLE_NUMERICS, NATIVE_SWITCH)
_LOADED_READERS = ("numpy", "scipy", "torch")  # modules that read the switches when they load
_X86_64 = ("x86_64", "amd64")  # platform.machine() of x86-64: x86_64 on Linux and macOS, AMD64 on Windows


def is_x86_64(machine: str | None = None) -> bool:
    """Whether ``machine`` (default: this one's ``platform.machine()``) is x86-64, where the switches apply."""
    return (platform.machine() if machine is None else machine).lower() in _X86_64


def numerics_switches(environ: dict[str, str] | os._Environ[str] | None = None) -> dict[str, str | None]:
    """The values in ``environ`` (default: this process's) of every switch that picks the libraries' kernels,
    :data:`NUMERICS_SWITCHES` (None where unset): a cache of numeric results keys on them, so results made with one
    choice of kernels are not reused under another. They name the choice, not the machine's CPU: such a cache
    belongs to one machine."""
    env = os.environ if environ is None else environ
    return {k: env.get(k) for k in NUMERICS_SWITCHES}


def portable_numerics(environ: dict[str, str] | os._Environ[str], machine: str | None = None) -> dict[str, str]:
    """The :data:`PORTABLE_NUMERICS` variables ``environ`` lacks: none off x86-64 or with ``BRRT_NATIVE_SIMD``
    set (to anything but ``0`` or nothing); a variable the user set keeps its value."""
    if not is_x86_64(machine) or environ.get(NATIVE_SWITCH, "") not in ("", "0"):
        return {}
    return {k: v for k, v in PORTABLE_NUMERICS.items() if k not in environ}


def ensure_portable_numerics() -> None:
    """Set the missing :data:`PORTABLE_NUMERICS` variables; if NumPy, SciPy or PyTorch has loaded already, run the
    process again from the start with them (``os.execv``, the same command line and pid), so every library, and
    every worker process, reads them as it loads."""
    missing = portable_numerics(os.environ)
    if not missing:
        return
    os.environ.update(missing)
    if any(m in sys.modules for m in _LOADED_READERS):
        sys.stdout.flush()
        sys.stderr.flush()
        os.execv(sys.executable, [sys.executable, *sys.orig_argv[1:]])
