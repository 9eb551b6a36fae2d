"""Closed loop across hosts (network namespaces) with added link delay, and lockstep ticks/s across hosts.

    python -m benchmarks.multihost [--duration-s 15] [--delays-ms 0 1 5] [--lockstep-s 10]   (root)

Three namespaced hosts (hil.testing.netns): ops (router, recorder, `hil up`), ctl (controller,
platform), rig (plant adapter). The rig's link to the router goes through hil.testing.delay_relay,
which adds the delay to each direction of that link (a round trip gains 2 x delay). Each run
is `hil up` of a generated manifest through the hosts' agents; the figures come from the
recording (benchmarks.realtime_loop.loop_figures): command latency at the adapter (paired by
measurement_seq) and missed deadlines. Prints numbers; not a test.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.realtime_loop import loop_figures
from hil.testing import netns

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def _start(net, host: str, argv: list[str], ready: str, procs: list) -> subprocess.Popen:
    proc = subprocess.Popen(net.argv(host, argv), cwd=ROOT, stdout=subprocess.PIPE, text=True)
    procs.append(proc)
    for line in proc.stdout:
        if line.startswith(ready):
            return proc
    raise RuntimeError(f"{argv[2:4]} on {host} ended before {ready!r}")


def _manifest(path: Path, router: str, rig_connect: str, mode: str, duration_s: float, out: Path) -> None:
    path.write_text(f'''[session]
name = "bench"
scenario = "paper-c"
time_mode = "{mode}"
set = ["duration_s={duration_s}"]
[operator]
connect = ["{router}"]
[routers.lab]
host = "ops"
listen = ["{router}"]
[hosts.ops]
connect = ["{router}"]
services = ["recorder"]
[hosts.ctl]
connect = ["{router}"]
services = ["controller", "platform"]
[hosts.rig]
connect = ["{rig_connect}"]
services = ["plant"]
[services.recorder]
out = "{out}"
''')


def run_one(net, tmp: Path, delay_ms: float, mode: str, duration_s: float) -> tuple[int, str, Path]:
    """One `hil up` on fresh router, relay and agents; returns (exit code, its output, the recording)."""
    procs: list[subprocess.Popen] = []
    ops, rig = net.address("ops"), net.address("rig")
    router = f"tcp/{ops}:7447"
    try:
        _start(net, "ops", [PY, "-m", "hil.transport.router", "--site", "lab", "--listen", router, "--lease-ms", "1000"], "ready ", procs)
        _start(net, "rig", [PY, "-m", "hil.testing.delay_relay", "--listen", f"{rig}:7448", "--to", f"{ops}:7447",
                            "--delay-ms", str(delay_ms)], "ready relay", procs)
        for host in ("ops", "ctl", "rig"):
            connect = f"tcp/{rig}:7448" if host == "rig" else router
            _start(net, host, [PY, "-m", "hil.cli.main", "agent", "--host", host, "--connect", connect,
                               "--log-dir", str(tmp / f"agent-{host}")], "ready agent", procs)
        out = tmp / f"bench-{mode}-{delay_ms:g}ms.mcap"
        manifest = tmp / "manifest.toml"
        _manifest(manifest, router, f"tcp/{rig}:7448", mode, duration_s, out)
        done = subprocess.run(net.argv("ops", [PY, "-m", "hil.cli.main", "up", str(manifest)]), cwd=ROOT,
                              capture_output=True, text=True, timeout=duration_s * 3 + 180)
        return done.returncode, done.stdout + done.stderr, out
    finally:
        for proc in reversed(procs):
            proc.terminate()
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()


def one_way_ms(path: Path) -> str:
    """p50/p99 of controller/command publish - plant/measurement publish, paired by measurement_seq (one clock)."""
    import numpy as np

    from hil.recording.reader import open_recording

    rec = open_recording(path)
    meas = rec.stream(next(tp for tp in rec.topics if tp.endswith("/plant/measurement")))
    cmds = rec.stream(next(tp for tp in rec.topics if tp.endswith("/controller/command")))
    sent = dict(zip(np.asarray(meas["header.seq"]).tolist(), np.asarray(meas["header.publish_time_ns"]).tolist()))
    gaps = np.array([c - sent[m] for m, c in zip(np.asarray(cmds["measurement_seq"]).tolist(),
                                                  np.asarray(cmds["header.publish_time_ns"]).tolist()) if m in sent])
    if not len(gaps):
        return "none paired"
    return f"p50 {np.percentile(gaps, 50) / 1e6:.2f} ms, p99 {np.percentile(gaps, 99) / 1e6:.2f} ms"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration-s", type=float, default=15.0, help="real-time run length per delay")
    p.add_argument("--delays-ms", type=float, nargs="+", default=[0.0, 1.0, 5.0])
    p.add_argument("--lockstep-s", type=float, default=10.0, help="simulated seconds of the lockstep run (0: none)")
    args = p.parse_args(argv)
    reason = netns.available()
    if reason:
        print(f"benchmarks.multihost: {reason}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp_name, netns.NamespaceHosts(["ops", "ctl", "rig"]) as net:
        tmp = Path(tmp_name)
        print(f"multihost: 3 namespaced hosts, router on ops, rig's link through the delay relay; "
              f"paper-c real time {args.duration_s:g} s per delay")
        for delay in args.delays_ms:
            code, output, out = run_one(net, tmp, delay, "real-time", args.duration_s)
            if code != 0 or not out.exists():
                print(f"delay {delay:g} ms: FAILED ({code}): {output.strip().splitlines()[-3:]}")
                continue
            try:
                f = loop_figures(out)
            except IndexError:  # no command reached the adapter within its period: no latency on plant/timing
                print(f"delay {delay:>3g} ms each way: no command reached the adapter within its period; "
                      f"measurement -> command publish (one way + controller step): {one_way_ms(out)}")
                continue
            print(f"delay {delay:>3g} ms each way: latency p50 {f['p50_us'] / 1e3:6.2f} ms  p99 {f['p99_us'] / 1e3:6.2f} ms"
                  f"  max {f['max_us'] / 1e3:6.2f} ms; missed {f['misses']}/{f['periods']} "
                  f"({100 * f['miss_fraction']:.2f} %); ARMED {100 * f['armed_fraction']:.1f} % of periods"
                  + (f"; SAFE: {f['safe'][0]}" if f["safe"] else ""))
        if args.lockstep_s > 0:
            code, output, _ = run_one(net, tmp, 0.0, "lockstep", args.lockstep_s)
            line = next((ln for ln in output.splitlines() if ln.startswith("finished:")), output.strip()[-200:])
            print(f"lockstep across hosts, no added delay: {line}" + ("" if code == 0 else f" (exit {code})"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
