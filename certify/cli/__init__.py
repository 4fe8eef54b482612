"""The command line (stage: cli): arguments in, printed results and exit codes out.

Takes command-line arguments; gives printed results and exit codes by running the pipeline (run, check,
gamma, simulate, report, sweep); ``main`` dispatches to one module per subcommand (``certify/cli/<name>.py``).
"""

from certify.cli.main import main

__all__ = ["main"]
