"""Reading a recording back: what verifying every chunk on opening costs (median of runs).

    .venv/bin/python -m benchmarks.reader_speed [--duration-s 40] [--runs 5]

Not a test. Records a paper-c session with `hil sim`, then times opening it (the integrity walk:
every chunk decompressed and CRC-checked once), decoding plant/state, and loading the whole review
series; and, for scale, one pass of the independent mcap reader over every message, without and
with its own CRC checks.
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path


def _median_s(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration-s", type=float, default=40.0)
    p.add_argument("--runs", type=int, default=5)
    a = p.parse_args(argv)
    from mcap.reader import make_reader

    from hil.recording.reader import open_recording
    from hil.review.series import load_session
    from hil.scenario.schema import load_scenario
    from hil.sim.session import simulate

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paper-c.mcap"
        simulate(load_scenario("paper-c", [f"duration_s={a.duration_s}"]), path)
        rec = open_recording(path)
        size_mb = path.stat().st_size / 1e6

        def mcap_pass(validate: bool) -> None:
            with open(path, "rb") as f:
                for _ in make_reader(f, validate_crcs=validate).iter_messages(log_time_order=False):
                    pass

        rows = [
            ("open (verify every chunk)", lambda: open_recording(path)),
            ("open + decode plant/state", lambda: open_recording(path).stream("hil/local/plant/state")),
            ("load the review series", lambda: load_session(path)),
            ("mcap reader, every message", lambda: mcap_pass(False)),
            ("mcap reader, every message, CRCs", lambda: mcap_pass(True)),
        ]
        print(f"reader_speed: {a.duration_s:g} s paper-c, {size_mb:.1f} MB, {len(rec.integrity.chunks)} chunks, "
              f"{rec.message_count} messages; median of {a.runs}")
        for name, fn in rows:
            print(f"  {name:<36} {1e3 * _median_s(fn, a.runs):8.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
