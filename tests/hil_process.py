"""A `python -m hil.cli.main ...` child process whose stdout lines tests wait on (no tests here).

LineProcess (hil.testing.line_process) is shared with the benchmarks; ROOT and LineProcess are re-exported.
"""
from __future__ import annotations

import subprocess
import sys

from hil.testing.line_process import ROOT, LineProcess

__all__ = ["ROOT", "HilProcess", "LineProcess", "hil_in_process"]


class HilProcess(LineProcess):
    """`hil ARGS...` in the background."""

    def __init__(self, *args: str):
        super().__init__([sys.executable, "-m", "hil.cli.main", *args])


def hil_in_process(*args: str) -> subprocess.CompletedProcess:
    """`hil ARGS` run in this process: the same code as the command, without its ~1 s (several on a
    busy host) of interpreter start-up, which could let a timed session run past what a test waits for."""
    import contextlib
    import io

    from hil.cli import main as cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(args))
    return subprocess.CompletedProcess(list(args), code, out.getvalue(), err.getvalue())
