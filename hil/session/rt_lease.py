"""One real-time session per host: the lease a `--rt-priority` session holds while it runs.

Two SCHED_FIFO sessions on one host share the loop's CPUs at the same priority, and a FIFO thread is
never preempted by its equal: each session's plant and controller then wait for the other's to block,
and both miss deadlines that no priority, pinning or machine load explains (measured: a second session's
services on the same CPUs held a controller's answer back 4.5-15 ms, and the adapter's own wake-up up
to 204 ms, while a SCHED_FIFO 99 watcher saw both CPUs run). So a real-time session with real-time
scheduling first takes this host's lease, an exclusive `flock` on LEASE_FILE that the kernel drops
when the holder's process ends, however it ends: no stale lease after a crash. Who holds it is written
into the file, for the message of the session that finds it taken.

Sessions without real-time scheduling (lockstep, `--no-rt-priority`) take no lease: they claim no
priority, and the priorities protect the loop from them.
"""
from __future__ import annotations

import fcntl
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

LEASE_FILE_ENV = "HIL_RT_LEASE_FILE"  # another lease file (a host with several isolated CPU sets)
WAIT_ENV = "HIL_RT_WAIT_S"  # the default of `hil run --rt-wait-s` (the test suite waits for its turn)
POLL_S = 0.1  # how often a waiting session tries again (flock has no timeout of its own)


def lease_file() -> Path:
    """The host's lease file: /run/lock when this user may write there (one for every user), else the temp dir."""
    if os.environ.get(LEASE_FILE_ENV):
        return Path(os.environ[LEASE_FILE_ENV])
    run_lock = Path("/run/lock")
    base = run_lock if run_lock.is_dir() and os.access(run_lock, os.W_OK) else Path(tempfile.gettempdir())
    return base / "heave-hil-realtime.lock"


def default_wait_s() -> float:
    text = os.environ.get(WAIT_ENV, "0")
    try:
        wait_s = float(text)
    except ValueError:
        raise ValueError(f"{WAIT_ENV}={text!r}: expected a number of seconds") from None
    if not wait_s >= 0:
        raise ValueError(f"{WAIT_ENV}={text!r}: expected a number of seconds >= 0")
    return wait_s


@dataclass(frozen=True)
class Holder:
    """Who holds the lease, as it wrote itself into the file."""

    pid: int
    session: str
    what: str  # the command line, shortened
    since_unix_s: float

    def describe(self) -> str:
        since = time.strftime("%H:%M:%S", time.localtime(self.since_unix_s))
        return f"pid {self.pid}, session {self.session!r}, {self.what}, since {since}"


class HostBusy(RuntimeError):
    """Another real-time session holds this host's lease (and kept it for the whole wait)."""

    def __init__(self, holder: Holder | None, waited_s: float, path: Path) -> None:
        who = holder.describe() if holder is not None else "a process that did not say who it is"
        if waited_s > 0:
            text = f"another real-time session still runs on this host after {waited_s:g} s of waiting ({who}; lease {path})"
        else:
            text = (f"another real-time session runs on this host ({who}; lease {path}): its SCHED_FIFO loop would "
                    "share these CPUs at the same priority; --rt-wait-s S waits up to S s for it to end, "
                    "--no-rt-priority runs without real-time scheduling")
        super().__init__(text)
        self.holder = holder


class RealTimeLease:
    """The host's real-time lease, held from `acquire` until `release` (or the process's end)."""

    def __init__(self, session: str, path: Path | None = None) -> None:
        self.session = session
        self.path = path or lease_file()
        self._fd: int | None = None

    def acquire(self, wait_s: float = 0.0, say: Callable[[str], None] = lambda _line: None,
                clock: Callable[[], float] = time.monotonic, nap: Callable[[float], None] = time.sleep) -> "RealTimeLease":
        """Take the lease, waiting up to `wait_s` for its holder to end (saying once that it waits); HostBusy
        if it is still held then."""
        fd = _open_shared(self.path)
        try:
            deadline = clock() + wait_s
            said = False
            while not self._try_lock(fd):
                holder = read_holder(self.path)
                if clock() >= deadline:
                    raise HostBusy(holder, wait_s, self.path)
                if not said:
                    say(f"real-time lease: waiting up to {wait_s:g} s for the session that holds it "
                        f"({holder.describe() if holder else 'unknown holder'})")
                    said = True
                nap(min(POLL_S, max(0.0, deadline - clock())))
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        self._write_holder(fd)
        return self

    @staticmethod
    def _try_lock(fd: int) -> bool:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            return False

    def _write_holder(self, fd: int) -> None:
        if fcntl.fcntl(fd, fcntl.F_GETFL) & os.O_ACCMODE == os.O_RDONLY:
            return  # another user's file: the lease holds, the note of who holds it stays theirs
        what = " ".join(os.path.basename(a) if i == 0 else a for i, a in enumerate(sys.argv))[:160]
        record = {"pid": os.getpid(), "session": self.session, "what": what, "since_unix_s": time.time()}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(record).encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)  # a reader racing the next holder finds nothing rather than us
            os.close(self._fd)  # closing the only descriptor drops the flock
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> "RealTimeLease":
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _open_shared(path: Path) -> int:
    """The lease file, made writable for every user of the host when we create it (flock needs no write access)."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:
        return os.open(path, os.O_RDONLY)
    try:
        os.fchmod(fd, 0o666)
    except PermissionError:
        pass  # someone else's file: theirs to share
    return fd


def read_holder(path: Path) -> Holder | None:
    """Who wrote itself into the lease file (None: nobody yet, or not readable as a holder)."""
    try:
        record = json.loads(path.read_text() or "null")
        return Holder(int(record["pid"]), str(record["session"]), str(record["what"]), float(record["since_unix_s"]))
    except (OSError, ValueError, TypeError, KeyError):
        return None
