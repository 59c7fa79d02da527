"""Worker process pools for the library's parallel loops.

:func:`process_pool` is a :class:`~concurrent.futures.ProcessPoolExecutor` with two settings every caller here
needs:

* the ``spawn`` start method, not ``fork``: coal, open3d and pinocchio hold thread pools that do not survive a
  fork;
* workers that end with their parent. A parent killed by a signal (``SIGTERM`` from ``kill`` or a job scheduler,
  ``SIGKILL``) runs no clean-up, and spawn workers hold both ends of their task queue, so they never see it close:
  without a watch they live on, idle, each with its libraries loaded (about 400 MB for the planner's). Each
  worker watches its parent's pid from a daemon thread and exits when it changes, within
  :data:`PARENT_POLL_S`.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, Callable, Optional

#: How often a worker checks that its parent is alive, s.
PARENT_POLL_S = 0.5


def _exit_with_parent(parent_pid: int, poll_s: float) -> None:
    while True:
        time.sleep(poll_s)
        if os.getppid() != parent_pid:  # re-parented: the pool's process is gone
            os._exit(1)


def _worker_start(parent_pid: int, poll_s: float, initializer: Optional[Callable[..., Any]], initargs: tuple) -> None:
    threading.Thread(target=_exit_with_parent, args=(parent_pid, poll_s), name="brrt-parent-watch",
                     daemon=True).start()
    if initializer is not None:
        initializer(*initargs)


def process_pool(
    workers: int,
    initializer: Optional[Callable[..., Any]] = None,
    initargs: tuple = (),
    *,
    poll_s: float = PARENT_POLL_S,
) -> ProcessPoolExecutor:
    """A spawn-context pool of ``workers`` processes that exit within ``poll_s`` of their parent's death.

    ``initializer(*initargs)`` runs in each worker after the watch starts (it must be picklable, as for
    :class:`~concurrent.futures.ProcessPoolExecutor`)."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not poll_s > 0:
        raise ValueError(f"poll_s must be > 0, got {poll_s}")
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=get_context("spawn"),
        initializer=_worker_start,
        initargs=(os.getpid(), float(poll_s), initializer, tuple(initargs)),
    )
