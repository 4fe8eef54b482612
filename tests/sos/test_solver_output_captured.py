"""Solver output never reaches the terminal: Clarabel's own prints and a Rust panic (with RUST_BACKTRACE=1)
become the result's status and one-line message, captured at the file-descriptor level."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from certify.sos.result import solver_log_summary

PANIC = ("thread '<unnamed>' panicked at src/solver/core/cones/psdtrianglecone.rs:301:14:\n"
         "Eigval error: Eigen(1)\nstack backtrace:\n   0: rust_begin_unwind\n"
         "             at /rustc/library/std/src/panicking.rs:652:5\n   1: clarabel::solver::core::cones\n"
         "note: Some details are omitted, run with `RUST_BACKTRACE=full` for a verbose backtrace.\n")

SCRIPT = textwrap.dedent('''
    import os, sys
    import clarabel
    from certify.sos import Polynomial, SOSProgram

    x, y = Polynomial.variables_of(("x", "y"))
    prog = SOSProgram(("x", "y"))
    prog.add_sos((x**2 + y**2) ** 2 + 1)
    talkative = prog.solve(time_limit=20, solver="clarabel", verbose=True)  # Clarabel prints its banner and table

    class PanicException(BaseException):  # what pyo3 raises for a Rust panic
        pass

    def panicking_solver(*args, **kwargs):
        os.write(2, PANIC.encode())  # Rust writes the panic straight to fd 2
        raise PanicException("Eigval error: Eigen(1)")

    clarabel.DefaultSolver = panicking_solver
    prog2 = SOSProgram(("x", "y"))
    prog2.add_sos((x**2 + y**2) ** 2)
    panicked = prog2.solve(time_limit=20, solver="clarabel")
    sys.stdout.flush()
    os.write(1, f"RESULT {talkative.status}|{panicked.status}|{panicked.message}\\n".encode())
''')


def test_clarabel_prints_and_panics_stay_off_the_terminal():
    done = subprocess.run([sys.executable, "-c", f"PANIC = {PANIC!r}\n" + SCRIPT], capture_output=True, text=True,
                          timeout=120, env={"RUST_BACKTRACE": "1", "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no banner, no panic, no backtrace
    lines = done.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith("RESULT "), done.stdout[:500]
    talkative, panicked, message = lines[0][len("RESULT "):].split("|", 2)
    assert talkative == "feasible" and panicked == "unknown"
    assert "solver failed" in message and "Eigval error: Eigen(1)" in message
    assert "rust_begin_unwind" not in message and "note:" not in message  # the backtrace is dropped


def test_log_summary_keeps_the_panic_message_not_the_backtrace():
    assert solver_log_summary(PANIC) == ("thread '<unnamed>' panicked at src/solver/core/cones/psdtrianglecone.rs:"
                                         "301:14: | Eigval error: Eigen(1)")
    assert solver_log_summary("iter 1\niter 2\niter 3\niter 4") == "iter 2 | iter 3 | iter 4"


def test_a_reused_capture_file_holds_only_the_new_output():
    """captured_output keeps its emptied temporary file for the next capture: each capture must read exactly
    what was written during it (C-level fd writes included), nothing left over from the one before, also nested."""
    import os

    from certify.sos.backends import captured_output

    first, second, outer, inner = [], [], [], []
    with captured_output(first):
        os.write(1, b"a long first line of solver output\n")
    with captured_output(second):
        os.write(2, b"short\n")
    with captured_output(outer):
        os.write(1, b"outer before\n")
        with captured_output(inner):
            print("inner")
        os.write(1, b"outer after\n")
    with captured_output(second):
        pass
    assert first == ["a long first line of solver output"] and second == ["short"]
    assert inner == ["inner"] and outer == ["outer before\nouter after"]
