"""`hil sweep`: grids, the check before anything runs, engines that agree bit for bit, resume, a killed worker.

Sweeps here are tiny (paper-c, 12 s sessions: C metrics start at 10 s; 4-8 cells). The Dask tests start a
real LocalCluster on loopback, or a `dask scheduler` and `dask worker`s; the killed-worker test SIGKILLs one
of the worker processes mid-sweep.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from decimal import Decimal
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from hil_process import hil_in_process
from hypothesis import given, settings
from hypothesis import strategies as st

from hil.sweep.grid import GridError, cells, parse_axis, parse_range
from hil.sweep.results import JOURNAL, read_journal
from hil.sweep.run import run_sweep
from hil.sweep.spec import from_command_line

SHORT = ["--set", "duration_s=12"]
# 0.4 m of heave is beyond the EM1500's 0.3 m: those cells are unplayable, and must be reported so.
GRID = ["--grid", "platform.amplitude_m=0.1,0.4", "--grid", "controller.kp_per_s=6:8:2"]


def spec(grid=GRID, seeds=None):
    axes = [g for g in grid if g != "--grid"]
    return from_command_line("paper-c", axes, seeds, ["duration_s=12"])


def table(out: Path):
    """The results without the run's wall time (the one column that differs from run to run)."""
    return pq.read_table(out / "results.parquet").drop(["wall_s"])


# --- grid ----------------------------------------------------------------------------------------------------

def test_a_range_includes_both_ends_exactly_as_typed():
    assert parse_range("x", "0.1:0.3:0.1") == (0.1, 0.2, 0.3)
    assert parse_range("x", "4:16:4") == (4, 8, 12, 16)
    assert parse_range("x", "0.5:5:0.5") == tuple(h / 2 for h in range(1, 11))
    assert parse_axis("controller.swing_damping=lqr4,off,'paper'").values == ("lqr4", "off", "paper")
    assert parse_axis("plant.sensor_noise=true,false").values == (True, False)


@settings(max_examples=60, deadline=None)
@given(st.integers(-500, 500), st.integers(0, 60), st.integers(1, 999), st.integers(0, 3))
def test_a_range_has_every_step_and_its_stop(start, n, step, decimals):
    scale = Decimal(10) ** -decimals
    a, s = Decimal(start) * scale, Decimal(step) * scale
    values = parse_range("x", f"{a}:{a + n * s}:{s}")
    assert len(values) == n + 1
    assert values[0] == float(a) and values[-1] == float(a + n * s)
    assert all(values[i] < values[i + 1] for i in range(n))


@pytest.mark.parametrize("text, says", [
    ("x=0:1:0.3", "whole number of STEPs"), ("x=1:0:0.5", "below START"), ("x=0:1:0", "STEP must be > 0"),
    ("x=0:1", "START:STOP:STEP"), ("x=0:nan:1", "finite"), ("x=a:1:1", "not a number"), ("x=1,,2", "empty value"),
    ("x=1,1", "listed twice"), ("x", "expected KEY="), ("x y=1,2", "not a dotted scenario key"),
])
def test_a_bad_axis_is_refused_naming_it(text, says):
    with pytest.raises(GridError, match=says):
        parse_axis(text)


def test_cells_are_grid_order_with_seeds_innermost():
    grid = cells([parse_axis("a=1,2"), parse_axis("b=x,y")], seeds=2)
    assert [(c.point, c.seed) for c in grid[:3]] == [((("a", 1), ("b", "x")), 1), ((("a", 1), ("b", "x")), 2),
                                                      ((("a", 1), ("b", "y")), 1)]
    assert len({c.key for c in grid}) == len(grid) == 8


def test_seeds_give_a_ship_to_ship_sweep_two_independent_seas():
    from hil.sweep.run import plan

    tasks, keys = plan(from_command_line("ship-to-ship", [], 2, []), Path("unused"), record=False)
    assert keys == ("seed", "platform.spec.seed", "target.spec.seed")
    seeds = [{o.split("=")[0]: o.split("=")[1] for o in t.overrides if "seed" in o} for t in tasks]
    assert seeds == [{"seed": "1", "platform.spec.seed": "1", "target.spec.seed": "11"},
                     {"seed": "2", "platform.spec.seed": "2", "target.spec.seed": "12"}]


# --- the check before anything runs ------------------------------------------------------------------------

@pytest.mark.parametrize("args, says", [
    (["--grid", "controller.no_such_gain=1,2"], "cell 0 (no_such_gain=1): "),
    (["--grid", "controller.kp_per_s=-1,2"], "cell 0 (kp_per_s=-1): "),
    (["--grid", "duration_s=1:2:0.3"], "whole number of STEPs"),
    (["--grid", "task.point_m=9", "--seeds", "1"], "cell 0 (point_m=9 seed 1)"),
    (["--grid", "seed=1,2", "--seeds", "2"], "--seeds both set seed"),
    ([], "nothing to sweep"),
])
def test_a_bad_cell_stops_the_sweep_before_anything_runs(tmp_path, args, says):
    done = hil_in_process("sweep", "paper-c", *args, *SHORT, "--out", str(tmp_path / "r"), "--quiet")
    assert done.returncode == 2, done
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hil: error: ") and says in lines[0], done.stderr
    assert not (tmp_path / "r" / "results.parquet").exists() and not (tmp_path / "r" / JOURNAL).exists()


def test_a_cell_that_cannot_be_built_stops_it_naming_the_cell(tmp_path):
    # a telescope beyond its stroke: found only when the cell is built (the check, on the engine)
    done = hil_in_process("sweep", "paper-c", "--grid", "plant.initial_q3_m=0.25,9", *SHORT, "--workers", "1",
                          "--out", str(tmp_path / "r"), "--quiet")
    assert done.returncode == 2, done
    line = done.stderr.strip().splitlines()[-1]
    assert line.startswith("hil: error: cell 1 (initial_q3_m=9): ") and "nothing was run" in line, done.stderr
    assert not (tmp_path / "r" / "results.parquet").exists()


def test_a_scenario_that_needs_the_services_is_refused_and_one_that_needs_the_python_loop_says_so(tmp_path):
    done = hil_in_process("sweep", "paper-c-link-faults", "--grid", "controller.kp_per_s=6", "--workers", "1",
                          "--out", str(tmp_path / "r"), "--quiet")
    assert done.returncode == 2 and "need the services as processes over Zenoh" in done.stderr, done
    assert done.stderr.strip().splitlines()[-1].startswith("hil: error: cell 0 (kp_per_s=6): ")
    done = hil_in_process("sweep", "paper-c", "--grid", "transport.delay_s=0.005", *SHORT, "--workers", "1",
                          "--out", str(tmp_path / "d"), "--quiet")
    assert done.returncode == 0, done
    assert "1 cell(s) need the Python loop (a transport delay): they run slower" in done.stderr, done.stderr
    row = pq.read_table(tmp_path / "d" / "results.parquet").to_pylist()[0]
    assert (row["status"], row["loop"], row["note"]) == ("ok", "python", "Python loop: a transport delay")


# --- runs, engines, resume ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("serial")
    done = hil_in_process("sweep", "paper-c", *GRID, "--seeds", "2", *SHORT, "--workers", "1", "--out", str(out),
                          "--quiet")
    assert done.returncode == 0, done
    return out


def test_every_cell_is_a_row_and_unplayable_ones_say_why(serial):
    rows = pq.read_table(serial / "results.parquet").to_pylist()
    assert [r["cell"] for r in rows] == list(range(8))
    unplayable = [r for r in rows if r["status"] == "unplayable"]
    assert {r["platform.amplitude_m"] for r in unplayable} == {0.4} and len(unplayable) == 4
    assert all("beyond the EM1500 envelope" in r["note"] and "heave position" in r["note"] for r in unplayable)
    ok = [r for r in rows if r["status"] == "ok"]
    assert len(ok) == 4 and all(r["loop"] == "compiled" for r in ok)
    for r in ok:  # the resolved configuration is in the row: the cell's point and its seeds
        assert r["config.platform.amplitude_m"] == r["platform.amplitude_m"] == 0.1
        assert r["config.controller.kp_per_s"] == r["controller.kp_per_s"] and r["config.seed"] == r["seed"]
        assert r["config.duration_s"] == 12.0 and 0.9 < r["C_efficiency"] <= 1.0
    assert rows[0]["C_efficiency"] != rows[1]["C_efficiency"]  # another seed, other sensor noise
    csv_lines = (serial / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 9 and csv_lines[0].startswith("cell,cell_key,seed,status,loop,note,")


def test_a_cell_plays_as_hil_sim_does(serial):
    from hil.scenario.schema import load_scenario
    from hil.sim.session import simulate

    row = pq.read_table(serial / "results.parquet").to_pylist()[3]  # amplitude 0.1, kp 8, seed 2
    loaded = load_scenario("paper-c", ["duration_s=12", "platform.amplitude_m=0.1", "controller.kp_per_s=8", "seed=2"])
    metrics = simulate(loaded, None).metrics
    assert all(row[k] == v for k, v in metrics.items() if k not in ("scenario", "swing_damping", "prediction")), (row, metrics)


def test_the_local_pool_gives_the_serial_results_bit_for_bit(serial, tmp_path):
    done = hil_in_process("sweep", "paper-c", *GRID, "--seeds", "2", *SHORT, "--workers", "2", "--out", str(tmp_path),
                          "--quiet")
    assert done.returncode == 0, done
    assert "on pool (2 worker(s))" in done.stdout
    assert table(tmp_path).equals(table(serial))


@pytest.mark.slow  # a LocalCluster's workers start, import and load the kernels: ~10-20 s on a busy host
def test_a_dask_local_cluster_gives_the_serial_results_bit_for_bit(serial, tmp_path):
    done = hil_in_process("sweep", "paper-c", *GRID, "--seeds", "2", *SHORT, "--cluster", "local", "--workers", "2",
                          "--out", str(tmp_path), "--quiet")
    assert done.returncode == 0, done
    assert "on dask local (2 worker(s))" in done.stdout
    assert table(tmp_path).equals(table(serial))


def test_an_interrupted_sweep_runs_only_its_missing_cells(serial, tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "sweep.json").write_text((serial / "sweep.json").read_text())
    lines = (serial / JOURNAL).read_text().splitlines()
    ok_lines = [ln for ln in lines if json.loads(ln)["status"] == "ok"]
    kept = [ln for ln in lines if ln not in ok_lines[1:]]  # the unplayable rows and one run, then a torn line
    (out / JOURNAL).write_text("\n".join(kept) + "\n" + ok_lines[1][: len(ok_lines[1]) // 2])
    outcome = run_sweep(spec(seeds=2), out, workers=1, progress=False)
    assert (outcome.kept, outcome.ran) == (5, 3)
    assert table(out).equals(table(serial))
    again = run_sweep(spec(seeds=2), out, workers=1, progress=False)  # nothing left to do
    assert (again.kept, again.ran) == (8, 0) and table(out).equals(table(serial))
    grown = run_sweep(spec(GRID[:3] + ["controller.kp_per_s=6:10:2"], seeds=2), out, workers=1, progress=False)
    assert (grown.kept, grown.ran) == (8, 2)  # a grown axis: only its new cells (0.4 m ones are unplayable)
    assert len(read_journal(out)) == 12


def test_a_resumed_sweep_must_be_the_same_sweep(serial, tmp_path):
    (tmp_path / "sweep.json").write_text((serial / "sweep.json").read_text())
    done = hil_in_process("sweep", "paper-c", *GRID, "--set", "duration_s=13", "--out", str(tmp_path), "--quiet")
    assert done.returncode == 2 and "holds another sweep" in done.stderr and done.stderr.count("\n") == 1, done


DASK = str(Path(sys.executable).with_name("dask"))


@pytest.fixture()
def cluster(free_port, tmp_path_factory):
    """A real Dask scheduler and two single-threaded workers (each with its nanny), processes of their own on
    loopback; yields the scheduler's address and the worker processes' pids. Nothing of Dask runs in this
    process but the sweep's own client (a second client here, on a loop of its own, once failed a future's
    result with "bound to a different event loop")."""
    from distributed import Client

    tmp_path = tmp_path_factory.mktemp("dask")  # the processes' logs and scratch space

    address = f"tcp://127.0.0.1:{free_port()}"
    procs: list[subprocess.Popen] = []

    def start(name: str, *argv: str) -> None:  # its log beside the test: what Dask said if the fixture fails
        log = (tmp_path / f"{name}.log").open("w")
        procs.append(subprocess.Popen([DASK, *argv, "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT,
                                      start_new_session=True))

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1])
        for i in range(2):
            start(f"worker{i}", "worker", address, "--host", "127.0.0.1", "--nworkers", "1", "--nthreads", "1",
                  "--local-directory", str(tmp_path / f"worker{i}"))
        with Client(address, timeout="60s") as client:  # closed before the sweep: only its client talks then
            client.wait_for_workers(2, timeout=120)
            pids = list(client.run(os.getpid).values())
        yield address, pids
    finally:  # each its own process group: the nanny's worker process goes with it (a graceful stop takes ~40 s)
        for p in procs:
            os.killpg(p.pid, signal.SIGKILL)
        for p in procs:
            p.wait()


@pytest.mark.slow
def test_a_killed_worker_costs_no_cell_and_duplicates_none(serial, tmp_path, cluster):
    address, pids = cluster
    assert len(pids) == 2
    at_kill = []

    def kill_one_worker(row):
        if not at_kill:
            at_kill.append(row["cell"])
            os.kill(pids[0], signal.SIGKILL)

    outcome = run_sweep(spec(seeds=2), tmp_path, cluster=address, progress=False, on_row=kill_one_worker)
    assert at_kill and outcome.ran == 4 and outcome.failed == 0
    rows = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert [r["cell"] for r in rows] == list(range(8))
    journal = [json.loads(ln) for ln in (tmp_path / JOURNAL).read_text().splitlines()]
    assert sorted(r["cell"] for r in journal) == list(range(8))  # each exactly once, the lost ones rerun elsewhere
    assert table(tmp_path).equals(table(serial))  # and each is the cell's own result


def test_record_writes_each_cells_mcap_with_the_rows_metrics(tmp_path):
    done = hil_in_process("sweep", "paper-c", "--grid", "controller.kp_per_s=6", *SHORT, "--record", "--workers", "1",
                          "--out", str(tmp_path), "--quiet")
    assert done.returncode == 0, done
    row = pq.read_table(tmp_path / "results.parquet").to_pylist()[0]
    assert row["recording"] == str(tmp_path / "recordings" / "cell-00000.mcap")
    metrics = hil_in_process("metrics", row["recording"])  # read back by the independent mcap reader
    assert metrics.returncode == 0, metrics
    assert re.search(rf"^C_efficiency\s+{row['C_efficiency']:.6g}$", metrics.stdout, re.M), metrics.stdout
