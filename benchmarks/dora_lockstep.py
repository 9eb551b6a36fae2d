"""Lockstep ticks/s of `hil run paper-c --mode lockstep` beside a dora-rs 1.1 dataflow of the same shape.

    python -m benchmarks.dora_lockstep [--duration-s 20] [--runs 3] [--loop-link router] [--work bare]

Prints numbers, asserts nothing (issue target: ours / dora >= 1.0). The dataflow (benchmarks/dora_dataflow/)
has four Python nodes, plant, controller, platform and recorder, exchanging per tick what ours does:
platform/state k+2 on measurement k (to plant, controller, recorder), measurement k+1 after tick k (to
controller, platform, recorder), command k and status k (to plant and recorder), plant/state k (to the
recorder), every 10th tick the viz streams; the next tick waits for the previous one. The payloads are
real: one message per stream from a short recording of ours made in the same run, sent as pyarrow
UInt8Arrays of that size. Work "bare" (default): the nodes do nothing else (dora's floor for this shape);
"protobuf": every send encodes and every receive decodes the real message type, and the recorder parses
each header and writes an MCAP file (ours also runs the plant model and the control law: dora's nodes do not).

dora runs in a venv of its own (benchmarks/dora_dataflow/requirements.txt, made once under
.cache/dora-venv-*), never the project's, with `dora run` (no coordinator or daemon left behind) in a
network namespace of its own that has only loopback (root and util-linux's unshare; else dora's own
loopback binding, multicast scouting off). Runs alternate dora / ours, the same number of ticks each.
CPU per tick per process: ours from /proc (benchmarks.lockstep_speed.SessionProbe), dora's from each
node's own os.times() and the `dora run` process (daemon and coordinator) from /proc.
"""
from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mcap.reader import make_reader

from benchmarks import lockstep_speed
from benchmarks.lockstep_speed import SessionProbe, format_cpu, run_once
from hil.transport import keys

REPO = Path(__file__).resolve().parent.parent
DATAFLOW_DIR = Path(__file__).resolve().parent / "dora_dataflow"
REQUIREMENTS = DATAFLOW_DIR / "requirements.txt"
PB2_PATH = REPO / "hil" / "messages" / "heave_hil_pb2.py"
DORA_VERSION = "1.1.0"

# Our recorded topic (after hil/<session>/) -> the dora stream (node/output) carrying it, and its heave_hil message
# type (None: a Foxglove schema, sent as its recorded bytes in every work mode; 0.2 messages a tick).
STREAMS = {
    "platform/state": ("platform/state", "PlatformState"),
    "viz/platform": ("platform/viz", None),
    "plant/measurement": ("plant/measurement", "PlantMeasurement"),
    "plant/state": ("plant/state", "PlantState"),
    "viz/crane": ("plant/viz", None),
    "controller/command": ("controller/command", "ValveCommand"),
    "controller/status": ("controller/status", "ControllerStatus"),
}
RECEIVERS = {  # who takes each dora stream (ours: the same subscribers)
    "platform/state": "plant, controller, recorder", "platform/viz": "recorder",
    "plant/measurement": "controller, platform, recorder", "plant/state": "recorder", "plant/viz": "recorder",
    "controller/command": "plant, recorder", "controller/status": "recorder",
}
DORA_CPU_ORDER = ("plant", "controller", "platform", "recorder", "dora-run", "total")


class BenchError(RuntimeError):
    """A step of the benchmark failed (the message says which)."""


# -- dora's own venv ---------------------------------------------------------------------------------
def venv_dir() -> Path:
    tag = hashlib.sha1(REQUIREMENTS.read_bytes()).hexdigest()[:12]
    return REPO / ".cache" / f"dora-venv-{tag}"


def ensure_venv(say=print) -> Path:
    """The benchmark's dora venv (made once from requirements.txt; a new pin makes a new one)."""
    venv = venv_dir()
    ready = venv / ".ready"
    if ready.exists():
        return venv
    if venv.exists():
        shutil.rmtree(venv)  # a half-made one from an interrupted install
    base = shutil.which("python3.11") or sys.executable
    say(f"making dora's venv {venv.relative_to(REPO)} (once; pip from the package index)")
    for argv in ([base, "-m", "venv", str(venv)],
                 [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                  "--only-binary", ":all:", "-r", str(REQUIREMENTS)]):
        done = subprocess.run(argv, capture_output=True, text=True)
        if done.returncode != 0:
            lines = [ln for ln in done.stderr.splitlines() if ln.strip() and "is ignored" not in ln]
            raise BenchError(f"{' '.join(argv[:4])}... failed: {lines[-1] if lines else done.returncode}")
    version = subprocess.run([str(venv / "bin" / "dora"), "--version"], capture_output=True, text=True).stdout.strip()
    if DORA_VERSION not in version:
        raise BenchError(f"dora's venv has {version!r}, not dora-cli {DORA_VERSION}")
    ready.touch()
    return venv


# -- the shape, from a recording of ours ---------------------------------------------------------------
def measure_shape(recording: Path, ticks: int) -> dict[str, dict]:
    """Per dora stream: messages per tick, mean bytes, how often it goes out (the viz streams every
    VIZ_DECIMATION-th tick), and one real payload (the one nearest the mean size), from the MCAP file of a
    session of `ticks` ticks (read with the mcap package)."""
    payloads: dict[str, list[bytes]] = collections.defaultdict(list)
    with open(recording, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages():
            suffix = "/".join(channel.topic.split("/")[2:])  # hil/<session>/<service>/<stream>
            if suffix in STREAMS:
                payloads[suffix].append(message.data)
    missing = sorted(set(STREAMS) - set(payloads))
    if missing:
        raise BenchError(f"the recording {recording} has no {', '.join(missing)}")
    shape = {}
    for topic, (stream, type_name) in STREAMS.items():
        found = payloads[topic]
        mean_b = sum(map(len, found)) / len(found)
        per_tick = len(found) / ticks
        shape[stream] = {
            "topic": topic, "type": type_name, "per_tick": per_tick, "mean_bytes": mean_b,
            "every": keys.VIZ_DECIMATION if topic.startswith("viz/") else 1,  # as the services decimate them
            "payload_hex": min(found, key=lambda p: abs(len(p) - mean_b)).hex(),
        }
    return shape


def print_shape(shape: dict[str, dict]) -> None:
    print("messages per tick (measured from a recording of ours; the dora dataflow sends the same):")
    for stream, s in shape.items():
        print(f"  {s['topic']:<19} -> dora {stream:<19} {s['per_tick']:5.3f}/tick  {s['mean_bytes']:6.1f} B "
              f"(sent {len(s['payload_hex']) // 2} B)  to {RECEIVERS[stream]}")
    messages = sum(s["per_tick"] for s in shape.values())
    deliveries = sum(s["per_tick"] * len(RECEIVERS[st].split(",")) for st, s in shape.items())
    nbytes = sum(s["per_tick"] * s["mean_bytes"] for s in shape.values())
    print(f"  per tick: {messages:.2f} messages, {deliveries:.2f} deliveries, {nbytes:.0f} B published")


def expected_counts(shape: dict[str, dict], n: int) -> dict[str, int]:
    """What the dora recorder must have got for n ticks (platform states 0 .. n, the rest 0 .. n-1)."""
    counts = {}
    for stream, s in shape.items():
        last = n + 1 if stream.startswith("platform/") else n
        counts[stream] = sum(1 for k in range(last) if k % s["every"] == 0)
    return counts


# -- one dora run ----------------------------------------------------------------------------------------
def isolation_argv() -> list[str]:
    """A prefix that runs a command in a new network namespace with only loopback up, or [] where it cannot."""
    if os.geteuid() != 0 or not shutil.which("unshare") or not shutil.which("ip"):
        return []
    probe = subprocess.run(["unshare", "--net", "--", "ip", "link", "set", "lo", "up"], capture_output=True)
    if probe.returncode != 0:
        return []
    return ["unshare", "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh"]


def run_dora(venv: Path, shape: dict[str, dict], n: int, work: str, isolation: list[str], tmp: Path,
             timeout_s: float) -> dict:
    """One `dora run` of the dataflow for n ticks; each node's result (raises BenchError on a failed run)."""
    run_dir = Path(tempfile.mkdtemp(prefix="dora-run-", dir=tmp))
    flow = run_dir / "dataflow"  # a copy: dora run writes its logs beside the descriptor
    shutil.copytree(DATAFLOW_DIR, flow, ignore=shutil.ignore_patterns("__pycache__", "out", "requirements.txt"))
    out = run_dir / "results"
    out.mkdir()
    config = {"ticks": n, "work": work, "pb2_path": str(PB2_PATH), "out_dir": str(out), "timeout_s": 20.0,
              "streams": {st: {k: s[k] for k in ("type", "every", "payload_hex")} for st, s in shape.items()}}
    (run_dir / "config.json").write_text(json.dumps(config))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env.update({
        "PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",  # the nodes' python: dora's venv
        "VIRTUAL_ENV": str(venv),
        "HOME": str(run_dir),  # dora's and uv's files stay in the run's folder
        "HEAVE_DORA_CONFIG": str(run_dir / "config.json"),
        "DORA_ZENOH_MULTICAST": "off",  # no scouting: everything on loopback (also without the namespace)
        "UV_OFFLINE": "1", "UV_NO_CACHE": "1", "DO_NOT_TRACK": "1",
    })
    argv = [*isolation, str(venv / "bin" / "dora"), "run", "dataflow.yml", "--log-level", "warn"]
    log = run_dir / "dora-run.log"
    start = time.perf_counter()
    with open(log, "wb") as f:
        proc = subprocess.Popen(argv, cwd=flow, env=env, stdout=f, stderr=subprocess.STDOUT)
        try:
            returncode = proc.wait(timeout=timeout_s)
        except BaseException as exc:  # a hung run, or ^C: `dora run` goes (its nodes die with their parent)
            proc.kill()
            proc.wait()
            if isinstance(exc, subprocess.TimeoutExpired):
                raise BenchError(f"dora run did not end within {timeout_s:.0f} s") from None
            raise
    wall_s = time.perf_counter() - start
    results = {}
    for node in ("plant", "controller", "platform", "recorder"):
        path = out / f"{node}.json"
        if path.exists():
            results[node] = json.loads(path.read_text())
    if returncode != 0 or len(results) < 4:
        kept = REPO / "out" / "dora_lockstep-failed.log"  # the run's folder goes with the temporary one
        kept.parent.mkdir(exist_ok=True)
        shutil.copyfile(log, kept)
        errors = [ln for ln in log.read_text(errors="replace").splitlines() if "Error" in ln or "ERROR" in ln]
        raise BenchError(f"dora run exited {returncode} with results of {sorted(results) or 'no node'} "
                         f"({errors[-1].strip() if errors else 'no error line'}; log: {kept.relative_to(REPO)})")
    plant = results["plant"]
    if "error" in plant:
        raise BenchError(f"dora dataflow: {plant['error']}")
    if plant.get("daemon_pid") != proc.pid:  # the nodes' parent must be `dora run` itself, or its CPU is not the daemon's
        plant["daemon_cpu_s"] = None
    want = expected_counts(shape, n)
    got = results["recorder"]["counts"]
    if got != want:
        raise BenchError(f"dora recorder got {got}, expected {want}")
    results["run_wall_s"] = wall_s
    shutil.rmtree(run_dir, ignore_errors=True)
    return results


def dora_cpu_per_tick_us(results: dict, n: int) -> dict[str, float]:
    per = {node: results[node]["cpu_s"] / n * 1e6 for node in ("plant", "controller", "platform", "recorder")
           if results[node].get("cpu_s") is not None}
    if results["plant"].get("daemon_cpu_s") is not None:
        per["dora-run"] = results["plant"]["daemon_cpu_s"] / n * 1e6
    per["total"] = sum(per.values())
    return per


def format_dora_cpu(per: dict[str, float]) -> str:
    return "  ".join(f"{name} {per[name]:4.0f}" for name in DORA_CPU_ORDER if name in per)


def median_cpu(samples: list[dict[str, float]]) -> dict[str, float]:
    names = [name for name in samples[0] if all(name in s for s in samples)]
    return {name: statistics.median(s[name] for s in samples) for name in names}


def load_average() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


# -- the comparison -----------------------------------------------------------------------------------------
def compare(links: list[str], works: list[str], duration_s: float, runs: int, venv: Path) -> None:
    n = round(duration_s / lockstep_speed.DT_S)
    isolation = isolation_argv()
    print(f"dora-rs {DORA_VERSION} in {venv.relative_to(REPO)}; network: "
          + ("a namespace of its own with only loopback (unshare --net)" if isolation
             else "no namespace (not root or no unshare): dora's loopback binding, multicast scouting off"))
    with tempfile.TemporaryDirectory(prefix="dora-lockstep-") as tmp_name:
        tmp = Path(tmp_name)
        sizing_ticks = round(2.0 / lockstep_speed.DT_S)
        outcome = run_once(2.0, "router", tmp / "shape.mcap")
        if not outcome.ok:
            raise BenchError(f"the sizing session of ours failed: {outcome.failures}")
        shape = measure_shape(tmp / "shape.mcap", sizing_ticks)
        print_shape(shape)
        print(f"{runs} runs of {n} ticks each ({duration_s:g} s simulated), dora and ours alternated; "
              f"load average before: {load_average()}", flush=True)
        dora: dict[str, list[dict]] = {w: [] for w in works}
        ours: dict[str, list[tuple[float, dict]]] = {link: [] for link in links}
        loads = [os.getloadavg()[0]]
        for i in range(runs):
            for work in works:
                r = run_dora(venv, shape, n, work, isolation, tmp, timeout_s=120.0 + n * 0.02)
                dora[work].append(r)
                print(f"  run {i} dora ({work:<8}): {r['plant']['ticks_per_s']:6.0f} ticks/s   CPU us/tick: "
                      f"{format_dora_cpu(dora_cpu_per_tick_us(r, n))}", flush=True)
            for link in links:
                probe = SessionProbe()
                try:
                    outcome = run_once(duration_s, link, tmp / f"{link}-{i}.mcap", probe)
                finally:
                    probe.close()
                (tmp / f"{link}-{i}.mcap").unlink(missing_ok=True)
                if not outcome.ok:
                    raise BenchError(f"hil run ({link}) run {i} failed: {outcome.failures}")
                cpu = probe.cpu_per_tick_us(outcome.ticks_done)
                ours[link].append((outcome.ticks_per_s, cpu))
                print(f"  run {i} ours ({link:<6}): {outcome.ticks_per_s:6.0f} ticks/s   CPU us/tick: "
                      f"{format_cpu(cpu)}", flush=True)
            loads.append(os.getloadavg()[0])
        print(f"medians of {runs} ({n} ticks each; load average (1 min) during: "
              f"{min(loads):.1f}-{max(loads):.1f}):")
        for work in works:
            rate = statistics.median(r["plant"]["ticks_per_s"] for r in dora[work])
            cpu = median_cpu([dora_cpu_per_tick_us(r, n) for r in dora[work]])
            print(f"  dora {DORA_VERSION} ({work:<8}) {rate:6.0f} ticks/s   CPU us/tick: {format_dora_cpu(cpu)}")
        for link in links:
            rate = statistics.median(t for t, _cpu in ours[link])
            cpu = median_cpu([c for _t, c in ours[link]])
            print(f"  ours ({link:<6})         {rate:6.0f} ticks/s   CPU us/tick: {format_cpu(cpu)}")
        for link in links:
            for work in works:
                pairs = [t / d["plant"]["ticks_per_s"] for (t, _c), d in zip(ours[link], dora[work])]
                rate_ours = statistics.median(t for t, _c in ours[link])
                rate_dora = statistics.median(d["plant"]["ticks_per_s"] for d in dora[work])
                cpu_ours = statistics.median(c["total"] for _t, c in ours[link])
                cpu_dora = statistics.median(dora_cpu_per_tick_us(d, n)["total"] for d in dora[work])
                print(f"  ratio ours ({link}) / dora ({work}): {rate_ours / rate_dora:.2f} of the medians, "
                      f"{statistics.median(pairs):.2f} the median pair (pairs {', '.join(f'{p:.2f}' for p in pairs)}; "
                      f"issue target >= 1.0); CPU per tick ours / dora {cpu_ours / cpu_dora:.2f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration-s", type=float, default=20.0, help="simulated seconds per run (ticks = this / 5 ms)")
    p.add_argument("--runs", type=int, default=3, help="runs of each, alternated (medians)")
    p.add_argument("--loop-link", action="append", choices=tuple(lockstep_speed.FLOOR_FOR_LINK),
                   help="our link layout(s) (default: router)")
    p.add_argument("--work", action="append", choices=("bare", "protobuf"),
                   help="what dora's nodes do per message (default: bare)")
    args = p.parse_args(argv)
    if not args.duration_s > 0 or args.runs < 1:
        print("dora_lockstep: --duration-s must be > 0 and --runs >= 1", file=sys.stderr)
        return 2
    from hil.scenario.build import build
    from hil.scenario.schema import load_scenario

    lockstep_speed.DT_S = build(load_scenario(lockstep_speed.SCENARIO)).control_dt_s
    try:
        venv = ensure_venv()
        compare(args.loop_link or ["router"], args.work or ["bare"], args.duration_s, args.runs, venv)
    except BenchError as exc:
        print(f"dora_lockstep: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
