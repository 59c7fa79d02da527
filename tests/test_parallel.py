"""brrt.parallel: spawn pools whose workers end with their parent, even one killed by a signal."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import types
from pathlib import Path

import pytest

from brrt.parallel import process_pool

SRC = Path(__file__).resolve().parents[1] / "src"

# A parent that starts one worker, prints its pid, gives it a long task and waits; `plain` uses the bare
# spawn pool of before, for the control case.
PARENT = textwrap.dedent(
    """
    import os, sys, time
    sys.path.insert(0, {src!r})
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context
    from brrt.parallel import process_pool

    if __name__ == "__main__":
        if sys.argv[1] == "plain":
            pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))
        else:
            pool = process_pool(1, poll_s=0.1)
        print(pool.submit(os.getpid).result(), flush=True)
        pool.submit(time.sleep, 120)
        time.sleep(120)
    """
)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return "\nState:\tZ" not in state  # a zombie no reaper collected has exited all the same


def _worker_after_parent_killed(tmp_path: Path, kind: str, wait_s: float) -> tuple[int, bool]:
    script = tmp_path / "parent.py"
    script.write_text(PARENT.format(src=str(SRC)))
    parent = subprocess.Popen([sys.executable, str(script), kind], stdout=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        assert _alive(worker)
        parent.send_signal(signal.SIGKILL)  # no clean-up runs in the parent
        parent.wait(10)
        deadline = time.monotonic() + wait_s
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        return worker, _alive(worker)
    finally:
        parent.kill()


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_workers_exit_when_their_parent_is_killed(tmp_path):
    worker, alive = _worker_after_parent_killed(tmp_path, "watched", wait_s=10.0)
    assert not alive, f"worker {worker} outlived its killed parent"


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_a_bare_spawn_pool_leaves_its_worker_behind(tmp_path):
    """The control: what the watch is for (the pools of before lived on, idle, after `kill`)."""
    worker, alive = _worker_after_parent_killed(tmp_path, "plain", wait_s=1.0)
    try:
        assert alive
    finally:
        if _alive(worker):
            os.kill(worker, signal.SIGKILL)


def test_initializer_runs_in_each_worker_and_results_come_back(tmp_path):
    with process_pool(2, os.chdir, (str(tmp_path),)) as pool:
        assert set(pool.map(_cwd, range(4))) == {str(tmp_path)}
        assert os.getpid() not in set(pool.map(_pid, range(4)))


def _cwd(_: int) -> str:
    return os.getcwd()


def _pid(_: int) -> int:
    return os.getpid()


class _Exited(Exception):
    pass


def test_the_watch_exits_once_its_parent_is_gone_and_not_before(monkeypatch):
    """The watch loop itself, on a fake clock and a fake ppid: timing-free (the tests above are end to end)."""
    from brrt import parallel

    ppids = iter([4242, 4242, 4242, 1])  # the parent for three polls, then re-parented to init
    sleeps, exits = [], []

    def _exit(code):
        exits.append(code)
        raise _Exited

    monkeypatch.setattr(parallel, "time", types.SimpleNamespace(sleep=sleeps.append))
    monkeypatch.setattr(parallel, "os", types.SimpleNamespace(getppid=lambda: next(ppids), _exit=_exit))
    with pytest.raises(_Exited):
        parallel._exit_with_parent(4242, 0.25)
    assert sleeps == [0.25] * 4 and exits == [1]


def test_each_worker_starts_its_watch_before_the_initializer(monkeypatch):
    from brrt import parallel

    events = []

    class Thread:
        def __init__(self, target, args, name, daemon):
            events.append(("thread", target, args, daemon))

        def start(self):
            events.append(("start",))

    monkeypatch.setattr(parallel, "threading", types.SimpleNamespace(Thread=Thread))
    parallel._worker_start(4242, 0.25, lambda *a: events.append(("init", a)), (1, 2))
    assert events == [("thread", parallel._exit_with_parent, (4242, 0.25), True), ("start",), ("init", (1, 2))]


def test_the_pool_hands_each_worker_this_pid_and_the_poll(monkeypatch):
    from brrt import parallel

    made = {}
    monkeypatch.setattr(parallel, "ProcessPoolExecutor", lambda **kw: made.update(kw) or "pool")
    assert parallel.process_pool(3, print, ("x",), poll_s=1) == "pool"
    assert made["max_workers"] == 3 and made["mp_context"].get_start_method() == "spawn"
    assert made["initializer"] is parallel._worker_start and made["initargs"] == (os.getpid(), 1.0, print, ("x",))


@pytest.mark.parametrize("workers, poll_s, says", [
    (0, 0.5, "workers must be >= 1, got 0"),
    (-1, 0.5, "workers must be >= 1, got -1"),
    (1, 0.0, "poll_s must be > 0, got 0.0"),
    (1, float("nan"), "poll_s must be > 0, got nan"),
])  # fmt: skip
def test_bad_settings_are_refused(workers, poll_s, says):
    with pytest.raises(ValueError, match=f"^{re.escape(says)}$"):
        process_pool(workers, poll_s=poll_s)
