"""The symbolic time limit counts this process's CPU time, so whether a step finishes does not depend on load."""

import time

import pytest

from certify.analysis.symbolic import _SimplifyTimeout, _time_limit


def test_waiting_does_not_use_the_budget():
    # 0.6 s of wall time with no CPU work: a wall-clock limit of 0.2 s would fire, a CPU-time limit must not
    with _time_limit(0.2):
        time.sleep(0.6)


def test_cpu_work_is_interrupted_at_the_budget():
    start = time.process_time()
    with pytest.raises(_SimplifyTimeout):
        with _time_limit(0.2):
            while time.process_time() - start < 10.0:
                sum(range(1000))
    assert time.process_time() - start < 5.0


def test_the_timer_is_disarmed_after_the_block():
    with _time_limit(0.05):
        pass
    start = time.process_time()
    while time.process_time() - start < 0.2:  # would raise if the timer were still armed
        sum(range(1000))
