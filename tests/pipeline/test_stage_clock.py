"""Seconds per stage of run_problem (certify/pipeline/run.py): wall and CPU time, named in pipeline order."""

import time

from certify.model.problem import load_problem
from certify.pipeline.run import StageClock, run_problem
from helpers import PROBLEMS


def test_clock_separates_wall_from_cpu_and_sums_a_recurring_stage():
    clock = StageClock()
    with clock("sleep"):
        time.sleep(0.05)  # wall time without CPU time
    with clock("sleep"):
        time.sleep(0.05)
    wall, cpu = clock.timings["sleep"]
    assert wall >= 0.1 and cpu < 0.05
    assert clock.summary().startswith("seconds per stage (CPU): sleep ")


def test_run_problem_reports_its_stages():
    messages = []
    outcome = run_problem(load_problem(PROBLEMS / "linear-siso-minphase.toml"), validation=False,
                          progress=messages.append)
    assert list(outcome.timings) == ["normal form", "synthesis", "input bounds", "gamma"]
    assert all(wall >= 0 and cpu >= 0 for wall, cpu in outcome.timings.values())
    assert messages[-1].startswith("linear-siso-minphase: seconds per stage (CPU): normal form ")
