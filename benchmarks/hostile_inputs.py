"""Hostile inputs at scale: 10 000 messages on every key the services subscribe to, during a real-time session.

    python -m benchmarks.hostile_inputs [--per-key 10000] [--attack-s 30] [--seed 7] [--keep FILE.mcap]

`hil run paper-c --mode real-time --rt-priority` on an explicit loopback port, long enough for the attack
(1.5 s lead, --attack-s, --tail-s). Once the plant reports t >= 1.5 s (most hostile commands' own t = 1 s is
stale by then, as in tests/test_hostile_inputs.py; one kind is another controller process's command of the
session time it is sent at, from the runner's t0) a Zenoh client of the session's router puts --per-key
messages on each key of hil.testing.hostile.INPUT_KEYS: rounds of every kind on every key, shuffled,
paced evenly over --attack-s (0: as fast as the link takes them). The intruder's puts are BLOCK: none is
dropped on its side, so every one reaches the router; what each service must refuse of them is counted
from the same payloads (hil.testing.hostile.refused_by) and set against its health.

Prints the numbers; exits 1 with one line if a promise is broken: a service crashed, a rejection was not
counted in its service's health, a service said more invalid_input events than its throttle lets out, a
hostile command was applied, a sample of the session's own senders is missing from the recording, the
recording does not verify, or the attack outlasted the session.
"""
from __future__ import annotations

import argparse
import random
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import zenoh

from benchmarks.proc import rss_kib
from benchmarks.zenoh_floor import _free_loopback_port, cores
from hil.recording.reader import open_recording
from hil.testing import hostile
from hil.testing.line_process import LineProcess
from hil.transport.config import ZenohEndpoints, make_zenoh_config

ROOT = Path(__file__).resolve().parent.parent
SESSION = "local"
LEAD_S = 1.5  # session time the attack starts at (hostile commands say t = 1 s, stale by then, or now)
PROGRESS_TIMEOUT_S = 60.0  # start-up: numba's cache, the setup's envelope checks on a loaded host
RSS_EVERY_S = 0.5
MARGIN_S = 2.0  # session time after the attack's last message: health reports (2 Hz) count its last rejections


class Runner(LineProcess):
    """`hil run ...` in the background; a line not said in time ends the benchmark with one line."""

    def __init__(self, argv: list[str]):
        super().__init__([sys.executable, "-m", "hil.cli.main", *argv])

    def wait_line(self, pattern: str, timeout_s: float) -> re.Match:
        try:
            return super().wait_line(pattern, timeout_s)
        except AssertionError as exc:
            raise SystemExit(f"hostile_inputs: {str(exc).splitlines()[0]}") from None

    def progress_t(self) -> float:
        """The latest session time the runner said (its progress lines, from the plant's health), or -1."""
        for line in reversed(self.stdout):
            m = re.match(r"progress t=([0-9.]+)", line)
            if m:
                return float(m.group(1))
        return -1.0

    def finish(self, timeout_s: float) -> int:
        try:
            code = self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.process.terminate()  # SIGTERM: the runner stops its services and router
            code = self.process.wait(30)
        for reader in self._readers:
            reader.join(5.0)
        return code


class RssWatch:
    """Resident memory of the session's processes, sampled every RSS_EVERY_S while the attack runs."""

    def __init__(self, pids: dict[str, int]):
        self.pids = pids
        self.first = {name: rss_kib(pid) or 0 for name, pid in pids.items()}
        self.peak = dict(self.first)
        self.stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self.stop.wait(RSS_EVERY_S):
            for name, pid in self.pids.items():
                self.peak[name] = max(self.peak[name], rss_kib(pid) or 0)

    def close(self) -> dict[str, int]:
        self.stop.set()
        self._thread.join()
        return {name: rss_kib(pid) or 0 for name, pid in self.pids.items()}


def attack(endpoint: str, seed: int, n_rounds: int, attack_s: float, now_s) -> dict:
    """Put n_rounds rounds on every input key from a client of the router, paced over attack_s (0: unpaced);
    now_s: the session's clock (hil.testing.hostile.session_clock), for the commands of now."""
    intruder = zenoh.open(make_zenoh_config(ZenohEndpoints(mode="client", connect=(endpoint,))))
    try:
        # BLOCK: the intruder's own queue never drops one (what it sent is what reached the router)
        pubs = {k: intruder.declare_publisher(f"hil/{SESSION}/{k}", congestion_control=zenoh.CongestionControl.BLOCK)
                for k in hostile.INPUT_KEYS}
        total = n_rounds * len(hostile.INPUT_KEYS) * len(hostile.KINDS)
        interval_s = attack_s / total if attack_s > 0 else 0.0
        sent, sent_bytes, behind_s = 0, 0, 0.0
        start = time.perf_counter()
        for flood in hostile.rounds(random.Random(seed), n_rounds, now_s):
            for key, payload in flood:
                if interval_s:
                    ahead_s = start + sent * interval_s - time.perf_counter()
                    if ahead_s > 0:
                        time.sleep(ahead_s)  # the pace of the load, not a synchronisation
                    else:
                        behind_s = max(behind_s, -ahead_s)
                pubs[key].put(payload)
                sent += 1
                sent_bytes += len(payload)
        wall_s = time.perf_counter() - start
        return {"sent": sent, "bytes": sent_bytes, "wall_s": wall_s, "behind_s": behind_s}
    finally:
        intruder.close()


def judge(out: Path, said: str, code: int, tally: hostile.Tally, session_s: float) -> tuple[list[str], list[str]]:
    """(lines to print, promises broken) from the recording and what the runner said."""
    lines, broken = [], []
    crashes = hostile.crash_lines(said)
    if crashes or code not in (0, 1):
        broken.append(f"a service crashed (runner exit {code}): {crashes[:1]}")
    rec = open_recording(out)
    if rec.damaged:
        broken.append(f"the recording does not verify: {rec.damage_lines()[:1]}")
    d = hostile.digest(rec, SESSION)
    lines.append("rejections   service     sent to it  must refuse  counted in health")
    for service in hostile.SERVICES:
        got, due = d.rejected_inputs.get(service, 0), tally.to_refuse[service]
        lines.append(f"             {service:<10} {tally.delivered[service]:>11} {due:>12} {got:>18}"
                     + ("" if got >= due else f"   {due - got} NOT counted"))
        if got < due:
            broken.append(f"{service} counted {got} rejections of the {due} hostile inputs it had to refuse")
    said_events = d.refusal_events()
    bound = hostile.refusal_event_bound(session_s)
    kinds = Counter(e.kind for e in d.events)
    lines.append(f"events       invalid_input said per service: {dict(sorted(said_events.items()))} "
                 f"(throttle's bound {bound} each); all events by kind: {dict(kinds.most_common())}")
    for source, n in said_events.items():
        if n > bound:
            broken.append(f"{source} said {n} invalid_input events, more than its throttle's {bound}")
    lines.append(f"applied      plant/state periods with a hostile command on the valves: {d.hostile_applied}")
    if d.hostile_applied:
        broken.append(f"a hostile command was applied in {d.hostile_applied} periods")
    losses = d.losses()
    lost = {s: a.lost for s, a in losses.items() if a.lost}
    dups = {s: a.duplicates for s, a in losses.items() if a.duplicates}
    lines.append(f"own samples  {sum(a.samples for a in losses.values())} in {len(losses)} streams; lost "
                 f"{sum(lost.values())} {lost or ''}; duplicated {sum(dups.values())} {dups or ''}; "
                 f"recorder/rejected {d.kept_apart}; file {out.stat().st_size / 1e6:.1f} MB")
    if lost:
        broken.append(f"{sum(lost.values())} samples of the session's own senders missing from the recording: {lost}")
    missed, periods = sum(d.deadline_missed), len(d.deadline_missed)
    arm = d.arm_outcome()
    lines.append(f"loop         deadline misses {missed}/{periods} ({missed / max(1, periods):.2%}); adapter ended "
                 f"{arm.final}, ARMED {arm.armed_fraction:.1%} of periods"
                 + (f"; SAFE {len(arm.safe_reasons)}x, first: {arm.safe_reasons[0]}" if arm.safe_reasons else ""))
    return lines, broken


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--per-key", type=int, default=10_000, help="hostile messages per input key (whole rounds)")
    p.add_argument("--attack-s", type=float, default=40.0, help="pace the attack over this long (0: unpaced)")
    p.add_argument("--tail-s", type=float, default=15.0,
                   help="session time after the attack's planned end (a loaded host sends slower than planned)")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--no-rt-priority", action="store_true", help="the session without SCHED_FIFO / CPU pinning")
    p.add_argument("--keep", type=Path, help="keep the recording here")
    args = p.parse_args(argv)
    n_kinds, n_keys = len(hostile.KINDS), len(hostile.INPUT_KEYS)
    n_rounds = max(1, -(-args.per_key // n_kinds))
    session_s = LEAD_S + args.attack_s + args.tail_s
    info = cores()
    print(f"hostile inputs: {n_rounds * n_kinds} messages on each of {n_keys} keys ({n_kinds} kinds x {n_rounds} "
          f"rounds, seed {args.seed}), paced over {args.attack_s:g} s, real-time paper-c of {session_s:g} s, "
          f"{info['usable_cores']} usable cores, Python {sys.version.split()[0]}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "hostile.mcap"
        endpoint = f"tcp/127.0.0.1:{_free_loopback_port()}"
        runner = Runner(["run", "paper-c", "--mode", "real-time", "--out", str(out), "--listen", endpoint,
                         "--set", f"duration_s={session_s}",
                         "--no-rt-priority" if args.no_rt_priority else "--rt-priority",
                         # the SAFE and the misses an attack causes are measured here, not the run's verdict
                         "--set", "session.fail_on_unplanned_safe=false", "--set", "session.max_missed_fraction=1.0"])
        try:
            pids = {"router": int(runner.wait_line(r"^router \S+ pid=(\d+)", PROGRESS_TIMEOUT_S).group(1))}
            while len(pids) < 1 + len(hostile.SERVICES):
                m = runner.wait_line(r"started (\w+) pid=(\d+)", PROGRESS_TIMEOUT_S)
                pids[m.group(1)] = int(m.group(2))
            while float(runner.wait_line(r"progress t=([0-9.]+)", PROGRESS_TIMEOUT_S).group(1)) < LEAD_S:
                pass
            rss = RssWatch(pids)
            sent = attack(endpoint, args.seed, n_rounds, args.attack_s, hostile.session_clock(runner.said()))
            ended_t = runner.progress_t()
            rss_end = rss.close()
            code = runner.finish(session_s + 60.0)
        finally:
            if runner.process.poll() is None:
                runner.process.terminate()
                runner.process.wait(30)
        said = runner.said()
        wall_s = sent["wall_s"]
        print(f"sent         {sent['sent'] // n_keys} per key, {sent['sent']} in all, {sent['bytes'] / 1e6:.0f} MB, in "
              f"{wall_s:.1f} s: {sent['sent'] / wall_s:.0f} msg/s, {sent['bytes'] / 1e6 / wall_s:.0f} MB/s (at most "
              f"{sent['behind_s']:.2f} s behind the pace); last at session t = {ended_t:.1f} s of {session_s:g}",
              flush=True)
        runner_refused = re.search(r"refused (\d+) messages on the runner.s inputs", said)
        print(f"runner       refused {runner_refused.group(1) if runner_refused else 'at most 1'} hostile events and "
              f"ticks; exit {code}")
        print("memory       RSS MiB at the attack's start / peak / end: " + ", ".join(
            f"{name} {rss.first[name] / 1024:.0f}/{rss.peak[name] / 1024:.0f}/{rss_end[name] / 1024:.0f}"
            for name in pids))
        tally = hostile.tally(m for r in hostile.rounds(random.Random(args.seed), n_rounds) for m in r)
        lines, broken = judge(out, said, code, tally, session_s)
        if ended_t > session_s - MARGIN_S:  # its last rejections would not be in a health report: nothing judged
            broken.append(f"the session was too short for the attack (its last message at t = {ended_t:.1f} s of "
                          f"{session_s:g}): give it a longer --tail-s")
        for line in lines:
            print(line)
    if broken:
        print(f"hostile_inputs: BROKEN: {'; '.join(broken)}")
        return 1
    print("hostile_inputs: every promise kept")
    return 0


if __name__ == "__main__":
    sys.exit(main())
