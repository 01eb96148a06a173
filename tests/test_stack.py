"""A stack's supervisor: a process that exits is started again after its backoff, doubling,
and one that keeps crashing is given up; real child processes, a stepped clock."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from cli.stack import Backoff, Proc, Supervisor


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _exited(p: Proc, timeout_s: float = 10.0) -> None:
    assert p.popen is not None
    p.popen.wait(timeout=timeout_s)


def test_a_crashed_process_is_restarted_after_a_doubling_backoff_then_given_up(
    tmp_path: Path,
) -> None:
    crashing = Proc(
        name="crasher",
        argv=[sys.executable, "-c", "print('run'); raise SystemExit(3)"],
        log_path=tmp_path / "crasher.log",
    )
    steady = Proc(
        name="steady",
        argv=[sys.executable, "-c", "import time; time.sleep(60)"],
        log_path=tmp_path / "steady.log",
    )
    said: list[str] = []
    clock = Clock()
    sup = Supervisor(
        procs=[crashing, steady],
        backoff=Backoff(first_s=1.0, max_s=3.0, limit=3, window_s=100.0),
        say=lambda message, tail: said.append(message),
        clock=clock,
    )
    crashing.start()
    steady.start()
    try:
        waits = []
        for _ in range(3):
            _exited(crashing)
            sup.poll()  # noticed: a restart is due after the backoff
            assert "restarting in" in said[-1] and "code 3" in said[-1]
            waits.append(float(said[-1].split("restarting in ")[1].split(" s")[0]))
            clock.now += waits[-1] - 0.01
            sup.poll()
            assert said[-1].startswith("crasher exited")  # (not yet)
            clock.now += 0.02
            sup.poll()
            assert said[-1] == "crasher restarted"
        assert waits == [1.0, 2.0, 3.0]  # doubling, capped
        _exited(crashing)
        sup.poll()
        assert sup.given_up == ["crasher"] and "given up" in said[-1]
        assert steady.returncode is None  # left alone
        assert (tmp_path / "crasher.log").read_text().split() == ["run"] * 4  # appended
    finally:
        for p in (crashing, steady):
            if p.popen is not None and p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()


def test_crashes_outside_the_window_do_not_count(tmp_path: Path) -> None:
    p = Proc(
        name="rare", argv=[sys.executable, "-c", "raise SystemExit(1)"], log_path=tmp_path / "r.log"
    )
    said: list[str] = []
    clock = Clock()
    sup = Supervisor(
        procs=[p],
        backoff=Backoff(first_s=1.0, max_s=8.0, limit=1, window_s=10.0),
        say=lambda message, tail: said.append(message),
        clock=clock,
    )
    p.start()
    for _ in range(3):  # one crash a minute: always the first in its window
        _exited(p)
        sup.poll()
        assert "restarting in 1 s (crash 1 of" in said[-1]
        clock.now += 60.0
        sup.poll()
        assert said[-1] == "rare restarted"
    time.sleep(0.1)
    assert not sup.given_up
    p.popen.wait(timeout=10)
