"""brrt.progress: a tqdm bar on a terminal, plain lines in a log."""

from __future__ import annotations

import io

import numpy as np
import pytest
from tqdm import tqdm

from brrt.progress import LogLines, progress_bar


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_line_per_interval_and_one_at_the_end():
    out, clock = io.StringIO(), _Clock()
    bar = LogLines(100, "evaluate", "run", interval_s=30, stream=out, clock=clock)
    for _ in range(10):  # 10 runs in 20 s: no line yet
        clock.t += 2
        bar.update(1)
    assert out.getvalue() == ""
    for _ in range(10):  # 10 more in another 20 s: one line, at 30 s
        clock.t += 2
        bar.update(1)
    clock.t += 60
    bar.update(80)
    bar.close()
    bar.close()  # the count has not moved since the last line: no repeat
    assert out.getvalue().splitlines() == [
        "evaluate: 15/100 run (15 %), 30 s elapsed, about 170 s left",
        "evaluate: 100/100 run (100 %), 100 s elapsed",
    ]


def test_the_last_line_is_not_repeated_and_a_transient_counter_leaves_none():
    out, clock = io.StringIO(), _Clock()
    with LogLines(4, "fit", "batch", interval_s=1, stream=out, clock=clock) as bar:
        clock.t = 5
        bar.update(4)  # written here (interval passed), so close writes nothing more
    assert out.getvalue().splitlines() == ["fit: 4/4 batch (100 %), 5 s elapsed"]
    out = io.StringIO()
    with LogLines(4, "fit", "batch", interval_s=10, leave=False, stream=out, clock=clock) as bar:
        bar.update(4)
    assert out.getvalue() == ""


def test_a_counter_closed_short_of_its_total_gives_no_time_left():
    out, clock = io.StringIO(), _Clock()
    with LogLines(170, "finetune", "epoch", interval_s=30, stream=out, clock=clock) as bar:
        for _ in range(72):  # an early stop at epoch 72 of 170, 0.25 s an epoch
            clock.t += 0.25
            bar.update(1)
        assert bar.line() == "finetune: 72/170 epoch (42 %), 18 s elapsed, about 24 s left"
    assert out.getvalue().splitlines() == ["finetune: 72/170 epoch (42 %), 18 s elapsed"]


def test_an_unknown_total_gives_a_count_without_a_percentage():
    clock = _Clock()
    bar = LogLines(None, "scan", "point", stream=io.StringIO(), clock=clock)
    clock.t = 3
    bar.update(7)
    assert bar.line() == "scan: 7 point, 3 s elapsed"


def test_a_postfix_follows_the_count_in_the_next_line():
    out, clock = io.StringIO(), _Clock()
    bar = LogLines(10, "finetune", "epoch", interval_s=5, stream=out, clock=clock)
    bar.set_postfix({"train": 0.0061234}, val=0.012812, note="x")
    clock.t = 6
    bar.update(2)
    bar.set_postfix(val=0.5)  # replaces the values, as tqdm's does
    clock.t = 20
    bar.update(8)
    bar.close()
    assert out.getvalue().splitlines() == [
        "finetune: 2/10 epoch (20 %), 6 s elapsed, about 24 s left; train=0.006123, val=0.01281, note=x",
        "finetune: 10/10 epoch (100 %), 20 s elapsed; val=0.5",
    ]


def test_numpy_values_are_shortened_like_python_floats():
    bar = LogLines(3, "fit", "epoch", stream=io.StringIO(), clock=_Clock())
    bar.set_postfix(a=np.float32(0.012812345), b=np.float64(0.012812345), n=np.int64(12), ok=True, f=0.5)
    assert bar.postfix == "a=0.01281, b=0.01281, n=12, ok=True, f=0.5"


def test_progress_bar_picks_by_terminal_and_by_request():
    assert isinstance(progress_bar(3, "x", "u", stream=io.StringIO()), LogLines)
    assert isinstance(progress_bar(3, "x", "u", stream=_Tty()), tqdm)
    assert isinstance(progress_bar(3, "x", "u", True, stream=io.StringIO()), tqdm)
    off = progress_bar(3, "x", "u", False, stream=_Tty())
    off.update(2)
    off.set_postfix(loss=0.1)
    off.close()
    assert not isinstance(off, (LogLines, tqdm)) and off.n == 2


def test_a_nonpositive_interval_is_refused():
    with pytest.raises(ValueError, match="interval_s"):
        LogLines(3, "x", "u", interval_s=0)
