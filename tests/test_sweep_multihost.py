"""`hil sweep --cluster tcp://...` on namespaced hosts: a `dask scheduler`, two `dask worker`s, the client on a
fourth host (hil.testing.netns); its results equal the local pool's bit for bit. Needs root and `ip netns`."""
from __future__ import annotations

import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from hil_process import hil_in_process
from netns_support import Proc

from hil.testing import netns

pytestmark = [pytest.mark.slow, pytest.mark.netns]
DASK = str(Path(sys.executable).with_name("dask"))
SCHEDULER_PORT = 8786
SWEEP = ["sweep", "paper-c", "--grid", "platform.amplitude_m=0.1,0.4", "--grid", "controller.kp_per_s=6,8",
         "--seeds", "2", "--set", "duration_s=12", "--quiet"]


@pytest.fixture()
def hosts():
    reason = netns.available()
    if reason:
        pytest.skip(reason)
    net = netns.NamespaceHosts(["sched", "w1", "w2", "ops"]).create()
    procs: list[Proc] = []
    try:
        yield net, procs
    finally:
        for p in reversed(procs):
            p.stop()
        net.remove()


def test_a_sweep_on_a_dask_scheduler_with_two_workers_on_other_hosts(hosts, tmp_path):
    net, procs = hosts
    scheduler = f"tcp://{net.address('sched')}:{SCHEDULER_PORT}"

    def start(host: str, command: str) -> Proc:  # dask logs on stderr: joined to stdout, whose lines we wait on
        procs.append(Proc(net.argv(host, ["sh", "-c", f"exec {command} 2>&1"])))
        return procs[-1]

    start("sched", f"{DASK} scheduler --host {net.address('sched')} --port {SCHEDULER_PORT} --no-dashboard") \
        .wait_line(r"Scheduler at:\s+tcp://", 60)
    workers = [start(h, f"{DASK} worker {scheduler} --host {net.address(h)} --nworkers 1 --nthreads 1 --no-dashboard")
               for h in ("w1", "w2")]
    for w in workers:
        w.wait_line(r"Registered to:", 60)
    client = Proc(net.argv("ops", [sys.executable, "-m", "hil.cli.main", *SWEEP, "--cluster", scheduler,
                                   "--out", str(tmp_path / "dask")]))
    procs.append(client)
    assert client.finish(180) == 0, client.output()
    assert f"on dask {scheduler} (2 worker(s))" in client.output(), client.output()

    local = hil_in_process(*SWEEP, "--workers", "2", "--out", str(tmp_path / "pool"))
    assert local.returncode == 0, local
    dask_rows = pq.read_table(tmp_path / "dask" / "results.parquet").drop(["wall_s"])
    pool_rows = pq.read_table(tmp_path / "pool" / "results.parquet").drop(["wall_s"])
    assert dask_rows.num_rows == 8 and dask_rows.equals(pool_rows)
