"""`hil sweep` and `hil operability`: their arguments; the work is in hil.sweep."""
from __future__ import annotations

import sys
from pathlib import Path

USAGE_EXIT = 2  # bad input: one line, as hil.cli.main prints its UserError


def _refuse(exc: Exception) -> int:
    print(f"hil: error: {exc}", file=sys.stderr)
    return USAGE_EXIT


def cmd_sweep(args) -> int:
    from hil.sweep.engines import EngineError
    from hil.sweep.grid import GridError
    from hil.sweep.results import ResultsError
    from hil.sweep.run import SweepError, run_sweep
    from hil.sweep.spec import from_command_line

    try:
        spec = from_command_line(args.scenario, args.grid, args.seeds, args.set)
        if not spec.axes:
            raise GridError("nothing to sweep: give at least one --grid KEY=START:STOP:STEP or KEY=v1,v2,...")
        outcome = run_sweep(spec, Path(args.out), record=args.record, cluster=args.cluster, workers=args.workers,
                            progress=not args.quiet)
    except (GridError, SweepError, EngineError, ResultsError) as exc:
        return _refuse(exc)
    except KeyboardInterrupt:
        print(f"hil sweep: interrupted; the cells done are in {args.out}: the same command runs the rest", file=sys.stderr)
        return 130
    rate = f", {outcome.ran / outcome.wall_s:.2f} cells/s" if outcome.ran else ""
    print(f"sweep: {len(outcome.rows)} cells: {outcome.ran} run on {outcome.engine} ({outcome.workers} worker(s)), "
          f"{outcome.kept} kept from before, {outcome.unplayable} unplayable, {outcome.failed} failed; "
          f"{outcome.wall_s:.1f} s{rate}")
    print(f"wrote {outcome.parquet}\nwrote {outcome.csv}")
    failed = [r for r in outcome.rows if r["status"] == "failed"]
    for r in failed[:3]:
        print(f"hil sweep: cell {r['cell']} failed: {r['note']}", file=sys.stderr)
    return 1 if failed else 0


def cmd_operability(args) -> int:
    from hil.sweep.operability import OperabilityError
    from hil.sweep.report import write_report
    from hil.sweep.results import ResultsError

    try:
        report = write_report(Path(args.results), args.criterion, scatter=args.scatter,
                              out_dir=Path(args.out_dir) if args.out_dir else None,
                              hs_key=args.hs_key, tp_key=args.tp_key, where=args.where)
    except (OperabilityError, ResultsError) as exc:
        return _refuse(exc)
    print(report.text)
    for path in report.written:
        print(f"wrote {path}")
    return 0


def add_parsers(sub) -> None:
    p = sub.add_parser("sweep", help="run a scenario over a grid of keys and seeds (in process, all cores or Dask); "
                                     "results as Parquet and CSV")
    p.add_argument("scenario", help="a shipped scenario or sweep name (hil/sweeps), or a scenario or sweep TOML file")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=START:STOP:STEP|v1,v2,...",
                   help="an axis over any scenario key; a range includes START and STOP, e.g. "
                        "--grid platform.spec.hs_m=0.5:5:0.5 --grid controller.swing_damping=lqr4,off")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="run each point on seeds 1..N (sensor noise, and the sea's phases where it has a random sea)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key for every cell, e.g. --set duration_s=30")
    p.add_argument("--out", required=True, metavar="RESULTS",
                   help="results directory (results.parquet, results.csv; run again to finish an interrupted sweep)")
    p.add_argument("--record", action="store_true", help="also record every cell's MCAP (RESULTS/recordings/)")
    p.add_argument("--cluster", default=None, metavar="local|tcp://HOST:PORT",
                   help="run on Dask: 'local' starts a LocalCluster, an address submits to a running scheduler "
                        "(default: a local process pool over every core)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local pool or --cluster local (default: every core; 1: in process)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("operability", help="limiting Hs per Tp, heatmap, HTML page and workability of a sweep's results")
    p.add_argument("results", help="a sweep's results directory (or its results.parquet)")
    p.add_argument("--criterion", action="append", default=[], metavar="METRIC<=LIMIT",
                   help="a pass criterion on a metric (<=, <, >=, >), e.g. C_tool_vertical_rms_m<=0.01; "
                        "several: every one must pass (default: the sweep file's criteria)")
    p.add_argument("--scatter", default=None, metavar="FILE.csv",
                   help="a wave scatter diagram (Hs x Tz occurrences) for the workability in percent; 'north-atlantic' "
                        "is the shipped one (hil/sweeps/north-atlantic-dnv-rp-c205.csv)")
    p.add_argument("--out-dir", default=None, help="where to write (default: the results directory)")
    p.add_argument("--hs-key", default="platform.spec.hs_m", help="the grid key that is Hs (full scale, m)")
    p.add_argument("--tp-key", default="platform.spec.tp_s", help="the grid key that is Tp (full scale, s)")
    p.add_argument("--where", action="append", default=[], metavar="KEY=VALUE",
                   help="judge the cells of one value of another grid axis, e.g. --where controller.swing_damping=off")
    p.set_defaults(func=cmd_operability)
