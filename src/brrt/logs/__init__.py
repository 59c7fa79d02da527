"""Run logs: one MCAP (Foxglove schemas) and one Rerun ``.rrd`` per planning run.

:class:`RunLog` is a plain container of what a run produced; :func:`write_mcap` and :func:`write_rrd` draw it
with a :class:`~brrt.robots.model.RobotModel`. Logging code reads results, it never plans. Names are imported
lazily so that ``RunLog`` does not pull in mcap or rerun.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "RunLog": "run_log",
    "write_mcap": "mcap_writer",
    "mcap_bytes": "mcap_writer",
    "EPOCH_NS": "mcap_writer",
    "write_rrd": "rerun_writer",
    "recording_id": "rerun_writer",
    "export_run": "export",
    "write_logs": "export",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"brrt.logs.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'brrt.logs' has no attribute {name!r}")
