"""A child process whose stdout lines a test or a benchmark waits on, with timeouts (never sleeps)."""
from __future__ import annotations

import queue
import re
import subprocess
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the child runs from the checkout (its modules by -m)


class LineProcess:
    """A child process whose stdout lines tests wait on (`wait_line`, with a timeout); its stderr is
    collected as it comes, so a chatty child never blocks on a full pipe."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None, stdin: bool = False):
        self.argv = argv
        self.process = subprocess.Popen(argv, cwd=ROOT, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        stdin=subprocess.PIPE if stdin else subprocess.DEVNULL, env=env)
        self.lines: queue.SimpleQueue = queue.SimpleQueue()
        self.stdout: list[str] = []
        self.stderr_lines: list[str] = []
        self._readers = [threading.Thread(target=self._pump, daemon=True),
                         threading.Thread(target=lambda: self.stderr_lines.extend(self.process.stderr), daemon=True)]
        for reader in self._readers:
            reader.start()

    @property
    def stderr(self) -> str:
        return "".join(self.stderr_lines)

    def _pump(self) -> None:
        for line in self.process.stdout:
            self.stdout.append(line)
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)  # end of output: waiters stop at once instead of timing out

    def wait_line(self, pattern: str, timeout_s: float) -> re.Match:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no line matching {pattern!r} within {timeout_s} s from {self.argv[:7]}:\n"
                                     f"{''.join(self.stdout)}{self.stderr}") from None
            if line is None:
                self.process.wait(5)
                raise AssertionError(f"{self.argv[:7]} ended ({self.process.returncode}) before {pattern!r}:\n"
                                     f"{''.join(self.stdout)}{self.stderr}")
            m = re.search(pattern, line)
            if m:
                return m

    def finish(self, timeout_s: float = 30.0) -> int:
        """Wait for the exit (and the rest of its output); the exit code."""
        code = self.process.wait(timeout_s)
        for reader in self._readers:
            reader.join(5.0)
        return code

    def said(self) -> str:
        """Everything it printed so far: stdout, then stderr."""
        return "".join(self.stdout) + self.stderr
